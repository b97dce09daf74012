//! The foot point: where a worker stands in the image, as the construction-site paper defines it —
//! the midpoint of the two ankles (COCO-17 keypoints 15, 16) when both are confident, the bottom
//! centre of the box otherwise — smoothed over time with its 2×2 pixel covariance.
//!
//! The 3D stage back-projects this point into the site map, so it needs both the point and how far
//! to trust it. A small constant-velocity Kalman filter per track gives both: the state is
//! `[u, v, du, dv]` in pixels per frame; measurement noise is proportional to the box height, tighter
//! for ankles than for the box bottom (a box's bottom edge jitters with legs and occlusion), and
//! inflated for low keypoint confidence; process noise is proportional to the box height too, so a
//! near (large) worker may move more pixels per frame.

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::detection::Detection;
use crate::error::{Result, TrackingError};

/// Which cue the latest foot measurement came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FootSource {
    /// Midpoint of two confident ankles.
    Ankles,
    /// Bottom centre of the box (ankles missing or not confident): weaker, "degraded" in fusion.
    BoxBottom,
}

/// Foot filter parameters; all standard deviations are fractions of the box height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FootConfig {
    /// Both ankles need at least this keypoint confidence to be used. Default 0.5.
    pub min_ankle_conf: f32,
    /// Std of an ankle-midpoint measurement at confidence 1 (scaled by 1/conf). Default 0.02.
    pub ankle_std: f64,
    /// Horizontal std of a box-bottom measurement. Default 0.05.
    pub box_std_u: f64,
    /// Vertical std of a box-bottom measurement. Default 0.08.
    pub box_std_v: f64,
    /// Std of the per-frame velocity change (random acceleration). Default 0.01.
    pub accel_std: f64,
    /// Smallest std of an ankle-midpoint measurement, pixels: keypoints of a small person are no
    /// better than a few pixels however tight the box. Default 2.0.
    #[serde(default = "default_ankle_floor")]
    pub ankle_floor_px: f64,
}

fn default_ankle_floor() -> f64 {
    2.0
}

impl Default for FootConfig {
    fn default() -> Self {
        FootConfig {
            min_ankle_conf: 0.5,
            ankle_std: 0.02,
            box_std_u: 0.05,
            box_std_v: 0.08,
            accel_std: 0.01,
            ankle_floor_px: 2.0,
        }
    }
}

impl FootConfig {
    /// Checks every std is finite and positive and the confidence in [0, 1].
    pub fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.min_ankle_conf) {
            return Err(TrackingError::Config(
                "foot.min_ankle_conf must be in [0, 1]".into(),
            ));
        }
        for (n, v) in [
            ("ankle_std", self.ankle_std),
            ("box_std_u", self.box_std_u),
            ("box_std_v", self.box_std_v),
            ("accel_std", self.accel_std),
            ("ankle_floor_px", self.ankle_floor_px),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(TrackingError::Config(format!(
                    "foot.{n} = {v} must be finite and > 0"
                )));
            }
        }
        Ok(())
    }

    /// The foot measurement of a detection: point, 2×2 covariance, and its source. With confident
    /// ankles, their midpoint and the box bottom are combined by their covariances (both see the
    /// feet then; which is sharper depends on the person's size in the image).
    pub fn measure(&self, det: &Detection) -> ([f64; 2], Matrix2<f64>, FootSource) {
        let h = det.bbox.height().max(1.0);
        let (su, sv) = (self.box_std_u * h, self.box_std_v * h);
        let box_cov = Matrix2::from_diagonal(&Vector2::new(su * su, sv * sv));
        let bottom = det.bbox.bottom_centre();
        match det.ankle_midpoint(self.min_ankle_conf) {
            Some((p, conf)) => {
                let s = (self.ankle_std * h).max(self.ankle_floor_px) / (conf as f64).max(0.05);
                let ankle_info = 1.0 / (s * s);
                let (iu, iv) = (1.0 / (su * su), 1.0 / (sv * sv));
                let u = (ankle_info * p[0] + iu * bottom[0]) / (ankle_info + iu);
                let v = (ankle_info * p[1] + iv * bottom[1]) / (ankle_info + iv);
                let cov = Matrix2::from_diagonal(&Vector2::new(1.0 / (ankle_info + iu), 1.0 / (ankle_info + iv)));
                ([u, v], cov, FootSource::Ankles)
            }
            None => (bottom, box_cov, FootSource::BoxBottom),
        }
    }
}

/// Smoothed foot point of one track: `[u, v, du, dv]` and its covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct FootState {
    x: Vector4<f64>,
    p: Matrix4<f64>,
    source: FootSource,
    scale: f64,
}

impl FootState {
    /// Starts at a detection's foot measurement with unknown (broad) velocity.
    pub fn new(cfg: &FootConfig, det: &Detection) -> Self {
        let (z, r, source) = cfg.measure(det);
        let scale = det.bbox.height().max(1.0);
        let mut p = Matrix4::zeros();
        p.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
        let vs = 0.05 * scale;
        p[(2, 2)] = vs * vs;
        p[(3, 3)] = vs * vs;
        FootState {
            x: Vector4::new(z[0], z[1], 0.0, 0.0),
            p,
            source,
            scale,
        }
    }

    /// One frame ahead (constant velocity, random-acceleration noise).
    pub fn predict(&mut self, cfg: &FootConfig) {
        let f = Matrix4::new(
            1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
        );
        let q = cfg.accel_std * self.scale;
        let q2 = q * q;
        // Discrete white-noise acceleration model, dt = 1.
        let mut qm = Matrix4::zeros();
        for a in 0..2 {
            qm[(a, a)] = q2 / 4.0;
            qm[(a, a + 2)] = q2 / 2.0;
            qm[(a + 2, a)] = q2 / 2.0;
            qm[(a + 2, a + 2)] = q2;
        }
        self.x = f * self.x;
        self.p = f * self.p * f.transpose() + qm;
    }

    /// Kalman correction with the detection's foot measurement.
    pub fn update(&mut self, cfg: &FootConfig, det: &Detection) {
        let (z, r, source) = cfg.measure(det);
        self.scale = det.bbox.height().max(1.0);
        let s = self.p.fixed_view::<2, 2>(0, 0) + r;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = self.p.fixed_view::<4, 2>(0, 0) * s_inv;
        let innov = Vector2::new(z[0] - self.x[0], z[1] - self.x[1]);
        self.x += k * innov;
        self.p -= k * self.p.fixed_view::<2, 4>(0, 0);
        self.p = (self.p + self.p.transpose()) * 0.5;
        self.source = source;
    }

    /// Squared Mahalanobis distance of a detection's foot measurement from the predicted foot point,
    /// under the sum of both covariances. `None` if that sum is singular.
    pub fn mahalanobis2(&self, cfg: &FootConfig, det: &Detection) -> Option<f64> {
        let (z, r, _) = cfg.measure(det);
        let s = self.p.fixed_view::<2, 2>(0, 0) + r;
        let inv = s.try_inverse()?;
        let d = Vector2::new(z[0] - self.x[0], z[1] - self.x[1]);
        Some((d.transpose() * inv * d)[(0, 0)])
    }

    /// Applies a 2×3 affine `[R | t]` (camera motion compensation) to the point and its velocity.
    pub fn warp(&mut self, m: &[[f64; 3]; 2]) {
        let r = Matrix2::new(m[0][0], m[0][1], m[1][0], m[1][1]);
        let mut big = Matrix4::zeros();
        big.fixed_view_mut::<2, 2>(0, 0).copy_from(&r);
        big.fixed_view_mut::<2, 2>(2, 2).copy_from(&r);
        self.x = big * self.x;
        self.x[0] += m[0][2];
        self.x[1] += m[1][2];
        self.p = big * self.p * big.transpose();
    }

    /// Smoothed `[u, v]` in the input's pixel convention.
    pub fn point(&self) -> [f64; 2] {
        [self.x[0], self.x[1]]
    }

    /// 2×2 covariance of [`Self::point`] in pixels², row-major.
    pub fn covariance(&self) -> [[f64; 2]; 2] {
        [
            [self.p[(0, 0)], self.p[(0, 1)]],
            [self.p[(1, 0)], self.p[(1, 1)]],
        ]
    }

    /// Source of the latest measurement.
    pub fn source(&self) -> FootSource {
        self.source
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detection::{BBox, COCO17_KEYPOINTS, LEFT_ANKLE, RIGHT_ANKLE};

    fn det_at(x: f64, ankles: Option<f32>) -> Detection {
        let mut d = Detection::new(BBox::from_tlwh(x, 0.0, 40.0, 100.0), 0.9);
        if let Some(c) = ankles {
            let mut k = Box::new([[0.0f32; 3]; COCO17_KEYPOINTS]);
            k[LEFT_ANKLE] = [x as f32 + 10.0, 96.0, c];
            k[RIGHT_ANKLE] = [x as f32 + 30.0, 98.0, c];
            d.keypoints = Some(k);
        }
        d
    }

    #[test]
    fn uses_ankles_when_confident_and_box_bottom_otherwise() {
        let cfg = FootConfig::default();
        let f = FootState::new(&cfg, &det_at(0.0, Some(0.9)));
        // Ankle midpoint (20, 97) and box bottom (20, 100) combined by their variances: the ankles'
        // 2.2 px against the box bottom's 8 px vertically.
        let [u, v] = f.point();
        let (wa, wb) = (1.0 / (2.0f64 / 0.9).powi(2), 1.0 / 64.0);
        assert!((u - 20.0).abs() < 1e-9 && (v - (wa * 97.0 + wb * 100.0) / (wa + wb)).abs() < 1e-4, "{u} {v}");
        assert_eq!(f.source(), FootSource::Ankles);
        let f = FootState::new(&cfg, &det_at(0.0, Some(0.2)));
        assert_eq!(f.point(), [20.0, 100.0]);
        assert_eq!(f.source(), FootSource::BoxBottom);
        // Ankles are trusted more than the box bottom.
        let a = FootState::new(&cfg, &det_at(0.0, Some(1.0))).covariance();
        let b = FootState::new(&cfg, &det_at(0.0, None)).covariance();
        assert!(a[1][1] < b[1][1]);
    }

    #[test]
    fn smoothing_follows_constant_motion_and_shrinks_uncertainty() {
        let cfg = FootConfig::default();
        let mut f = FootState::new(&cfg, &det_at(0.0, None));
        let v0 = f.covariance()[0][0];
        for k in 1..=30 {
            f.predict(&cfg);
            f.update(&cfg, &det_at(2.0 * k as f64, None));
        }
        assert!((f.point()[0] - 80.0).abs() < 1.0, "{:?}", f.point());
        assert!(f.covariance()[0][0] < v0);
    }
}
