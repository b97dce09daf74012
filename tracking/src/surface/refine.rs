//! Sub-voxel refinement of a coarse hit: intersect the ray with the local plane.
//!
//! The paper's rule stops τ before the surface along its normal, i.e. `τ / cos θ` early along a ray
//! at incidence θ (0.58 m at 10° grazing with τ = 0.1 m). Intersecting the ray with the local
//! plane removes that bias. The plane is looked up at the map point that caused the hit, the ray
//! is intersected with it, and the plane at the intersection is used once more (a grazing ray's
//! intersection can lie a plane cell further on). An intersection is accepted only inside the band
//! the coarse hit allows, `[t_c − τ, t_c + τ/|n·d| + τ]`, and for `|n·d| ≥ 0.05` (≈ 3° grazing);
//! otherwise the hit falls back to the ray point nearest the hit map point.

use nalgebra::Vector3;

use super::outcome::RayHit;
use super::planes::Plane;

/// Below this `|n·d|` the ray is taken as parallel to the plane.
const MIN_INCIDENCE_COS: f64 = 0.05;

/// Refines the coarse hit at `t_coarse` caused by map point `p_star` (grid coordinates, unit `d`).
/// The returned hit's point is in grid coordinates; the caller shifts it to the site frame.
pub(crate) fn refine(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    t_coarse: f64,
    p_star: &Vector3<f64>,
    tau: f64,
    plane_at: impl Fn(&Vector3<f64>) -> Option<Plane>,
) -> RayHit {
    let mut accepted: Option<(f64, Plane)> = None;
    let mut probe = *p_star;
    for _ in 0..2 {
        let Some(plane) = plane_at(&probe) else { break };
        let n = plane.normal();
        let cos = n.dot(d);
        if cos.abs() < MIN_INCIDENCE_COS {
            break;
        }
        let t = n.dot(&(plane.centroid() - o)) / cos;
        if !(t >= t_coarse - tau && t <= t_coarse + tau / cos.abs() + tau) {
            break;
        }
        accepted = Some((t, plane));
        probe = o + d * t;
    }
    let facing = |n: Vector3<f64>| if n.dot(d) > 0.0 { -n } else { n };
    let (range, normal, planarity) = match accepted {
        Some((t, plane)) => (t, facing(plane.normal()), plane.planarity as f64),
        None => {
            let t = d.dot(&(p_star - o)).max(t_coarse);
            match plane_at(p_star) {
                Some(plane) => (t, facing(plane.normal()), plane.planarity as f64),
                None => (t, -d, 0.0),
            }
        }
    };
    RayHit { point: (o + d * range).into(), range, normal, planarity, coarse_range: t_coarse }
}
