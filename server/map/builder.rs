//! Map build jobs: queued in the database, run one at a time on the blocking pool, recovered at
//! start-up (a build is idempotent, so an interrupted one simply runs again).

use std::sync::Arc;

use super::SiteMaps;
use super::build::{MapInput, build_map};
use crate::storage::maps::{self, MapBuildRow, MapVersionRow};
use crate::storage::{StorageError, clouds, placements, sites};
use crate::timestamps::now_micros;

impl SiteMaps {
    /// Queues a build of `site_id`'s map; `reason` says why (shown in the build's JSON). A build of
    /// the site that is queued and not started yet already covers the request and is returned
    /// instead, so several stations registered in a row make one version, not one each.
    pub async fn request_build(self: &Arc<Self>, site_id: &str, reason: &str) -> Result<MapBuildRow, StorageError> {
        if let Some(pending) = maps::queued_build(&self.db, site_id).await? {
            return Ok(pending);
        }
        let row = maps::insert_build(&self.db, site_id, &crate::ids::new_id("map"), reason).await?;
        self.spawn(row.id.clone());
        Ok(row)
    }

    /// Queues again the builds a stop interrupted; returns how many.
    pub async fn resume(self: &Arc<Self>) -> Result<usize, StorageError> {
        let builds = maps::unfinished_builds(&self.db).await?;
        for b in &builds {
            self.spawn(b.id.clone());
        }
        Ok(builds.len())
    }

    fn spawn(self: &Arc<Self>, build_id: String) {
        let this = self.clone();
        tokio::spawn(async move {
            let Ok(_permit) = this.build_permit.clone().acquire_owned().await else { return };
            if let Err(e) = this.run(&build_id).await {
                tracing::warn!(build = %build_id, error = %e, "map build could not be recorded");
            }
        });
    }

    async fn run(&self, build_id: &str) -> Result<(), StorageError> {
        let Some(build) = maps::get_build(&self.db, build_id).await? else { return Ok(()) };
        maps::set_build_state(&self.db, build_id, "running", None, None).await?;
        let Some(site) = sites::get(&self.db, &build.site_id).await? else {
            return maps::set_build_state(&self.db, build_id, "failed", Some("the site was deleted"), None).await;
        };
        let mut inputs = Vec::new();
        for c in clouds::list(&self.db, &site.id).await? {
            if let Some(p) = placements::effective(&self.db, &c).await? {
                inputs.push(MapInput {
                    path: self.files.cloud_dir(&c.id).join(&c.file_name),
                    cloud_id: c.id,
                    kind: c.kind,
                    crs: c.crs,
                    by_crs: p.by_crs,
                    transform: p.transform,
                });
            }
        }
        let version = maps::get_version(&self.db, &site.id, None).await?.map_or(1, |v| v.version + 1);
        let dir = self.files.map_dir(&site.id);
        let origin = site.origin.map(|o| sitetwin_registration::geodesy::Geodetic { lat: o.lat, lon: o.lon, h: o.h });
        let started = std::time::Instant::now();
        let built = tokio::task::spawn_blocking(move || build_map(&inputs, origin, &dir, version))
            .await
            .unwrap_or_else(|e| Err(format!("the map build crashed: {e}")));
        let built = match built {
            Ok(b) => b,
            Err(e) => {
                tracing::warn!(site = %site.id, error = %e, "map build failed");
                return maps::set_build_state(&self.db, build_id, "failed", Some(&e), None).await;
            }
        };
        let row = MapVersionRow {
            site_id: site.id.clone(),
            version,
            build_id: build_id.to_string(),
            points: built.points as i64,
            bytes: built.bytes as i64,
            min: built.min,
            max: built.max,
            sources: serde_json::to_string(&built.sources).unwrap_or_default(),
            report: serde_json::to_string(&built.report).unwrap_or_default(),
            lod: serde_json::to_string(&built.lod).unwrap_or_default(),
            created_us: now_micros(),
        };
        maps::insert_version(&self.db, &row).await?;
        // The version is current once stored: tell the live pipeline before the build reads as
        // done, so whoever sees `succeeded` also sees the notice.
        self.changes.map_changed(&site.id);
        maps::set_build_state(&self.db, build_id, "succeeded", None, Some(version)).await?;
        tracing::info!(site = %site.id, version, points = built.points, seconds = started.elapsed().as_secs_f64(), "map version built");
        Ok(())
    }
}
