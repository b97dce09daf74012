//! What the caller can set, and what comes back.

use serde::Serialize;

use crate::camera::{Extrinsics, Intrinsics};
use crate::error::{Result, TrackingError};

/// Settings of [`super::calibrate`]; [`Default`] suits clicked correspondences on HD images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationOptions {
    /// RANSAC inlier gate on the reprojection error, pixels. Default 8 px: several times a careful
    /// click's error (1–2 px), far below a swapped or mistyped point's.
    pub ransac_threshold_px: f64,
    /// Most RANSAC samples drawn; fewer when the inlier ratio found so far makes 99.9 % confidence
    /// of an all-inlier sample certain earlier. Default 500 (enough for 50 % outliers). Samples
    /// come from a fixed-seed generator: the same input gives the same result.
    pub ransac_iterations: usize,
    /// Also refine one scale on both focal lengths (aspect ratio and principal point kept), for
    /// intrinsics known only approximately. Default false.
    pub refine_focal: bool,
    /// Refuse (error) when the final inlier RMSE exceeds this many pixels. Default `None`.
    pub max_rmse_px: Option<f64>,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions { ransac_threshold_px: 8.0, ransac_iterations: 500, refine_focal: false, max_rmse_px: None }
    }
}

impl CalibrationOptions {
    /// With another inlier gate (pixels).
    pub fn with_ransac_threshold_px(self, px: f64) -> Self {
        CalibrationOptions { ransac_threshold_px: px, ..self }
    }
    /// With another RANSAC sample limit.
    pub fn with_ransac_iterations(self, n: usize) -> Self {
        CalibrationOptions { ransac_iterations: n, ..self }
    }
    /// With focal-length refinement on or off.
    pub fn with_refine_focal(self, on: bool) -> Self {
        CalibrationOptions { refine_focal: on, ..self }
    }
    /// With an RMSE limit (pixels).
    pub fn with_max_rmse_px(self, px: Option<f64>) -> Self {
        CalibrationOptions { max_rmse_px: px, ..self }
    }

    /// Errors on a gate or limit that is not a positive finite number, or zero iterations.
    pub fn validate(&self) -> Result<()> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.ransac_threshold_px) {
            return Err(TrackingError::Input(format!("ransac_threshold_px must be a positive number of pixels, not {}", self.ransac_threshold_px)));
        }
        if self.ransac_iterations == 0 {
            return Err(TrackingError::Input("ransac_iterations must be at least 1".into()));
        }
        if let Some(m) = self.max_rmse_px.filter(|m| !positive(*m)) {
            return Err(TrackingError::Input(format!("max_rmse_px must be a positive number of pixels, not {m}")));
        }
        Ok(())
    }
}

/// Which minimal solver gave the pose Levenberg–Marquardt started from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Solver {
    /// EPnP, for site points spread in 3D.
    Epnp,
    /// Homography decomposition, for site points on (or near) one plane.
    Planar,
}

impl std::fmt::Display for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Solver::Epnp => "epnp",
            Solver::Planar => "planar",
        })
    }
}

/// A calibrated pose and how well it explains the correspondences.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Calibration {
    /// Site → camera transform, `x_cam = R X_site + t`.
    pub extrinsics: Extrinsics,
    /// The input intrinsics, or with the refined focal length when asked for.
    pub intrinsics: Intrinsics,
    /// Root mean square of the inliers' reprojection errors, pixels.
    pub rmse_px: f64,
    /// Reprojection error of every input correspondence (inlier or not) in input order, pixels;
    /// `f64::INFINITY` for a site point that does not project (behind the camera or outside the
    /// lens model's valid radius).
    pub residuals_px: Vec<f64>,
    /// Whether each correspondence is an inlier (residual below the RANSAC gate), in input order.
    pub inliers: Vec<bool>,
    /// The minimal solver that initialised the refinement.
    pub solver: Solver,
    /// Levenberg–Marquardt iterations, summed over the refinement rounds.
    pub iterations: usize,
}

impl Calibration {
    /// Number of inliers.
    pub fn inlier_count(&self) -> usize {
        self.inliers.iter().filter(|i| **i).count()
    }
}
