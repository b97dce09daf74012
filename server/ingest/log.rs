//! Group commit for the ingest log: every request's frames wait for one transaction that carries all
//! requests queued meanwhile, so 64 cameras posting 25 times a second cost a few fsyncs a second, not
//! 1600, and each caller is answered only once its frames are durable.
//!
//! A database that fails (PostgreSQL restarting) is retried with back-off for [`RETRY_FOR`]; callers
//! wait meanwhile, and are told the database is unavailable only after that, so nothing is
//! acknowledged that is not stored.

use std::time::{Duration, Instant};

use tokio::sync::{mpsc, oneshot};

use crate::storage::Db;
use crate::storage::ingest::{self, LoggedFrame};
use crate::timestamps::now_micros;

/// How long a failing database is retried before callers get an error.
const RETRY_FOR: Duration = Duration::from_secs(30);
/// Rows taken into one transaction at most.
const MAX_BATCH_ROWS: usize = 20_000;
/// Requests queued before callers wait for room.
const QUEUE: usize = 1024;

struct Append {
    frames: Vec<LoggedFrame>,
    done: oneshot::Sender<Result<Vec<bool>, String>>,
}

/// Handle to the writer task (cheap to clone).
#[derive(Debug, Clone)]
pub struct LogWriter {
    tx: mpsc::Sender<Append>,
}

impl std::fmt::Debug for Append {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Append({} frames)", self.frames.len())
    }
}

impl LogWriter {
    /// Starts the writer task on the current runtime.
    pub fn start(db: Db) -> LogWriter {
        let (tx, rx) = mpsc::channel(QUEUE);
        tokio::spawn(write_loop(db, rx));
        LogWriter { tx }
    }

    /// Logs `frames` durably; per frame, whether it was new (`false`: a re-sent duplicate).
    /// Errors say the database is unavailable (after retrying) or the server is stopping.
    pub async fn append(&self, frames: Vec<LoggedFrame>) -> Result<Vec<bool>, String> {
        if frames.is_empty() {
            return Ok(Vec::new());
        }
        let (done, rx) = oneshot::channel();
        self.tx.send(Append { frames, done }).await.map_err(|_| "the server is stopping".to_string())?;
        rx.await.map_err(|_| "the server is stopping".to_string())?
    }
}

async fn write_loop(db: Db, mut rx: mpsc::Receiver<Append>) {
    let mut last_stamp = 0;
    while let Some(first) = rx.recv().await {
        let mut rows = first.frames.len();
        let mut batch = vec![first];
        while rows < MAX_BATCH_ROWS {
            match rx.try_recv() {
                Ok(a) => {
                    rows += a.frames.len();
                    batch.push(a);
                }
                Err(_) => break,
            }
        }
        // One stamp per batch, kept across its retries and distinct from every other batch's: a
        // commit whose answer was lost (the connection dropped after COMMIT) is recognised on the
        // retry as this batch's own rows, not as duplicates sent earlier.
        let stamp = now_micros().max(last_stamp + 1);
        last_stamp = stamp;
        let outcome = commit_with_retry(&db, &batch, stamp).await;
        match outcome {
            Ok(flags) => {
                for (a, f) in batch.into_iter().zip(flags) {
                    let _ = a.done.send(Ok(f));
                }
            }
            Err(e) => {
                for a in batch {
                    let _ = a.done.send(Err(e.clone()));
                }
            }
        }
    }
}

async fn commit_with_retry(db: &Db, batch: &[Append], stamp: i64) -> Result<Vec<Vec<bool>>, String> {
    let started = Instant::now();
    let mut pause = Duration::from_millis(50);
    let mut retry = false;
    loop {
        match commit(db, batch, stamp, retry).await {
            Ok(flags) => return Ok(flags),
            Err(e) if started.elapsed() < RETRY_FOR => {
                retry = true;
                tracing::warn!(error = %e, "ingest log write failed; retrying");
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(Duration::from_secs(2));
            }
            Err(e) => {
                tracing::error!(error = %e, "ingest log write failed for {} s; refusing the batch", RETRY_FOR.as_secs());
                return Err(format!("the database is unavailable ({e}); nothing of this batch was stored, send it again"));
            }
        }
    }
}

async fn commit(db: &Db, batch: &[Append], stamp: i64, retry: bool) -> Result<Vec<Vec<bool>>, crate::storage::StorageError> {
    // Every caller's frames in one multi-row statement (per 500 rows), not one statement per
    // caller: a websocket camera sends one frame per message, and on PostgreSQL a round trip per
    // frame capped the log at about a thousand frames/s.
    let frames: Vec<LoggedFrame> = batch.iter().flat_map(|a| a.frames.iter().cloned()).collect();
    let mut tx = db.pool().begin().await?;
    let all = ingest::append(&mut tx, &frames, stamp, retry).await?;
    tx.commit().await?;
    let mut all = all.into_iter();
    Ok(batch.iter().map(|a| all.by_ref().take(a.frames.len()).collect()).collect())
}
