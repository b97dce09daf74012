//! The server's [`SiteSource`]: sites and cameras from storage, the map from the site-map cache,
//! stored steps from the object store, replays from the ingest log.

use std::sync::Arc;

use sitetwin_registration::geodesy::Geodetic;
use sitetwin_tracking::TrackerConfig;
use sitetwin_tracking::multiview::CameraSetup;
use tokio::runtime::Handle;

use super::source::{LiveCamera, LiveMap, SiteSource, SiteState, StoredObject};
use crate::map::SiteMaps;
use crate::storage::ingest::{self, LoggedFrame, ReplayCursor};
use crate::storage::cameras::CameraRow;
use crate::storage::{Db, cameras, objects, sites};

/// See the module docs.
pub struct StoreSource {
    db: Db,
    maps: Arc<SiteMaps>,
    handle: Handle,
}

impl StoreSource {
    /// Over `db` and the site maps; the blocking calls run their queries on `handle`'s runtime.
    pub fn new(db: Db, maps: Arc<SiteMaps>, handle: Handle) -> Arc<StoreSource> {
        Arc::new(StoreSource { db, maps, handle })
    }
}

/// A stored camera as the pipeline uses it.
pub fn live_camera(r: CameraRow) -> LiveCamera {
    LiveCamera {
        setup: CameraSetup {
            name: r.name.clone(),
            camera: r.camera(),
            homography: r.homography(),
            // The server's own detector scores on YOLO's scale, not an outside detector's.
            tracker: r.record.video.is_some().then(TrackerConfig::for_yolo),
        },
        id: r.id,
        revision: r.updated_us,
    }
}

impl SiteSource for StoreSource {
    fn site(&self, site_id: &str) -> Result<SiteState, String> {
        let row = self.handle.block_on(sites::get(&self.db, site_id)).map_err(|e| e.to_string())?;
        Ok(match row {
            None => SiteState::Gone,
            Some(r) => match r.origin {
                None => SiteState::NoOrigin,
                Some(o) => SiteState::Origin(Geodetic { lat: o.lat, lon: o.lon, h: o.h }),
            },
        })
    }

    fn cameras(&self, site_id: &str) -> Result<Vec<LiveCamera>, String> {
        let rows = self.handle.block_on(cameras::list_for_site(&self.db, site_id)).map_err(|e| e.to_string())?;
        Ok(rows.into_iter().map(live_camera).collect())
    }

    fn map(&self, site_id: &str) -> Result<Option<LiveMap>, String> {
        let map = self.handle.block_on(self.maps.surface(&self.db, site_id))?;
        Ok(map.map(|m| LiveMap { version: m.version, surface: m.surface }))
    }

    fn last_stored_us(&self, site_id: &str) -> Result<Option<i64>, String> {
        self.handle.block_on(objects::last_t(&self.db, site_id)).map_err(|e| e.to_string())
    }

    fn stored_at(&self, site_id: &str, t_us: i64) -> Result<Vec<StoredObject>, String> {
        let rows = self.handle.block_on(objects::step_objects(&self.db, site_id, t_us)).map_err(|e| e.to_string())?;
        Ok(rows.into_iter().map(|(id, class, position)| StoredObject { id, class, position }).collect())
    }

    fn replay(&self, site_id: &str, from_us: i64, after: Option<&ReplayCursor>, limit: usize) -> Result<Vec<LoggedFrame>, String> {
        self.handle.block_on(ingest::replay_page(&self.db, site_id, from_us, after, limit)).map_err(|e| e.to_string())
    }
}
