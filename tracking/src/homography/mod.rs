//! The ground-plane homography baseline the paper compares ray marching with.
//!
//! A user clicks pixel ↔ site pairs on the ground; a homography fitted to them (normalised DLT,
//! then Levenberg–Marquardt on the transfer error in metres: `dlt`) maps an undistorted pixel to
//! ground (x, y), and z comes from the least-squares plane `z = a x + b y + c` through the clicked
//! site points. On flat ground that is exact; on uneven terrain it is biased — the point of the
//! comparison. Pixels are undistorted with the camera's distortion first, since a homography is a
//! pinhole relation.

mod dlt;

use nalgebra::{Matrix3, Point3, Vector2, Vector3};

use crate::camera::{Correspondence, Intrinsics};
use crate::error::{Result, TrackingError};
use crate::surface::SurfaceMap;

/// Spread ratio (smaller over larger 2D spread) under which points count as collinear.
const COLLINEAR_RATIO: f64 = 1e-8;

/// A fitted ground homography.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundHomography {
    intrinsics: Intrinsics,
    /// Undistorted pixel (homogeneous) → ground (x, y, w).
    h: Matrix3<f64>,
    /// `z = plane[0] x + plane[1] y + plane[2]`.
    plane: [f64; 3],
    /// Sign of `w` in front of the camera (on the fit points).
    side: f64,
    rmse: f64,
}

impl GroundHomography {
    /// Fits the homography to ground correspondences (≥ 4, neither pixels nor site points
    /// collinear, all finite). Pixels are undistorted with `intrinsics` first; errors name the
    /// offending input.
    pub fn fit(intrinsics: &Intrinsics, correspondences: &[Correspondence]) -> Result<GroundHomography> {
        if correspondences.len() < 4 {
            return Err(TrackingError::Input(format!(
                "a ground homography needs at least 4 correspondences, got {}",
                correspondences.len()
            )));
        }
        if let Some(i) = correspondences.iter().position(|c| !c.pixel.iter().chain(&c.site).all(|v| v.is_finite())) {
            return Err(TrackingError::Input(format!("correspondence {i} has a non-finite value")));
        }
        let mut pixels = Vec::with_capacity(correspondences.len());
        for (i, c) in correspondences.iter().enumerate() {
            pixels.push(undistort(intrinsics, c.pixel).ok_or_else(|| {
                TrackingError::Input(format!("correspondence {i}: pixel {:?} cannot be undistorted with this lens model", c.pixel))
            })?);
        }
        let ground: Vec<Vector2<f64>> = correspondences.iter().map(|c| Vector2::new(c.site[0], c.site[1])).collect();
        if dlt::spread_ratio(&pixels) < COLLINEAR_RATIO || dlt::spread_ratio(&ground) < COLLINEAR_RATIO {
            return Err(TrackingError::Input("the ground correspondences are collinear (pixels or site x–y): a homography is undetermined".into()));
        }
        let h = dlt::fit(&pixels, &ground).ok_or_else(|| TrackingError::Input("the homography fit degenerated".into()))?;
        let plane = fit_plane(correspondences).ok_or_else(|| TrackingError::Input("no ground plane through the site points".into()))?;
        let w_sum: f64 = pixels.iter().map(|p| (h * Vector3::new(p.x, p.y, 1.0)).z).sum();
        let mut out = GroundHomography { intrinsics: *intrinsics, h, plane, side: w_sum.signum(), rmse: 0.0 };
        let mut sq = 0.0;
        for c in correspondences {
            let g = out.to_ground(c.pixel).ok_or_else(|| TrackingError::Input("a fit point maps behind the horizon".into()))?;
            sq += (g - Point3::from(c.site)).norm_squared();
        }
        out.rmse = (sq / correspondences.len() as f64).sqrt();
        Ok(out)
    }

    /// The ground point seen at a (distorted, as observed) pixel; `None` at or beyond the
    /// horizon and where the pixel cannot be undistorted.
    pub fn to_ground(&self, pixel: [f64; 2]) -> Option<Point3<f64>> {
        if !pixel.iter().all(|v| v.is_finite()) {
            return None;
        }
        let p = undistort(&self.intrinsics, pixel)?;
        let m = self.h * Vector3::new(p.x, p.y, 1.0);
        if !(m.z * self.side > 1e-12 * m.norm()) {
            return None;
        }
        let (x, y) = (m.x / m.z, m.y / m.z);
        Some(Point3::new(x, y, self.plane[0] * x + self.plane[1] * y + self.plane[2]))
    }

    /// Transfer RMSE on the fit points: 3D distance between `to_ground(pixel)` and the site point,
    /// metres.
    pub fn rmse_m(&self) -> f64 {
        self.rmse
    }

    /// The homography, undistorted pixel → ground (x, y), scaled to unit Frobenius norm.
    pub fn matrix(&self) -> Matrix3<f64> {
        self.h
    }
}

/// Undistorted pixel coordinates (`fx·x_n + cx`, `fy·y_n + cy`) of an observed pixel.
fn undistort(k: &Intrinsics, pixel: [f64; 2]) -> Option<Vector2<f64>> {
    let d = Vector2::new((pixel[0] - k.cx) / k.fx, (pixel[1] - k.cy) / k.fy);
    let n = k.distortion.undistort(d)?;
    Some(Vector2::new(k.fx * n.x + k.cx, k.fy * n.y + k.cy))
}

/// Least-squares `z = a x + b y + c` through the site points (centred for conditioning).
fn fit_plane(correspondences: &[Correspondence]) -> Option<[f64; 3]> {
    let n = correspondences.len() as f64;
    let c = correspondences.iter().fold(Vector3::zeros(), |s, k| s + Vector3::from(k.site)) / n;
    let (mut m, mut r) = (nalgebra::Matrix2::zeros(), Vector2::zeros());
    for k in correspondences {
        let (x, y, z) = (k.site[0] - c.x, k.site[1] - c.y, k.site[2] - c.z);
        m += Vector2::new(x, y) * Vector2::new(x, y).transpose();
        r += Vector2::new(x, y) * z;
    }
    let ab = m.try_inverse()? * r;
    Some([ab.x, ab.y, c.z - ab.x * c.x - ab.y * c.y])
}

/// The correspondences whose site point lies within `tol` metres (vertically) of the map's DTM —
/// the ones on the ground, as a user would pick them for the homography.
pub fn ground_correspondences(map: &SurfaceMap, correspondences: &[Correspondence], tol: f64) -> Vec<Correspondence> {
    correspondences
        .iter()
        .filter(|c| map.ground_height(c.site[0], c.site[1]).is_some_and(|g| (c.site[2] - g).abs() <= tol))
        .copied()
        .collect()
}
