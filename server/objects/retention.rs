//! Retention: positions older than `retention` before each site's newest stored step go, a chunk at
//! a time, then the objects left without any position (and their bindings).
//!
//! The horizon is measured from the site's newest step, not the wall clock: a site replaying an
//! offline scenario on a clock that starts at 0 keeps its history, and for a live site the two agree.

use super::StoreConfig;
use crate::storage::Db;
use crate::storage::objects;

/// One pass over every site; returns the positions deleted. Errors are logged and the pass ends
/// (the next one retries).
pub(super) async fn run(db: &Db, config: &StoreConfig) -> u64 {
    let Some(keep) = config.retention else { return 0 };
    let keep_us = i64::try_from(keep.as_micros()).unwrap_or(i64::MAX);
    let sites = match objects::progress(db).await {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!(error = %e, "retention skipped");
            return 0;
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
                }
                Err(e) => {
                    tracing::warn!(error = %e, site, "retention stopped");
                    return deleted;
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
    deleted
}
