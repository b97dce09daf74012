//! The ray-marching surface of a site's current map version, built on the blocking pool once per
//! version and shared: concurrent callers wait for the one build; a new version replaces the cached
//! one (older surfaces live on only in the hands of callers still using them).

use std::sync::Arc;

use sitetwin_tracking::surface::{SurfaceConfig, SurfaceMap};

use super::SiteMaps;
use super::build::laz_path;
use crate::storage::{Db, maps};

/// A site's surface and the map version it was built from.
#[derive(Clone)]
pub struct MapSurface {
    /// The map version.
    pub version: i64,
    /// The surface structure.
    pub surface: Arc<SurfaceMap>,
}

impl SiteMaps {
    /// The surface of `site_id`'s current map version; `None` when the site has no map yet.
    pub async fn surface(&self, db: &Db, site_id: &str) -> Result<Option<MapSurface>, String> {
        let Some(v) = maps::get_version(db, site_id, None).await.map_err(|e| e.to_string())? else { return Ok(None) };
        let cell = {
            let mut cache = self.surfaces.lock().unwrap_or_else(|e| e.into_inner());
            let entry = cache.entry(site_id.to_string()).or_insert_with(|| (v.version, Arc::new(tokio::sync::OnceCell::new())));
            if entry.0 != v.version {
                *entry = (v.version, Arc::new(tokio::sync::OnceCell::new()));
            }
            entry.1.clone()
        };
        let path = laz_path(&self.files.map_dir(site_id), v.version);
        let surface = cell
            .get_or_try_init(|| async move {
                tokio::task::spawn_blocking(move || -> Result<Arc<SurfaceMap>, String> {
                    let (cloud, _) = sitetwin_registration::io::read_file(&path).map_err(|e| format!("reading the map {}: {e}", path.display()))?;
                    SurfaceMap::build(&cloud.points, SurfaceConfig::default()).map(Arc::new).map_err(|e| e.to_string())
                })
                .await
                .map_err(|e| format!("building the surface crashed: {e}"))?
            })
            .await?
            .clone();
        Ok(Some(MapSurface { version: v.version, surface }))
    }
}
