//! Registration jobs: what was asked (source, target, parameters), where the job is (state, stage,
//! progress, attempts) and how it ended (result or reason).
//!
//! The row is the truth a restart recovers from: every state change is written before it is
//! announced, and the terminal updates are conditional (`WHERE state IN (…)`) so a cancel and a
//! finishing worker cannot overwrite each other — whichever lands first wins.

use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Db, StorageError};
use crate::timestamps::now_micros;

/// Where a job is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JobState {
    /// Waiting for a worker.
    Queued,
    /// Being computed.
    Running,
    /// Finished with a trusted result.
    Succeeded,
    /// Finished without one; `error` says why.
    Failed,
    /// Stopped on request.
    Cancelled,
}

impl JobState {
    /// The name used in the API and the database.
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    /// True once the job can no longer change.
    pub fn is_terminal(self) -> bool {
        matches!(self, JobState::Succeeded | JobState::Failed | JobState::Cancelled)
    }

    fn parse(text: &str) -> Result<JobState, sqlx::Error> {
        Ok(match text {
            "queued" => JobState::Queued,
            "running" => JobState::Running,
            "succeeded" => JobState::Succeeded,
            "failed" => JobState::Failed,
            "cancelled" => JobState::Cancelled,
            other => return Err(sqlx::Error::Decode(format!("unknown job state `{other}`").into())),
        })
    }
}

/// A stored registration job.
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationRow {
    /// Opaque id (`reg_…`).
    pub id: String,
    /// Owning site.
    pub site_id: String,
    /// `cloud` or `georef`.
    pub kind: String,
    /// The cloud that moves.
    pub source_id: String,
    /// The cloud it is aligned onto (`cloud` jobs).
    pub target_id: Option<String>,
    /// The validated request, JSON.
    pub params: String,
    /// State.
    pub state: JobState,
    /// Current or last stage.
    pub stage: Option<String>,
    /// Fraction done, 0..1.
    pub progress: f64,
    /// How many times it was started.
    pub attempts: i64,
    /// Why it failed or was cancelled.
    pub error: Option<String>,
    /// The result JSON, when it finished computing.
    pub result: Option<String>,
    /// Creation time, µs.
    pub created_us: i64,
    /// Start of the latest attempt, µs.
    pub started_us: Option<i64>,
    /// End time, µs.
    pub finished_us: Option<i64>,
}

macro_rules! registration_columns {
    () => {
        "id, site_id, kind, source_id, target_id, params, state, stage, progress, attempts, error, result, \
         created_us, started_us, finished_us"
    };
}

fn from_row(r: &AnyRow) -> Result<RegistrationRow, sqlx::Error> {
    let state: String = r.try_get("state")?;
    Ok(RegistrationRow {
        id: r.try_get("id")?,
        site_id: r.try_get("site_id")?,
        kind: r.try_get("kind")?,
        source_id: r.try_get("source_id")?,
        target_id: r.try_get("target_id")?,
        params: r.try_get("params")?,
        state: JobState::parse(&state)?,
        stage: r.try_get("stage")?,
        progress: r.try_get("progress")?,
        attempts: r.try_get("attempts")?,
        error: r.try_get("error")?,
        result: r.try_get("result")?,
        created_us: r.try_get("created_us")?,
        started_us: r.try_get("started_us")?,
        finished_us: r.try_get("finished_us")?,
    })
}

/// Records a new queued job.
pub async fn insert(db: &Db, j: &RegistrationRow) -> Result<(), StorageError> {
    sqlx::query(concat!(
        "INSERT INTO registrations (",
        registration_columns!(),
        ") VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15)"
    ))
    .bind(&j.id)
    .bind(&j.site_id)
    .bind(&j.kind)
    .bind(&j.source_id)
    .bind(&j.target_id)
    .bind(&j.params)
    .bind(j.state.as_str())
    .bind(&j.stage)
    .bind(j.progress)
    .bind(j.attempts)
    .bind(&j.error)
    .bind(&j.result)
    .bind(j.created_us)
    .bind(j.started_us)
    .bind(j.finished_us)
    .execute(db.pool())
    .await?;
    Ok(())
}

/// One job by id.
pub async fn get(db: &Db, id: &str) -> Result<Option<RegistrationRow>, StorageError> {
    let row = sqlx::query(concat!("SELECT ", registration_columns!(), " FROM registrations WHERE id = $1"))
        .bind(id)
        .fetch_optional(db.pool())
        .await?;
    Ok(row.as_ref().map(from_row).transpose()?)
}

/// A site's jobs, oldest first.
pub async fn list(db: &Db, site_id: &str) -> Result<Vec<RegistrationRow>, StorageError> {
    let rows = sqlx::query(concat!("SELECT ", registration_columns!(), " FROM registrations WHERE site_id = $1 ORDER BY created_us, id"))
        .bind(site_id)
        .fetch_all(db.pool())
        .await?;
    Ok(rows.iter().map(from_row).collect::<Result<_, _>>()?)
}

/// Every job that is queued or running (to recover at start-up), oldest first.
pub async fn unfinished(db: &Db) -> Result<Vec<RegistrationRow>, StorageError> {
    let rows = sqlx::query(concat!(
        "SELECT ",
        registration_columns!(),
        " FROM registrations WHERE state IN ('queued', 'running') ORDER BY created_us, id"
    ))
    .fetch_all(db.pool())
    .await?;
    Ok(rows.iter().map(from_row).collect::<Result<_, _>>()?)
}

/// How many of a site's jobs are queued or running.
pub async fn count_unfinished(db: &Db, site_id: &str) -> Result<i64, StorageError> {
    let row = sqlx::query("SELECT COUNT(*) AS n FROM registrations WHERE site_id = $1 AND state IN ('queued', 'running')")
        .bind(site_id)
        .fetch_one(db.pool())
        .await?;
    Ok(row.try_get::<i64, _>("n")?)
}

/// Queued → running, counting the attempt. `false` when the job is no longer queued (cancelled).
pub async fn start(db: &Db, id: &str) -> Result<bool, StorageError> {
    let done = sqlx::query(
        "UPDATE registrations SET state = 'running', attempts = attempts + 1, started_us = $2, stage = NULL, progress = 0 \
         WHERE id = $1 AND state = 'queued'",
    )
    .bind(id)
    .bind(now_micros())
    .execute(db.pool())
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Records progress of a running job.
pub async fn set_progress(db: &Db, id: &str, stage: &str, progress: f64) -> Result<(), StorageError> {
    sqlx::query("UPDATE registrations SET stage = $2, progress = $3 WHERE id = $1 AND state = 'running'")
        .bind(id)
        .bind(stage)
        .bind(progress)
        .execute(db.pool())
        .await?;
    Ok(())
}

/// Running (or, for `Cancelled` and restart recovery, queued) → a terminal state. `false` when the
/// job had already left those states, e.g. was cancelled while it finished.
pub async fn finish(db: &Db, id: &str, state: JobState, error: Option<&str>, result: Option<&str>) -> Result<bool, StorageError> {
    let done = sqlx::query(
        "UPDATE registrations SET state = $2, error = $3, result = COALESCE($4, result), finished_us = $5, \
         progress = CASE WHEN $2 = 'succeeded' THEN 1.0 ELSE progress END \
         WHERE id = $1 AND state IN ('queued', 'running')",
    )
    .bind(id)
    .bind(state.as_str())
    .bind(error)
    .bind(result)
    .bind(now_micros())
    .execute(db.pool())
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Running → queued again (restart recovery; the attempt counter is kept).
pub async fn requeue(db: &Db, id: &str) -> Result<bool, StorageError> {
    let done = sqlx::query("UPDATE registrations SET state = 'queued', stage = NULL, progress = 0 WHERE id = $1 AND state = 'running'")
        .bind(id)
        .execute(db.pool())
        .await?;
    Ok(done.rows_affected() == 1)
}

/// Overwrites a job's state (tests simulate a crash mid-run with it).
pub async fn force_state(db: &Db, id: &str, state: JobState, attempts: i64) -> Result<(), StorageError> {
    sqlx::query("UPDATE registrations SET state = $2, attempts = $3 WHERE id = $1")
        .bind(id)
        .bind(state.as_str())
        .bind(attempts)
        .execute(db.pool())
        .await?;
    Ok(())
}
