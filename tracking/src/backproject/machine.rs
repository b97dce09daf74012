//! A machine's ground position: the centre of its footprint.
//!
//! The box's bottom-centre ray meets the ground at the machine's near lower edge. The footprint's
//! centre lies behind that, along the horizontal view direction, by half the machine's depth as seen
//! from the camera. For a footprint `a × b` at yaw `ψ` to the view, the visible width is
//! `W = a|cos ψ| + b|sin ψ|` and the depth `D = a|sin ψ| + b|cos ψ|`; their sum lies between `a + b`
//! and `√2 (a + b)`, so `D ≈ 1.2 (a + b) − W`, clamped to `[min(a, b), max(a, b)]`, with `W` measured
//! from the box width at the hit's range. The class priors are typical site machines.

use nalgebra::{Point3, Vector3};

use super::{jacobian, BackprojectConfig, Degradation, FootObservation, GroundPoint};
use crate::camera::Camera;
use crate::io::objects::method;
use crate::surface::{RayOutcome, SurfaceMap};

/// Footprint (short, long side) priors, metres.
fn footprint(class: &str) -> Option<(f64, f64)> {
    match class {
        "truck" => Some((2.5, 8.0)),
        "bus" => Some((2.5, 11.0)),
        "car" => Some((1.8, 4.5)),
        "equipment" => Some((3.0, 5.5)),
        _ => None,
    }
}

/// See the module docs.
pub fn backproject(camera: &Camera, map: &SurfaceMap, obs: &FootObservation<'_>, cfg: &BackprojectConfig) -> Option<GroundPoint> {
    let (o, d) = camera.pixel_to_ray(&obs.pixel.into())?;
    let ray_std = jacobian::ray_std(camera, &obs.pixel_cov);
    let mut from = 0.0;
    let mut found = None;
    for _ in 0..=cfg.max_skips {
        let RayOutcome::Hit(hit) = map.march_from(&o, &d, from) else { break };
        let on_ground = hit.normal.z >= cfg.min_ground_normal_z
            && map.ground_height(hit.point.x, hit.point.y).is_none_or(|g| hit.point.z - g <= cfg.max_above_ground);
        if on_ground {
            found = Some(hit);
            break;
        }
        from = super::beyond(&hit, &d, map.config().hit_threshold);
    }
    let hit = found?;
    let mut covariance = jacobian::on_plane(camera, obs.pixel, &obs.pixel_cov, &hit.point, &hit.normal, 0.02)? + jacobian::floor(cfg.floor_std);
    let mut position = hit.point;
    let horizontal = Vector3::new(d.x, d.y, 0.0);
    if let (Some((a, b)), Some(h)) = (footprint(obs.class), horizontal.try_normalize(1e-9)) {
        let width = obs.bbox.width() * hit.range / camera.intrinsics.fx;
        let depth = (1.2 * (a + b) - width).clamp(a, b);
        let centre = hit.point + h * (0.5 * depth);
        let z = map.ground_height(centre.x, centre.y).unwrap_or(hit.point.z);
        position = Point3::new(centre.x, centre.y, z);
        let spread = 0.25 * (b - a);
        covariance += h * h.transpose() * spread * spread + Vector3::new(-h.y, h.x, 0.0) * Vector3::new(-h.y, h.x, 0.0).transpose() * (0.1 * a).powi(2);
    }
    let degraded = super::box_cut_at_bottom(camera, &obs.bbox).then_some(Degradation::BoxCut);
    Some(GroundPoint { position, covariance, method: method::RAYMARCH, degraded, ray: None, ray_std })
}
