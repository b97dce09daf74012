//! Retention: positions older than `retention` before each site's newest stored step go, a chunk at
//! a time, then the objects left without any position (and their bindings).
//!
//! The horizon is measured from the site's newest step, not the wall clock: a site replaying an
//! offline scenario on a clock that starts at 0 keeps its history, and for a live site the two agree.

use super::StoreConfig;
use crate::storage::Db;
use crate::storage::objects;

/// What a pass did.
pub(super) struct Pass {
    /// Positions deleted.
    pub deleted: u64,
    /// False when the time budget ran out with old rows left (run again soon).
    pub finished: bool,
}

/// One pass over every site, stopping early once `budget` is spent (the writer holds back batches
/// meanwhile, so a large backlog is worked off in slices). Errors are logged and end the pass; the
/// next one retries.
pub(super) async fn run(db: &Db, config: &StoreConfig, budget: Option<std::time::Duration>) -> Pass {
    let started = std::time::Instant::now();
    let out_of_time = || budget.is_some_and(|b| started.elapsed() >= b);
    let Some(keep) = config.retention else { return Pass { deleted: 0, finished: true } };
    let keep_us = i64::try_from(keep.as_micros()).unwrap_or(i64::MAX);
    let sites = match objects::progress(db).await {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!(error = %e, "retention skipped");
            return Pass { deleted: 0, finished: true };
        }
    };
    let chunk = config.retention_chunk.max(1) as i64;
    let mut deleted = 0;
    for (site, last_us) in sites {
        let before = last_us.saturating_sub(keep_us);
        loop {
            match objects::delete_positions_before(db, &site, before, chunk).await {
                Ok(n) => {
                    deleted += n;
                    if n < chunk as u64 {
                        break;
                    }
                    if out_of_time() {
                        return Pass { deleted, finished: false };
                    }
                }
                Err(e) => {
                    tracing::warn!(error = %e, site, "retention stopped");
                    return Pass { deleted, finished: true };
                }
            }
        }
        if let Err(e) = objects::delete_empty_objects(db, &site, before).await {
            tracing::warn!(error = %e, site, "retention could not remove empty objects");
        }
    }
    if deleted > 0 {
        tracing::info!(deleted, "retention removed old positions");
    }
    Pass { deleted, finished: true }
}
