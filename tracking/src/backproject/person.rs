//! A person's ground contact point: the foot ray marched into the map, each hit checked against
//! what a standing person needs (see the module docs of [`super`]), the upper body as the fallback.

use nalgebra::{Point3, Vector3};

use super::{anchors, terrain, box_cut_at_bottom, box_cut_at_top, jacobian, BackprojectConfig, Degradation, FootObservation, GroundPoint};
use crate::camera::Camera;
use crate::detection::{LEFT_ANKLE, RIGHT_ANKLE};
use crate::io::objects::method;
use crate::surface::{RayHit, RayOutcome, SurfaceMap};

/// COCO-17 hips.
const HIPS: [usize; 2] = [11, 12];
/// A hit this close to the DTM is on the terrain, metres.
const ON_TERRAIN: f64 = 0.25;
/// Farthest a hit on the ground is moved along its ray onto the terrain model, metres.
const MAX_REFINE_SLACK: f64 = 2.0;
/// Thickness of the map's surfaces, metres: the spread of the across-plane position.
const SURFACE_STD: f64 = 0.015;

/// See the module docs.
pub fn backproject(camera: &Camera, map: &SurfaceMap, obs: &FootObservation<'_>, cfg: &BackprojectConfig) -> Option<GroundPoint> {
    let (o, d) = camera.pixel_to_ray(&obs.pixel.into())?;
    let ray_std = jacobian::ray_std(camera, &obs.pixel_cov);
    if !feet_hidden(camera, obs, cfg) {
        let mut from = 0.0;
        for attempt in 0..=cfg.max_skips {
            let Some(hit) = first_surface(map, &o, &d, from) else { break };
            if standable(camera, map, obs, &hit, cfg) {
                let covariance = jacobian::on_plane(camera, obs.pixel, &obs.pixel_cov, &hit.point, &hit.normal, SURFACE_STD)? + jacobian::floor(cfg.floor_std);
                let degraded = (attempt > 0).then_some(Degradation::LookedPastOccluder);
                return Some(GroundPoint { position: hit.point, covariance, method: method::RAYMARCH, degraded, ray: Some((o, d)), ray_std });
            }
            // Past the rejected surface's τ-shell: the inside of a scanned object is empty.
            from = super::beyond(&hit, &d, map.config().hit_threshold);
        }
    }
    let anchors = anchors::anchors(&obs.bbox, obs.keypoints, cfg);
    let (position, covariance) = anchors::fit(camera, map, &anchors, cfg)?;
    Some(GroundPoint { position, covariance: covariance + jacobian::floor(cfg.floor_std), method: method::RAYMARCH, degraded: Some(Degradation::UpperBody), ray: None, ray_std })
}

/// The first surface along the ray from range `from`: where the ray went under the terrain model
/// before the march's hit (it slipped between sparse ground points), else the march's hit, moved
/// onto the terrain model when it is on the ground (see [`terrain`]).
fn first_surface(map: &SurfaceMap, o: &Point3<f64>, d: &Vector3<f64>, from: f64) -> Option<RayHit> {
    let outcome = map.march_from(o, d, from);
    let until = match outcome {
        RayOutcome::Hit(h) => h.range,
        RayOutcome::LeftMap { range } => range,
        RayOutcome::OutOfRange => map.config().max_range,
        RayOutcome::StartsOutside | RayOutcome::InvalidRay => return None,
    };
    let tau = map.config().hit_threshold;
    if let Some(slipped) = terrain::first_crossing(map, o, d, from, until, 0.5 * tau) {
        return Some(slipped);
    }
    let hit = *outcome.hit()?;
    let on_terrain = map.ground_height(hit.point.x, hit.point.y).is_some_and(|g| (hit.point.z - g).abs() <= ON_TERRAIN);
    // The hit is at most τ above the surface: along a ray descending at angle θ that is τ / sin θ.
    let slack = (2.0 * tau / d.z.abs().max(0.05)).min(MAX_REFINE_SLACK);
    Some(if on_terrain { terrain::refine_near(map, o, d, &hit, slack).unwrap_or(hit) } else { hit })
}

/// The box bottom is not the foot: it touches the image's bottom edge, or the pose head calls both
/// ankles hidden while it sees the hips.
fn feet_hidden(camera: &Camera, obs: &FootObservation<'_>, cfg: &BackprojectConfig) -> bool {
    if box_cut_at_bottom(camera, &obs.bbox) {
        return true;
    }
    let Some(k) = obs.keypoints else { return false };
    let ankles_hidden = [LEFT_ANKLE, RIGHT_ANKLE].iter().all(|&i| k[i][2] < cfg.hidden_ankle_conf);
    let hips_seen = HIPS.iter().all(|&i| k[i][2] >= cfg.keypoint_conf);
    ankles_hidden && hips_seen
}

/// Whether a person can be standing at `hit`: a walkable slope, not on top of something, and a box
/// as tall as a person there would look.
fn standable(camera: &Camera, map: &SurfaceMap, obs: &FootObservation<'_>, hit: &RayHit, cfg: &BackprojectConfig) -> bool {
    // The terrain model decides first: sparse photogrammetric ground gives noisy local normals, but
    // a hit on the DTM is ground whatever its normal, and one far above it is not.
    let above = map.ground_height(hit.point.x, hit.point.y).map(|g| hit.point.z - g);
    match above {
        Some(a) if a > cfg.max_above_ground => return false,
        Some(a) if a.abs() <= ON_TERRAIN => {}
        _ if hit.normal.z < cfg.min_ground_normal_z => return false,
        _ => {}
    }
    if box_cut_at_top(&obs.bbox) {
        return true;
    }
    match apparent_height_ratio(camera, &hit.point, obs, cfg.person_height) {
        Some(r) => (cfg.height_ratio[0]..=cfg.height_ratio[1]).contains(&r),
        None => false,
    }
}

/// The box's height from its top to the foot pixel over the pixel height of a person of
/// `height` standing at `foot`.
fn apparent_height_ratio(camera: &Camera, foot: &Point3<f64>, obs: &FootObservation<'_>, height: f64) -> Option<f64> {
    let bottom = camera.project(foot)?;
    let top = camera.project(&(foot + Vector3::z() * height))?;
    let predicted = (bottom - top).norm();
    let observed = obs.pixel[1] - obs.bbox.y1;
    (predicted > 1e-6).then(|| observed / predicted)
}
