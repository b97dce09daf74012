//! The ingest log (`ingest_frames`): detection frames as they arrived, until the positions computed
//! from them are stored. Written by [`crate::ingest`]'s group-commit writer, read back in time order
//! when a site's pipeline replays after a restart or once its map exists.

use sqlx::Row;

use super::{Db, StorageError};

/// One logged frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LoggedFrame {
    /// Owning site.
    pub site_id: String,
    /// The camera's server id.
    pub camera_id: String,
    /// The camera's frame number.
    pub frame: u64,
    /// Frame time, µs on the site clock.
    pub t_us: i64,
    /// The detection line as received (DESIGN.md JSONL, one frame).
    pub line: String,
}

/// Where a replay stopped: the key of the last frame returned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplayCursor {
    /// Its time, µs.
    pub t_us: i64,
    /// Its camera.
    pub camera_id: String,
    /// Its frame number.
    pub frame: u64,
}

/// Rows per INSERT statement (6 parameters each; well under both backends' parameter limits):
/// a batch goes in the largest of these that fit, so only a few statement texts exist and each
/// stays prepared in the connection's cache (a text per batch size would be prepared afresh at
/// every group commit).
const STATEMENT_ROWS: [usize; 5] = [256, 64, 16, 4, 1];

/// `frames` cut into [`STATEMENT_ROWS`]-sized pieces.
fn pieces(frames: &[LoggedFrame]) -> Vec<&[LoggedFrame]> {
    let mut out = Vec::new();
    let mut rest = frames;
    while !rest.is_empty() {
        let n = STATEMENT_ROWS.iter().copied().find(|&n| n <= rest.len()).unwrap_or(1);
        let (piece, tail) = rest.split_at(n);
        out.push(piece);
        rest = tail;
    }
    out
}

/// Inserts the frames inside `tx`; returns, per frame, whether it was new (`false`: the same camera,
/// time and frame number were logged before — a re-send, or a repeat earlier in `frames`).
/// `received_us` stamps this batch alone; with `retry`, rows already carrying that stamp are the
/// batch's own from an attempt whose commit succeeded unseen, and count as new.
pub async fn append(tx: &mut sqlx::Transaction<'_, sqlx::Any>, frames: &[LoggedFrame], received_us: i64, retry: bool) -> Result<Vec<bool>, StorageError> {
    let mut inserted = std::collections::HashSet::new();
    if retry {
        // Rare (only after a failed commit), so a scan without an index on the stamp is fine.
        let rows = sqlx::query("SELECT camera_id, t_us, frame FROM ingest_frames WHERE received_us = $1").bind(received_us).fetch_all(&mut **tx).await?;
        for row in rows {
            inserted.insert((row.try_get::<String, _>(0)?, row.try_get::<i64, _>(1)?, row.try_get::<i64, _>(2)?));
        }
    }
    for chunk in pieces(frames) {
        let mut sql = String::from("INSERT INTO ingest_frames (site_id, camera_id, frame, t_us, received_us, line) VALUES ");
        for k in 0..chunk.len() {
            let b = k * 6;
            if k > 0 {
                sql.push(',');
            }
            sql.push_str(&format!("(${},${},${},${},${},${})", b + 1, b + 2, b + 3, b + 4, b + 5, b + 6));
        }
        sql.push_str(" ON CONFLICT DO NOTHING RETURNING camera_id, t_us, frame");
        // Only placeholders are formatted into the text; every value is bound.
        let mut q = sqlx::query(sqlx::AssertSqlSafe(sql));
        for f in chunk {
            q = q.bind(&f.site_id).bind(&f.camera_id).bind(f.frame as i64).bind(f.t_us).bind(received_us).bind(&f.line);
        }
        for row in q.fetch_all(&mut **tx).await? {
            let key: (String, i64, i64) = (row.try_get(0)?, row.try_get(1)?, row.try_get(2)?);
            inserted.insert(key);
        }
    }
    // A key is new once: a frame given twice in one call is new the first time only.
    Ok(frames.iter().map(|f| inserted.remove(&(f.camera_id.clone(), f.t_us, f.frame as i64))).collect())
}

/// Up to `limit` frames of `site_id` with `t_us >= from_us`, after `after` if given, in
/// (time, camera, frame) order.
pub async fn replay_page(db: &Db, site_id: &str, from_us: i64, after: Option<&ReplayCursor>, limit: usize) -> Result<Vec<LoggedFrame>, StorageError> {
    let rows = match after {
        None => {
            sqlx::query(
                "SELECT camera_id, frame, t_us, line FROM ingest_frames WHERE site_id = $1 AND t_us >= $2 \
                 ORDER BY t_us, camera_id, frame LIMIT $3",
            )
            .bind(site_id)
            .bind(from_us)
            .bind(limit as i64)
            .fetch_all(db.pool())
            .await?
        }
        Some(c) => {
            sqlx::query(
                "SELECT camera_id, frame, t_us, line FROM ingest_frames WHERE site_id = $1 AND t_us >= $2 \
                 AND (t_us > $3 OR (t_us = $3 AND (camera_id > $4 OR (camera_id = $4 AND frame > $5)))) \
                 ORDER BY t_us, camera_id, frame LIMIT $6",
            )
            .bind(site_id)
            .bind(from_us)
            .bind(c.t_us)
            .bind(&c.camera_id)
            .bind(c.frame as i64)
            .bind(limit as i64)
            .fetch_all(db.pool())
            .await?
        }
    };
    rows.into_iter()
        .map(|r| {
            Ok(LoggedFrame {
                site_id: site_id.to_string(),
                camera_id: r.try_get(0)?,
                frame: r.try_get::<i64, _>(1)?.max(0) as u64,
                t_us: r.try_get(2)?,
                line: r.try_get(3)?,
            })
        })
        .collect::<Result<_, sqlx::Error>>()
        .map_err(StorageError::from)
}

/// Sites that have logged frames at or after their own `from_us` (for replay at start-up): every site
/// with any logged frame, with the time of its newest frame.
pub async fn sites_with_frames(db: &Db) -> Result<Vec<(String, i64)>, StorageError> {
    let rows = sqlx::query("SELECT site_id, MAX(t_us) FROM ingest_frames GROUP BY site_id").fetch_all(db.pool()).await?;
    rows.into_iter().map(|r| Ok((r.try_get(0)?, r.try_get(1)?))).collect::<Result<_, sqlx::Error>>().map_err(StorageError::from)
}

/// Time (µs) of the newest logged frame of `site_id`, if it has any.
pub async fn newest_frame_us(db: &Db, site_id: &str) -> Result<Option<i64>, StorageError> {
    let row = sqlx::query("SELECT MAX(t_us) FROM ingest_frames WHERE site_id = $1").bind(site_id).fetch_one(db.pool()).await?;
    Ok(row.try_get::<Option<i64>, _>(0)?)
}

/// Forgets the frames of `site_id` older than `before_us` (their positions are stored).
pub async fn prune(db: &Db, site_id: &str, before_us: i64) -> Result<u64, StorageError> {
    let r = sqlx::query("DELETE FROM ingest_frames WHERE site_id = $1 AND t_us < $2").bind(site_id).bind(before_us).execute(db.pool()).await?;
    Ok(r.rows_affected())
}
