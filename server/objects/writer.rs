//! The writer task: gathers queued steps and smoothed revisions into batches, commits each in one
//! transaction, retries transient failures with back-off, and runs retention between batches.
//!
//! A failure is transient unless the database says a row itself is wrong (a constraint violation:
//! a step naming a site that was deleted meanwhile). Such a batch is replayed step by step so only
//! the offending steps are dropped, each with an error in the log; everything else waits for the
//! database to come back.

use std::time::Duration;

use tokio::sync::{mpsc, oneshot};
use tokio::time::Instant;

use std::sync::Arc;

use super::{Message, StoreConfig, retention};
use crate::storage::Db;
use crate::storage::objects::{WriteBatch, write_batch};
use crate::twin::FusedStep;

/// Longest a scheduled retention pass holds the writer.
const RETENTION_SLICE: Duration = Duration::from_millis(250);

pub(super) async fn run(db: Db, config: StoreConfig, mut rx: mpsc::Receiver<Message>) {
    let mut next_retention = Instant::now() + config.retention_interval;
    loop {
        let first = tokio::select! {
            m = rx.recv() => m,
            _ = tokio::time::sleep_until(next_retention) => {
                let pass = retention::run(&db, &config, Some(RETENTION_SLICE)).await;
                // A backlog is worked off in slices with batches committed in between.
                let wait = if pass.finished { config.retention_interval } else { RETENTION_SLICE * 2 };
                next_retention = Instant::now() + wait;
                continue;
            }
        };
        let Some(first) = first else { break };
        let mut steps: Vec<Write> = Vec::new();
        let mut flushes: Vec<oneshot::Sender<()>> = Vec::new();
        let mut retain: Vec<oneshot::Sender<u64>> = Vec::new();
        let mut rows = 0;
        let mut closed = false;
        let deadline = Instant::now() + config.batch_delay;
        let mut next = Some(first);
        // Gather until the batch is full, its delay is up, or someone waits for it.
        loop {
            match next.take() {
                Some(Message::Step(s)) => {
                    rows += s.objects.len();
                    steps.push(Write::Step(s));
                }
                Some(Message::Revise(s)) => {
                    rows += s.objects.len();
                    steps.push(Write::Revision(s));
                }
                Some(Message::Flush(done)) => flushes.push(done),
                Some(Message::RetainNow(done)) => retain.push(done),
                None => {}
            }
            if rows >= config.batch_rows || !flushes.is_empty() || !retain.is_empty() {
                break;
            }
            tokio::select! {
                m = rx.recv() => match m {
                    Some(m) => next = Some(m),
                    None => { closed = true; break }
                },
                _ = tokio::time::sleep_until(deadline) => break,
            }
        }
        commit(&db, &config, &steps).await;
        for done in flushes {
            let _ = done.send(());
        }
        for done in retain {
            let _ = done.send(retention::run(&db, &config, None).await.deleted);
        }
        if closed {
            break;
        }
    }
}

/// One queued write, in queue order.
enum Write {
    Step(Arc<FusedStep>),
    Revision(Arc<FusedStep>),
}

impl Write {
    fn step(&self) -> &FusedStep {
        match self {
            Write::Step(s) | Write::Revision(s) => s,
        }
    }
}

/// Commits the steps and revisions, retrying until done (see the module docs for what is given up on).
async fn commit(db: &Db, config: &StoreConfig, steps: &[Write]) {
    if steps.is_empty() {
        return;
    }
    let mut batch = WriteBatch::default();
    for w in steps {
        match w {
            Write::Step(s) => batch.add(s),
            Write::Revision(s) => batch.revise(s),
        }
    }
    match commit_with_retry(db, config, &batch).await {
        Ok(()) => {}
        Err(e) if steps.len() == 1 => {
            let s = steps[0].step();
            tracing::error!(site = %s.site_id, t = s.t, error = %e, "dropping a fused step the database refuses");
        }
        Err(_) => {
            for s in steps {
                Box::pin(commit(db, config, std::slice::from_ref(s))).await;
            }
        }
    }
}

/// Retries transient failures forever; returns a permanent one.
async fn commit_with_retry(db: &Db, config: &StoreConfig, batch: &WriteBatch) -> Result<(), sqlx::Error> {
    let mut delay = config.retry_min;
    loop {
        match write_batch(db, batch).await {
            Ok(()) => return Ok(()),
            Err(e) if is_permanent(&e) => return Err(e),
            Err(e) => {
                tracing::warn!(error = %e, positions = batch.positions(), retry_in = ?delay, "object store commit failed; retrying");
                tokio::time::sleep(delay).await;
                delay = (delay * 2).min(config.retry_max).max(Duration::from_millis(1));
            }
        }
    }
}

/// A constraint violation: the rows are wrong, retrying cannot help.
fn is_permanent(e: &sqlx::Error) -> bool {
    match e {
        sqlx::Error::Database(db) => matches!(
            db.kind(),
            sqlx::error::ErrorKind::ForeignKeyViolation
                | sqlx::error::ErrorKind::NotNullViolation
                | sqlx::error::ErrorKind::CheckViolation
                | sqlx::error::ErrorKind::UniqueViolation
        ),
        sqlx::Error::Encode(_) | sqlx::Error::Decode(_) | sqlx::Error::ColumnDecode { .. } | sqlx::Error::TypeNotFound { .. } => true,
        _ => false,
    }
}
