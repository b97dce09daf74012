//! Where a foot ray meets the terrain model: the guard against rays that slip between sparse
//! ground points, and the refinement of a hit on the ground.
//!
//! The paper's rule puts the hit at the first sample within τ of a map point. Photogrammetric
//! ground is sparse (the synthetic UAV ground has about 0.3 m between points, and real UAV clouds
//! thinned for the map are similar), and a foot ray 30–80 m from a camera 8–10 m up meets it at
//! 6–15°. Two things follow, both measured on the synthetic site with the true extrinsics:
//! - **Slips.** The ray passes through the τ-shell between two points, runs on underground, and
//!   comes out on a far slope (a position metres behind the worker that looks like ground to every
//!   later check) or leaves the map (a quarter of all foot rays did). [`first_crossing`] finds
//!   where such a ray went under the terrain model.
//! - **The τ-shell.** A hit is up to τ above the surface, which at 10° is up to 0.6 m short along
//!   the ray; plane refinement on three or four points per plane leaves 0.10–0.16 m of that.
//!   [`refine_near`] moves a hit on the terrain to where the ray crosses the terrain model, whose
//!   level averages the ground points of a whole cell.
//!
//! The terrain model (DTM, [`SurfaceMap::ground_height`]) is the mean of the ground points per
//! cell. A ray that goes below it by more than a margin has left the ground points: the foot is
//! where it crossed. Crossings are found by sampling the ray every [`STEP_XY`] of horizontal
//! travel, then bisection to [`RESOLUTION`].

use nalgebra::{Point3, Vector3};

use crate::surface::{RayHit, SurfaceMap};

/// Horizontal sampling step along the ray, metres (a quarter of the default 0.5 m DTM cell).
pub const STEP_XY: f64 = 0.125;
/// Bisection stops at this range interval, metres.
pub const RESOLUTION: f64 = 1e-3;

/// The ray's height above the terrain model at range `s`; `None` where the DTM has no height.
fn clearance(map: &SurfaceMap, o: &Point3<f64>, d: &Vector3<f64>, s: f64) -> Option<f64> {
    let p = o + d * s;
    map.ground_height(p.x, p.y).map(|g| p.z - g)
}

/// Range step along a ray for [`STEP_XY`] of horizontal travel (steep rays: one metre of range at most).
fn step(d: &Vector3<f64>) -> f64 {
    STEP_XY / d.xy().norm().max(STEP_XY)
}

/// The first place in `[from, until]` (ranges along the unit ray `o + s·d`) where the ray is more
/// than `margin` below the terrain model, returned as a hit on the terrain where the ray crossed
/// it. `None` when the ray stays above it, starts below it, or the DTM has no height there. Rays
/// that do not descend are not sampled.
pub fn first_crossing(map: &SurfaceMap, o: &Point3<f64>, d: &Vector3<f64>, from: f64, until: f64, margin: f64) -> Option<RayHit> {
    if d.z >= 0.0 || !(until > from) {
        return None;
    }
    // The ray cannot be under ground while it is above the map's highest point.
    let (_, hi) = map.bounds();
    let start = from.max((o.z - hi[2]) / -d.z).max(0.0);
    let step = step(d);
    let mut above_at = None;
    let mut s = start;
    loop {
        match clearance(map, o, d, s) {
            Some(c) if c < -margin => break,
            Some(c) if c >= 0.0 => above_at = Some(s),
            _ => {}
        }
        if s >= until {
            return None;
        }
        s = (s + step).min(until);
    }
    crossing(map, o, d, above_at?, s)
}

/// A hit on the ground moved to where the ray crosses the terrain model, searched within
/// `slack` of the hit's range either way; `None` when the ray does not cross it there.
pub fn refine_near(map: &SurfaceMap, o: &Point3<f64>, d: &Vector3<f64>, hit: &RayHit, slack: f64) -> Option<RayHit> {
    if d.z >= 0.0 {
        return None;
    }
    let step = step(d);
    let first = clearance(map, o, d, hit.range)?;
    // Walk away from the hit (forward when above the terrain, back when under it) until the sign flips.
    let dir = if first >= 0.0 { 1.0 } else { -1.0 };
    let mut s = hit.range;
    while (s - hit.range).abs() < slack {
        let next = (s + dir * step).max(0.0);
        let c = clearance(map, o, d, next)?;
        if (c >= 0.0) != (first >= 0.0) {
            return if dir > 0.0 { crossing(map, o, d, s, next) } else { crossing(map, o, d, next, s) };
        }
        s = next;
    }
    None
}

/// Bisection of the ray's crossing of the terrain between range `lo` (above it) and `hi` (below).
fn crossing(map: &SurfaceMap, o: &Point3<f64>, d: &Vector3<f64>, mut lo: f64, mut hi: f64) -> Option<RayHit> {
    while hi - lo > RESOLUTION {
        let mid = 0.5 * (lo + hi);
        if clearance(map, o, d, mid)? < 0.0 { hi = mid } else { lo = mid }
    }
    let s = 0.5 * (lo + hi);
    let p = o + d * s;
    let point = Point3::new(p.x, p.y, map.ground_height(p.x, p.y)?);
    Some(RayHit { point, range: s, normal: terrain_normal(map, &point), planarity: 1.0, coarse_range: s })
}

/// The DTM's upward normal at `p` by central differences over half a default cell.
fn terrain_normal(map: &SurfaceMap, p: &Point3<f64>) -> Vector3<f64> {
    let h = 0.25;
    let z = |dx: f64, dy: f64| map.ground_height(p.x + dx, p.y + dy);
    match (z(h, 0.0), z(-h, 0.0), z(0.0, h), z(0.0, -h)) {
        (Some(xp), Some(xm), Some(yp), Some(ym)) => Vector3::new(-(xp - xm) / (2.0 * h), -(yp - ym) / (2.0 * h), 1.0).normalize(),
        _ => Vector3::z(),
    }
}
