//! One fusion step of one site: every object considered present at time `t`; and the pipeline's
//! output, which also revises stored steps once they are smoothed ([`PipelineOutput`]).

use std::sync::Arc;

use serde::Serialize;

/// A camera track that contributed to an object at this step.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SourceRef {
    /// The camera's server id (`cam_…`).
    pub camera_id: String,
    /// The camera's name (its `id` in `cameras.json`), unique per site.
    pub camera: String,
    /// The camera tracker's track id (restarts when the camera's tracker does).
    pub track: u64,
}

/// One object at one step: the DESIGN.md fused-object fields plus WGS84 and the server's id.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FusedPosition {
    /// Server-assigned object id (`obj_…`), stable across restarts.
    pub id: String,
    /// COCO class name or `equipment`.
    pub class: String,
    /// Ground contact point, site frame (ENU at the site origin), metres.
    pub position: [f64; 3],
    /// The same point in WGS84: latitude and longitude in degrees, ellipsoidal height in metres.
    pub wgs84: [f64; 3],
    /// Position covariance, site frame, m².
    pub covariance: [[f64; 3]; 3],
    /// Velocity, site frame, m/s.
    pub velocity: [f64; 3],
    /// How the position was obtained (`raymarch`, `triangulated`, `homography`, `predicted`).
    pub method: String,
    /// No camera saw the object at this step: the position is predicted from its motion.
    pub predicted: bool,
    /// The position fell back to weaker cues (an occluded foot, …).
    pub degraded: bool,
    /// The camera tracks that saw it at this step.
    pub sources: Vec<SourceRef>,
}

/// Everything present on a site at one time.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FusedStep {
    /// The site's id.
    pub site_id: String,
    /// Site clock, seconds since the Unix epoch.
    pub t: f64,
    /// The map version the positions were computed on (`None`: no map, e.g. homography ground).
    pub map_version: Option<i64>,
    /// The objects.
    pub objects: Vec<FusedPosition>,
}

impl FusedStep {
    /// `t` as integer microseconds, the storage unit.
    pub fn t_micros(&self) -> i64 {
        (self.t * 1e6).round() as i64
    }
}

/// What a site's pipeline emits, in order.
#[derive(Debug, Clone)]
pub enum PipelineOutput {
    /// A live step, filtered from the frames up to it: to the live clients and the store.
    Live(Arc<FusedStep>),
    /// A step already emitted live, its objects smoothed with the frames after it too: revises the
    /// stored positions of these objects at this time (position, covariance, velocity) and nothing
    /// else. An object or time that was not stored, or that retention removed, stays absent.
    Smoothed(Arc<FusedStep>),
}
