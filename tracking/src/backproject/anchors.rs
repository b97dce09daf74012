//! The upper-body fallback: where must a standing person of plausible height be for their head
//! (box top) and any confidently seen shoulders, hips and knees to appear where they do?
//!
//! Unknowns are the ground position `(x, y)` and the body height `H`; the foot is on the terrain model
//! (`z = g(x, y)`, the map's DTM, which is the ground *under* the truck whose roof the foot ray hit).
//! Each anchor `k` is a body point at a fixed fraction `f_k` of the height, so its predicted pixel is
//! `π(x, y, g(x, y) + f_k H)`; a Gauss–Newton fit minimises the anchors' pixel residuals plus the
//! height prior. Its inverse normal matrix is the covariance: large along the view direction (a
//! height error moves the person along the ray), which is what fusion needs to down-weight it.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Point3, Vector2, Vector3};

use super::BackprojectConfig;
use crate::camera::Camera;
use crate::detection::{BBox, Keypoint};
use crate::surface::SurfaceMap;

/// COCO-17 index and fraction of standing height (a typical adult's proportions).
const BODY: [(usize, f64); 9] = [(0, 0.935), (1, 0.945), (2, 0.945), (5, 0.82), (6, 0.82), (11, 0.53), (12, 0.53), (13, 0.285), (14, 0.285)];

/// Smallest pixel std of an anchor.
const ANCHOR_FLOOR_PX: f64 = 2.5;

/// One body point seen in the image.
#[derive(Debug, Clone, Copy)]
pub struct Anchor {
    /// Pixel.
    pub pixel: Vector2<f64>,
    /// Fraction of the standing height.
    pub fraction: f64,
    /// Pixel standard deviation.
    pub std: f64,
}

/// The head (box top centre, unless the box touches the image top) and the confident keypoints.
pub fn anchors(bbox: &BBox, keypoints: Option<&[Keypoint; 17]>, cfg: &BackprojectConfig) -> Vec<Anchor> {
    // Keypoints of a small person are no better than a few pixels, however tight the box.
    let std = (cfg.anchor_std * bbox.height()).max(ANCHOR_FLOOR_PX);
    let mut out = Vec::new();
    if !super::box_cut_at_top(bbox) {
        out.push(Anchor { pixel: Vector2::new(0.5 * (bbox.x1 + bbox.x2), bbox.y1), fraction: 1.0, std: 1.5 * std });
    }
    if let Some(k) = keypoints {
        for (i, fraction) in BODY {
            let [u, v, c] = k[i];
            if c >= cfg.keypoint_conf {
                out.push(Anchor { pixel: Vector2::new(u as f64, v as f64), fraction, std });
            }
        }
    }
    out
}

/// The fitted ground point and its covariance, or `None` (no anchor, off the DTM, no convergence).
///
/// Uneven ground can put the head ray at head height above the terrain more than once (over a pit's
/// rim and again inside it): the fit starts from each such place and keeps the best.
pub fn fit(camera: &Camera, map: &SurfaceMap, anchors: &[Anchor], cfg: &BackprojectConfig) -> Option<(Point3<f64>, Matrix3<f64>)> {
    let top = anchors.iter().max_by(|a, b| a.fraction.total_cmp(&b.fraction))?;
    initial(camera, map, top, cfg)
        .into_iter()
        .filter_map(|x| fit_from(camera, map, anchors, cfg, x))
        .min_by(|a, b| a.2.total_cmp(&b.2))
        .map(|(p, c, _)| (p, c))
}

fn fit_from(camera: &Camera, map: &SurfaceMap, anchors: &[Anchor], cfg: &BackprojectConfig, mut x: Vector3<f64>) -> Option<(Point3<f64>, Matrix3<f64>, f64)> {
    let residuals = |s: &Vector3<f64>| -> Option<Vec<f64>> {
        let g = map.ground_height(s.x, s.y)?;
        let mut r = Vec::with_capacity(2 * anchors.len() + 1);
        for a in anchors {
            let p = camera.project(&Point3::new(s.x, s.y, g + a.fraction * s.z))?;
            r.push((p.x - a.pixel.x) / a.std);
            r.push((p.y - a.pixel.y) / a.std);
        }
        r.push((s.z - cfg.person_height) / cfg.person_height_std);
        Some(r)
    };
    let mut normal = Matrix3::zeros();
    for _ in 0..10 {
        let r0 = residuals(&x)?;
        let mut jac = vec![Vector3::zeros(); r0.len()];
        for axis in 0..3 {
            let h = if axis == 2 { 1e-3 } else { 1e-3 * (1.0 + x.xy().norm() * 1e-3) };
            let mut xp = x;
            xp[axis] += h;
            let rp = residuals(&xp)?;
            for (row, (a, b)) in rp.iter().zip(&r0).enumerate() {
                jac[row][axis] = (a - b) / h;
            }
        }
        normal = jac.iter().map(|j| j * j.transpose()).sum();
        let grad: Vector3<f64> = jac.iter().zip(&r0).map(|(j, r)| j * *r).sum();
        let step = (normal + Matrix3::identity() * 1e-9).try_inverse()? * -grad;
        x += step;
        if step.norm() < 1e-4 {
            break;
        }
    }
    let cost: f64 = residuals(&x)?.iter().map(|r| r * r).sum();
    let cov_xyh = normal.try_inverse()?;
    let g = map.ground_height(x.x, x.y)?;
    let slope = |axis: usize| {
        let mut a = x;
        a[axis] += 0.25;
        let mut b = x;
        b[axis] -= 0.25;
        Some((map.ground_height(a.x, a.y)? - map.ground_height(b.x, b.y)?) / 0.5)
    };
    let (gx, gy) = (slope(0).unwrap_or(0.0), slope(1).unwrap_or(0.0));
    let a = Matrix3x2::new(1.0, 0.0, 0.0, 1.0, gx, gy);
    let cov_xy: Matrix2<f64> = cov_xyh.fixed_view::<2, 2>(0, 0).into();
    let cov = a * cov_xy * a.transpose();
    let ok = cov.iter().all(|v| v.is_finite()) && x.z > 0.5 * cfg.person_height && x.z < 1.6 * cfg.person_height;
    ok.then(|| (Point3::new(x.x, x.y, g), cov, cost))
}

/// Starts: along the top anchor's ray, the points `H₀·f` above the DTM (up to four).
fn initial(camera: &Camera, map: &SurfaceMap, top: &Anchor, cfg: &BackprojectConfig) -> Vec<Vector3<f64>> {
    let mut starts = Vec::new();
    let Some((o, d)) = camera.pixel_to_ray(&top.pixel) else { return starts };
    let want = top.fraction * cfg.person_height;
    let above = |lambda: f64| -> Option<f64> {
        let p = o + d * lambda;
        Some(p.z - map.ground_height(p.x, p.y)? - want)
    };
    let (mut lo, mut step) = (0.5, 0.5);
    let mut prev: Option<f64> = None;
    while lo < map.config().max_range {
        let hi = lo + step;
        if let (Some(a), Some(b)) = (prev.or_else(|| above(lo)), above(hi))
            && a > 0.0
            && b <= 0.0
        {
            let (mut l, mut h) = (lo, hi);
            for _ in 0..30 {
                let m = 0.5 * (l + h);
                match above(m) {
                    Some(v) if v > 0.0 => l = m,
                    _ => h = m,
                }
            }
            let p = o + d * (0.5 * (l + h));
            starts.push(Vector3::new(p.x, p.y, cfg.person_height));
            if starts.len() == 4 {
                break;
            }
        }
        prev = above(hi);
        lo = hi;
        step = (step * 1.05).min(2.0);
    }
    starts
}
