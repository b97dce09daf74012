//! The fused object database: objects, the camera tracks bound to them, and their positions.
//!
//! Writes come only from the object store's single writer ([`crate::objects`]) as one
//! [`WriteBatch`] per transaction: multi-row inserts (16 rows per statement on SQLite, 400 on PostgreSQL,
//! see `write`), objects and bindings upserted with their first/last seen
//! widened, positions inserted with `ON CONFLICT DO NOTHING` on the (object, t) key so a re-delivered
//! step adds nothing, and smoothed revisions applied as updates of existing rows on the same key (a
//! revision never creates a row). Reads serve the history API; each is one indexed query.

mod read;
mod write;

use serde::{Deserialize, Serialize};

pub use read::{PositionRead, SiteFilter, TrackPoint, bindings, get_object, latest_positions, objects_in_range, step_objects, trajectory, trajectory_buckets, trajectory_last};
pub(crate) use write::insert_positions;
pub use write::{WriteBatch, delete_empty_objects, delete_positions_before, last_t, progress, write_batch};

/// A stored object.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectRow {
    /// Server id (`obj_…`).
    pub id: String,
    /// The site it belongs to.
    pub site_id: String,
    /// Class (the latest one fusion gave it).
    pub class: String,
    /// First time seen, µs.
    pub first_us: i64,
    /// Last time seen, µs.
    pub last_us: i64,
}

/// A camera track bound to an object.
#[derive(Debug, Clone, PartialEq)]
pub struct BindingRow {
    /// The camera's server id.
    pub camera_id: String,
    /// The camera's name.
    pub camera: String,
    /// The tracker's track id.
    pub track: i64,
    /// First time the track contributed, µs.
    pub first_us: i64,
    /// Last time the track contributed, µs.
    pub last_us: i64,
}

/// A camera track as stored in a position's `sources` (JSON).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceRow {
    /// The camera's server id.
    pub camera_id: String,
    /// The camera's name.
    pub camera: String,
    /// The tracker's track id.
    pub track: u64,
}

/// One stored position of one object.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionRow {
    /// The object.
    pub object_id: String,
    /// Site clock, µs.
    pub t_us: i64,
    /// Site frame x, y, z (m).
    pub position: [f64; 3],
    /// WGS84 latitude, longitude (degrees), ellipsoidal height (m).
    pub wgs84: [f64; 3],
    /// Covariance upper triangle: xx, xy, xz, yy, yz, zz (m²).
    pub covariance: [f64; 6],
    /// Velocity, site frame (m/s).
    pub velocity: [f64; 3],
    /// How the position was obtained.
    pub method: String,
    /// Predicted from motion (no camera saw it).
    pub predicted: bool,
    /// Fell back to weaker cues.
    pub degraded: bool,
    /// Position, covariance and velocity were revised with the frames after it (fixed-lag
    /// smoothing); otherwise as the live pipeline filtered them.
    pub smoothed: bool,
    /// Contributing camera tracks.
    pub sources: Vec<SourceRow>,
    /// Map version the position was computed on.
    pub map_version: Option<i64>,
}
