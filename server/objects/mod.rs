//! The object store: persists the live pipeline's fused steps into the object database.
//!
//! One writer task per server owns every write, so batching, retries and retention never race each
//! other. [`ObjectStore::write`] queues a step on a bounded channel — when the database is slow or
//! away the queue fills and `write` waits (backpressure), it never drops. The writer gathers steps
//! into one transaction per batch (at most `batch_rows` positions, or whatever arrived within
//! `batch_delay`), and a transaction that fails for a transient reason (the database restarting, a
//! lock timeout) is retried with back-off until it commits. [`ObjectStore::flush`] travels the same
//! channel, so when it resolves every step queued before it is committed: that is what acknowledges
//! an ingest batch.
//!
//! Positions are keyed by (object, t): a step delivered twice (a re-send after a crash) stores once.
//! A smoothed revision ([`ObjectStore::revise`]) travels the same channel behind the step it revises
//! and goes into the same kind of batch: it updates the positions of its objects at its time and
//! marks them smoothed, and only rows that exist, so a revision delivered twice, or one of a step
//! that was never stored or that retention removed, changes nothing more.
//! Retention runs in the writer between batches, deleting positions older than `retention` before
//! the site's newest step, a chunk at a time (a backlog in 250 ms slices with batches committed in
//! between), then the objects left without positions.

mod retention;
mod writer;

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{mpsc, oneshot};

use crate::storage::{Db, StorageError};
use crate::twin::FusedStep;

/// Default retention: 7 days. A busy site (50 objects at 10 Hz) stores ~43 M positions a week,
/// ~15 GB with indexes — about what an embedded SQLite on a site server should be asked to hold.
pub const DEFAULT_RETENTION: Duration = Duration::from_secs(7 * 24 * 3600);

/// How the store batches, queues and prunes. `Default` gives the documented values.
#[derive(Debug, Clone)]
pub struct StoreConfig {
    /// Commit once a batch holds this many positions (default 2000).
    pub batch_rows: usize,
    /// …or this long after its first step arrived (default 50 ms).
    pub batch_delay: Duration,
    /// Steps that may wait in the queue before `write` blocks (default 1024).
    pub queue_steps: usize,
    /// Keep positions this long before the site's newest step; `None` keeps everything (default 7 d).
    pub retention: Option<Duration>,
    /// How often retention runs (default 60 s).
    pub retention_interval: Duration,
    /// Positions deleted per retention statement (default 10 000), so no delete holds locks for long.
    pub retention_chunk: usize,
    /// First retry delay after a failed commit (default 100 ms), doubling up to `retry_max`.
    pub retry_min: Duration,
    /// Longest retry delay (default 5 s).
    pub retry_max: Duration,
}

impl Default for StoreConfig {
    fn default() -> Self {
        StoreConfig {
            batch_rows: 2000,
            batch_delay: Duration::from_millis(50),
            queue_steps: 1024,
            retention: Some(DEFAULT_RETENTION),
            retention_interval: Duration::from_secs(60),
            retention_chunk: 10_000,
            retry_min: Duration::from_millis(100),
            retry_max: Duration::from_secs(5),
        }
    }
}

impl StoreConfig {
    /// Sets the retention (`None`: keep everything).
    pub fn with_retention(mut self, retention: Option<Duration>) -> Self {
        self.retention = retention;
        self
    }
    /// Sets how often retention runs.
    pub fn with_retention_interval(mut self, every: Duration) -> Self {
        self.retention_interval = every;
        self
    }
    /// Sets the batch size and delay.
    pub fn with_batching(mut self, rows: usize, delay: Duration) -> Self {
        self.batch_rows = rows;
        self.batch_delay = delay;
        self
    }
    /// Sets the queue length.
    pub fn with_queue_steps(mut self, steps: usize) -> Self {
        self.queue_steps = steps;
        self
    }
}

/// Why the store refused or could not finish a call.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The step carries a value that cannot be stored (non-finite number, empty id, …).
    #[error("invalid fused step: {0}")]
    InvalidStep(String),
    /// The writer has stopped (the server is shutting down).
    #[error("the object store is shut down")]
    Closed,
    /// A read failed.
    #[error(transparent)]
    Storage(#[from] StorageError),
}

enum Message {
    Step(Arc<FusedStep>),
    Revise(Arc<FusedStep>),
    Flush(oneshot::Sender<()>),
    RetainNow(oneshot::Sender<u64>),
}

/// Handle on the store (cheap to clone; the writer stops when the last handle is dropped, after
/// committing what it holds).
#[derive(Clone)]
pub struct ObjectStore {
    db: Db,
    tx: mpsc::Sender<Message>,
}

impl std::fmt::Debug for ObjectStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectStore").finish_non_exhaustive()
    }
}

/// Longest accepted object, camera or class string (bytes).
const MAX_TEXT: usize = 200;
/// Most objects in one step and sources per object: far above any site, small enough that one
/// hostile step cannot make a transaction unbounded.
const MAX_OBJECTS: usize = 10_000;
const MAX_SOURCES: usize = 256;

impl ObjectStore {
    /// Starts the writer task on the current runtime.
    pub fn start(db: Db, config: StoreConfig) -> ObjectStore {
        let (tx, rx) = mpsc::channel(config.queue_steps.max(1));
        tokio::spawn(writer::run(db.clone(), config, rx));
        ObjectStore { db, tx }
    }

    /// Queues a step; waits while the queue is full. Refuses a step with unstorable values.
    pub async fn write(&self, step: Arc<FusedStep>) -> Result<(), StoreError> {
        validate(&step)?;
        self.tx.send(Message::Step(step)).await.map_err(|_| StoreError::Closed)
    }

    /// Queues a smoothed revision of a step written before; waits while the queue is full.
    /// Refuses one with unstorable values.
    pub async fn revise(&self, step: Arc<FusedStep>) -> Result<(), StoreError> {
        validate(&step)?;
        self.tx.send(Message::Revise(step)).await.map_err(|_| StoreError::Closed)
    }

    /// Resolves once every step (and revision) written before this call is committed (waiting out a database outage).
    pub async fn flush(&self) -> Result<(), StoreError> {
        let (done, wait) = oneshot::channel();
        self.tx.send(Message::Flush(done)).await.map_err(|_| StoreError::Closed)?;
        wait.await.map_err(|_| StoreError::Closed)
    }

    /// µs of the newest stored step of the site (`None`: nothing stored), for resuming after a restart.
    pub async fn last_t(&self, site_id: &str) -> Result<Option<i64>, StoreError> {
        Ok(crate::storage::objects::last_t(&self.db, site_id).await?)
    }

    /// Runs a retention pass now (after the steps queued before it) and returns how many positions
    /// it deleted. The writer also runs one every `retention_interval`.
    pub async fn run_retention(&self) -> Result<u64, StoreError> {
        let (done, wait) = oneshot::channel();
        self.tx.send(Message::RetainNow(done)).await.map_err(|_| StoreError::Closed)?;
        wait.await.map_err(|_| StoreError::Closed)
    }
}

fn validate(step: &FusedStep) -> Result<(), StoreError> {
    let bad = |what: String| Err(StoreError::InvalidStep(what));
    // ±1e11 s spans years 1 to 5138: far enough for any site clock, small enough for µs in i64.
    if !(step.t.is_finite() && step.t.abs() < 1e11) {
        return bad(format!("t = {} is not a time in seconds", step.t));
    }
    if step.site_id.is_empty() || step.site_id.len() > MAX_TEXT {
        return bad("the site id is empty or too long".into());
    }
    if step.objects.len() > MAX_OBJECTS {
        return bad(format!("{} objects in one step; at most {MAX_OBJECTS}", step.objects.len()));
    }
    for o in &step.objects {
        if o.sources.len() > MAX_SOURCES {
            return bad(format!("object `{}` has {} sources; at most {MAX_SOURCES}", o.id, o.sources.len()));
        }
        if o.id.is_empty() || o.id.len() > MAX_TEXT || o.class.len() > MAX_TEXT || o.method.len() > MAX_TEXT {
            return bad(format!("object `{}`: an id, class or method is empty or longer than {MAX_TEXT} bytes", o.id));
        }
        let numbers = o.position.iter().chain(&o.wgs84).chain(o.covariance.iter().flatten()).chain(&o.velocity);
        if numbers.clone().any(|v| !v.is_finite()) {
            return bad(format!("object `{}` has a non-finite position, WGS84, covariance or velocity", o.id));
        }
        if o.sources.iter().any(|s| s.camera_id.len() > MAX_TEXT || s.camera.len() > MAX_TEXT) {
            return bad(format!("object `{}`: a source camera id or name is longer than {MAX_TEXT} bytes", o.id));
        }
    }
    Ok(())
}
