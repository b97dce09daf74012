//! From a camera track's foot pixel to a ground contact point in the site frame, with its 3D
//! covariance and an honest flag when the position had to fall back to weaker cues.
//!
//! The paper's rule is one ray march: the foot pixel's ray, first sample within τ of the map. Its
//! stated failure is the ray meeting something before the ground — a truck's roof, a wall face, a
//! stack — when the feet are hidden and the box's bottom edge is really the occluder's edge. Here each
//! hit is checked before a worker is put on it ([`person`]):
//! - the surface must be one a person stands on: its normal near vertical, and not far above the
//!   terrain model (the map's DTM) — a truck roof passes the first test and fails the second;
//! - the box must be as tall as a person standing there would appear (the person-height prior
//!   projected at the hit): a box cut short by an occluder and a hit pulled toward the camera both
//!   make it too short;
//! - a foot point at the image's bottom border, or ankles the pose head calls hidden while the hips
//!   are plain, means the box bottom is not the foot.
//!
//! A rejected hit is looked past (the march continues beyond it) a few times; when no surface along
//! the ray passes, the upper body is used instead: the head (box top) and any confident shoulder, hip
//! and knee keypoints are fitted by a standing person of prior height on the DTM ([`anchors`]). Such
//! positions are flagged `degraded`, and their covariance says how much weaker they are.
//!
//! Uncertainty ([`jacobian`]) is the paper's Eq. 3: the pixel covariance pushed through the Jacobian
//! of back-projection (ray ∩ local surface plane), which grows along the ray at grazing angles, plus a
//! small floor for the map's and calibration's own errors.
//!
//! Machines ([`machine`]) are boxes without keypoints: the bottom-centre ray meets the ground at the
//! machine's near edge, and the centre of its footprint lies behind that by about half its depth.

pub mod anchors;
pub mod jacobian;
pub mod machine;
pub mod person;
pub mod terrain;

use nalgebra::{Matrix2, Matrix3, Point3, Vector3};

use crate::camera::Camera;
use crate::detection::{BBox, Keypoint};
use crate::foot::FootSource;
use crate::homography::GroundHomography;
use crate::io::objects::method;
use crate::surface::SurfaceMap;

/// Back-projection parameters. `Default` gives the values below.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackprojectConfig {
    /// Prior standing height of a person, metres. Default 1.75.
    pub person_height: f64,
    /// Its standard deviation, metres. Default 0.12.
    pub person_height_std: f64,
    /// The box's pixel height over the height a standing person at the hit would have must lie in
    /// this range for the hit to be accepted. Default [0.72, 1.4].
    pub height_ratio: [f64; 2],
    /// Minimum up-component of the surface normal a person stands on (cos of the steepest slope).
    /// Default 0.77 (40°).
    pub min_ground_normal_z: f64,
    /// A hit more than this above the DTM is not ground (a roof, a stack's top). Default 0.6 m.
    pub max_above_ground: f64,
    /// How many rejected hits along one ray are looked past before falling back. Default 3.
    pub max_skips: usize,
    /// Isotropic standard deviation added to every position for the map's and the calibration's
    /// errors, metres. Default 0.03.
    pub floor_std: f64,
    /// Keypoints with at least this confidence count as seen. Default 0.5.
    pub keypoint_conf: f32,
    /// Ankles below this confidence with the hips seen mean the feet are hidden. Default 0.3.
    pub hidden_ankle_conf: f32,
    /// Pixel standard deviation of a keypoint used as an anchor, as a fraction of the box height.
    /// Default 0.04.
    pub anchor_std: f64,
}

impl Default for BackprojectConfig {
    fn default() -> Self {
        BackprojectConfig {
            person_height: 1.75,
            person_height_std: 0.12,
            height_ratio: [0.72, 1.4],
            min_ground_normal_z: 0.77,
            max_above_ground: 0.6,
            max_skips: 3,
            floor_std: 0.03,
            keypoint_conf: 0.5,
            hidden_ankle_conf: 0.3,
            anchor_std: 0.04,
        }
    }
}

/// What the 3D stage knows of one camera track at one frame.
#[derive(Debug, Clone, Copy)]
pub struct FootObservation<'a> {
    /// Smoothed foot pixel.
    pub pixel: [f64; 2],
    /// Its 2×2 covariance, px².
    pub pixel_cov: Matrix2<f64>,
    /// Which cue the foot pixel came from.
    pub source: FootSource,
    /// The latest detection's box.
    pub bbox: BBox,
    /// The latest detection's COCO-17 keypoints, when the detector gives them.
    pub keypoints: Option<&'a [Keypoint; 17]>,
    /// Class name (`person`, `truck`, …).
    pub class: &'a str,
}

/// Why a position is degraded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Degradation {
    /// The first surface along the foot ray was rejected; a later one was used.
    LookedPastOccluder,
    /// No acceptable surface along the foot ray: the upper body placed the person on the DTM.
    UpperBody,
    /// Homography or map hit from the bottom of a box cut by the image border.
    BoxCut,
}

/// Where the ground contact point came from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundPoint {
    /// Site-frame contact point.
    pub position: Point3<f64>,
    /// Its covariance, m².
    pub covariance: Matrix3<f64>,
    /// `raymarch` or `homography` (see [`crate::io::objects::method`]).
    pub method: &'static str,
    /// Set when weaker cues were used.
    pub degraded: Option<Degradation>,
    /// The foot ray (camera centre, unit direction), for triangulation across cameras; `None` when
    /// the position did not come from it (upper-body fallback, machines' footprint centres).
    pub ray: Option<(Point3<f64>, Vector3<f64>)>,
    /// Angular standard deviation of that ray, radians.
    pub ray_std: f64,
}

/// The surface positions are found on.
#[derive(Clone, Copy)]
pub enum Ground<'a> {
    /// March rays into the map (the method of the paper and of this project).
    Map(&'a SurfaceMap),
    /// The paper's baseline: this camera's ground-plane homography.
    Homography(&'a GroundHomography),
}

/// Back-projects one observation. `None` when nothing sensible can be said (the ray leaves the map
/// and no fallback applies, or the pixel does not undistort).
pub fn backproject(camera: &Camera, ground: Ground<'_>, obs: &FootObservation<'_>, cfg: &BackprojectConfig) -> Option<GroundPoint> {
    match ground {
        Ground::Map(map) if obs.class == "person" => person::backproject(camera, map, obs, cfg),
        Ground::Map(map) => machine::backproject(camera, map, obs, cfg),
        Ground::Homography(h) => homography(camera, h, obs, cfg),
    }
}

fn homography(camera: &Camera, h: &GroundHomography, obs: &FootObservation<'_>, cfg: &BackprojectConfig) -> Option<GroundPoint> {
    let position = h.to_ground(obs.pixel)?;
    let covariance = jacobian::propagate(obs.pixel, &obs.pixel_cov, |p| h.to_ground(p))? + jacobian::floor(cfg.floor_std);
    let ray = camera.pixel_to_ray(&obs.pixel.into())?;
    let degraded = box_cut_at_bottom(camera, &obs.bbox).then_some(Degradation::BoxCut);
    Some(GroundPoint { position, covariance, method: method::HOMOGRAPHY, degraded, ray: Some(ray), ray_std: jacobian::ray_std(camera, &obs.pixel_cov) })
}

/// Whether the box touches the image's bottom edge (so its bottom is not the object's).
pub(crate) fn box_cut_at_bottom(camera: &Camera, b: &BBox) -> bool {
    b.y2 >= camera.height as f64 - 1.5
}

/// Whether the box touches the image's top edge (so its height says nothing of the object's).
pub(crate) fn box_cut_at_top(b: &BBox) -> bool {
    b.y1 <= 0.5
}

/// Where to resume marching to look past a rejected hit: beyond the surface's τ-shell, which the
/// ray crosses over `2τ / |n·d|` (capped for rays that graze it).
pub(crate) fn beyond(hit: &crate::surface::RayHit, d: &Vector3<f64>, tau: f64) -> f64 {
    hit.range + 2.0 * tau / hit.normal.dot(d).abs().max(0.2)
}
