//! What a site's pipeline needs from the rest of the server, behind one trait so the pipeline can be
//! driven by the server's storage or, in tests, by a scenario in memory.
//!
//! The methods block: they are called from the pipeline's own thread, never from the async executor.

use std::sync::Arc;

use sitetwin_registration::geodesy::Geodetic;
use sitetwin_tracking::multiview::CameraSetup;
use sitetwin_tracking::surface::SurfaceMap;

use crate::storage::ingest::{LoggedFrame, ReplayCursor};

/// A calibrated camera of the site, as the pipeline uses it.
#[derive(Debug, Clone)]
pub struct LiveCamera {
    /// Server id (`cam_…`).
    pub id: String,
    /// Model and ground homography; `setup.name` is the camera's name.
    pub setup: CameraSetup,
    /// Changes whenever the camera is edited (its last update time), so a recalibration is noticed.
    pub revision: i64,
}

/// A map version's surface.
#[derive(Clone)]
pub struct LiveMap {
    /// The map version.
    pub version: i64,
    /// Its ray-marching structure.
    pub surface: Arc<SurfaceMap>,
}

/// A site as the pipeline needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SiteState {
    /// Deleted: the pipeline stops.
    Gone,
    /// It has no geodetic origin yet, so no WGS84 positions: the pipeline waits for one.
    NoOrigin,
    /// Its origin (the site frame is ENU there).
    Origin(Geodetic),
}

/// An object as stored at one step.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredObject {
    /// Its server id.
    pub id: String,
    /// Its class.
    pub class: String,
    /// Site-frame position.
    pub position: [f64; 3],
}

impl std::fmt::Debug for LiveMap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "LiveMap(version {})", self.version)
    }
}

/// See the module docs.
pub trait SiteSource: Send + Sync + 'static {
    /// Whether the site exists and where its origin is.
    fn site(&self, site_id: &str) -> Result<SiteState, String>;
    /// The site's calibrated cameras.
    fn cameras(&self, site_id: &str) -> Result<Vec<LiveCamera>, String>;
    /// The current map version, if the site has one.
    fn map(&self, site_id: &str) -> Result<Option<LiveMap>, String>;
    /// Time (µs) of the newest stored fusion step of the site.
    fn last_stored_us(&self, site_id: &str) -> Result<Option<i64>, String>;
    /// The objects of the stored step at exactly `t_us` (id, class, site position): after a
    /// restart the replayed objects take these ids back, so identities survive it.
    fn stored_at(&self, site_id: &str, t_us: i64) -> Result<Vec<StoredObject>, String>;
    /// Logged frames at or after `from_us`, after `after`, in time order, at most `limit`.
    fn replay(&self, site_id: &str, from_us: i64, after: Option<&ReplayCursor>, limit: usize) -> Result<Vec<LoggedFrame>, String>;
}
