//! The site map: placed clouds (UAV ∪ TLS in the site frame) fused into numbered versions, each with
//! its LAZ, levels of detail for the viewer and a report; and, for the live pipeline, the ray
//! marching surface of the current version, built once per version and cached.
//!
//! A build is a job (`map_builds` row), queued when a registration or georef job places a cloud or
//! when asked for over HTTP; builds run one at a time on the blocking pool. Uploading a
//! georeferenced cloud does not build by itself (uploads come in batches; ask with
//! `POST /api/v1/sites/{id}/map`, or let the registration of the TLS stations do it). After a new
//! version is stored, `Changes::map_changed` tells the live pipeline.

pub mod build;
mod builder;
pub mod fuse;
pub mod lod;
pub mod report;
mod surface;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

pub use surface::MapSurface;

use crate::files::DataDir;
use crate::storage::Db;
use crate::twin::Changes;

/// A site's cached surface: the version it belongs to, and the cell its one build fills.
type SurfaceSlot = (i64, Arc<tokio::sync::OnceCell<Arc<sitetwin_tracking::surface::SurfaceMap>>>);

/// The site maps of every site (one per server, shared through `AppState`).
pub struct SiteMaps {
    db: Db,
    files: DataDir,
    changes: Arc<Changes>,
    /// Builds run one at a time (each uses every core).
    build_permit: Arc<tokio::sync::Semaphore>,
    /// Per site: the version whose surface is cached (or being built) and its cell.
    surfaces: Mutex<HashMap<String, SurfaceSlot>>,
}

impl SiteMaps {
    /// The service over `db` and `files`; new versions are announced on `changes`.
    pub fn new(db: Db, files: DataDir, changes: Arc<Changes>) -> Arc<SiteMaps> {
        Arc::new(SiteMaps { db, files, changes, build_permit: Arc::new(tokio::sync::Semaphore::new(1)), surfaces: Mutex::new(HashMap::new()) })
    }
}
