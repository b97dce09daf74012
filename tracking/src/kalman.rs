//! The constant-velocity Kalman filter on `(cx, cy, w, h)` that BoT-SORT uses, stateless: it maps
//! `(mean, covariance)` to `(mean, covariance)` and holds only its noise weights, so one filter
//! serves every track and a track's state is plain data.
//!
//! State: `[cx, cy, w, h, vcx, vcy, vw, vh]`, one step per frame. Process and measurement noise are
//! proportional to the box size, with BoT-SORT's weights (position 1/20, velocity 1/160): a track's
//! uncertainty scales with how big (how close) the object is.

use nalgebra::{SMatrix, SVector};

/// The 8-dimensional state mean.
pub type Mean = SVector<f64, 8>;
/// The 8×8 state covariance.
pub type Covariance = SMatrix<f64, 8, 8>;
/// A measurement `[cx, cy, w, h]`.
pub type Measurement = SVector<f64, 4>;

/// Noise weights of the filter. `Default` is BoT-SORT's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KalmanXywh {
    /// Position/size noise per unit of box size. Default 1/20.
    pub std_weight_position: f64,
    /// Velocity noise per unit of box size. Default 1/160.
    pub std_weight_velocity: f64,
}

impl Default for KalmanXywh {
    fn default() -> Self {
        KalmanXywh {
            std_weight_position: 1.0 / 20.0,
            std_weight_velocity: 1.0 / 160.0,
        }
    }
}

impl KalmanXywh {
    /// A new track's state from its first measurement: zero velocity, position std 2·wp·size,
    /// velocity std 10·wv·size.
    pub fn initiate(&self, z: &Measurement) -> (Mean, Covariance) {
        let mut mean = Mean::zeros();
        mean.fixed_rows_mut::<4>(0).copy_from(z);
        let (wp, wv) = (self.std_weight_position, self.std_weight_velocity);
        let (w, h) = (z[2], z[3]);
        let std = [
            2.0 * wp * w,
            2.0 * wp * h,
            2.0 * wp * w,
            2.0 * wp * h,
            10.0 * wv * w,
            10.0 * wv * h,
            10.0 * wv * w,
            10.0 * wv * h,
        ];
        let cov =
            Covariance::from_diagonal(&SVector::<f64, 8>::from_iterator(std.iter().map(|s| s * s)));
        (mean, cov)
    }

    /// One frame ahead: `x ← F x`, `P ← F P Fᵀ + Q`, with `Q` from the current box size (as
    /// BoT-SORT).
    pub fn predict(&self, mean: &Mean, cov: &Covariance) -> (Mean, Covariance) {
        let (wp, wv) = (self.std_weight_position, self.std_weight_velocity);
        let (w, h) = (mean[2], mean[3]);
        let q = [
            wp * w,
            wp * h,
            wp * w,
            wp * h,
            wv * w,
            wv * h,
            wv * w,
            wv * h,
        ];
        let mut m = *mean;
        for i in 0..4 {
            m[i] += mean[i + 4];
        }
        // F P Fᵀ with F = [[I, I], [0, I]] written out blockwise: cheaper than two 8×8 products.
        let p = cov;
        let mut out = Covariance::zeros();
        for i in 0..4 {
            for j in 0..4 {
                let (a, b, c, d) = (p[(i, j)], p[(i, j + 4)], p[(i + 4, j)], p[(i + 4, j + 4)]);
                out[(i, j)] = a + b + c + d;
                out[(i, j + 4)] = b + d;
                out[(i + 4, j)] = c + d;
                out[(i + 4, j + 4)] = d;
            }
        }
        for (i, s) in q.iter().enumerate() {
            out[(i, i)] += s * s;
        }
        (m, out)
    }

    /// Measurement-space projection `(H x, H P Hᵀ + R)`; `R` has std `wp·size` scaled by
    /// `noise_scale` (1 for BoT-SORT; the score-aware default shrinks it for confident detections).
    pub fn project(
        &self,
        mean: &Mean,
        cov: &Covariance,
        noise_scale: f64,
    ) -> (Measurement, SMatrix<f64, 4, 4>) {
        let wp = self.std_weight_position;
        let (w, h) = (mean[2], mean[3]);
        let r = [wp * w, wp * h, wp * w, wp * h];
        let mut s: SMatrix<f64, 4, 4> = cov.fixed_view::<4, 4>(0, 0).into_owned();
        for (i, v) in r.iter().enumerate() {
            s[(i, i)] += v * v * noise_scale;
        }
        (mean.fixed_rows::<4>(0).into_owned(), s)
    }

    /// The Kalman correction with measurement `z`. Falls back to the prediction when the innovation
    /// covariance is not positive definite (only possible for degenerate zero-size boxes).
    pub fn update(
        &self,
        mean: &Mean,
        cov: &Covariance,
        z: &Measurement,
        noise_scale: f64,
    ) -> (Mean, Covariance) {
        let (proj, s) = self.project(mean, cov, noise_scale);
        let Some(chol) = s.cholesky() else {
            return (*mean, *cov);
        };
        // K = P Hᵀ S⁻¹; P Hᵀ is the first four columns of P.
        let pht: SMatrix<f64, 8, 4> = cov.fixed_view::<8, 4>(0, 0).into_owned();
        let kt = chol.solve(&pht.transpose());
        let k = kt.transpose();
        let innovation = z - proj;
        let new_mean = mean + k * innovation;
        let new_cov = cov - k * s * kt;
        (new_mean, new_cov)
    }
}

/// `[cx, cy, w, h]` of a mean.
pub fn measurement_of(mean: &Mean) -> Measurement {
    mean.fixed_rows::<4>(0).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    /// Hand computation for a box (cx 100, cy 50, w 20, h 40), weights 1/20 and 1/160:
    /// initiate std = [2, 4, 2, 4, 1.25, 2.5, 1.25, 2.5]; predict adds Q = diag(1, 4, 1, 4,
    /// 1/64, 1/16, 1/64, 1/16) to F P Fᵀ, so var(cx) = 4 + 1.5625 + 1 = 6.5625, cov(cx, vcx) =
    /// 1.5625, var(vcx) = 1.578125. Updating with cx = 102: S = 6.5625 + 1, gain(cx) = 6.5625/7.5625.
    #[test]
    fn predict_and_update_match_hand_computation() {
        let kf = KalmanXywh::default();
        let z = Measurement::new(100.0, 50.0, 20.0, 40.0);
        let (m0, p0) = kf.initiate(&z);
        let want0 = [4.0, 16.0, 4.0, 16.0, 1.5625, 6.25, 1.5625, 6.25];
        for i in 0..8 {
            assert!(close(p0[(i, i)], want0[i]), "initiate var {i}");
        }
        let (m1, p1) = kf.predict(&m0, &p0);
        assert_eq!(m1, m0);
        assert!(close(p1[(0, 0)], 6.5625));
        assert!(close(p1[(1, 1)], 26.25));
        assert!(close(p1[(0, 4)], 1.5625));
        assert!(close(p1[(4, 0)], 1.5625));
        assert!(close(p1[(4, 4)], 1.578125));
        assert!(close(p1[(5, 5)], 6.3125));
        assert!(close(p1[(0, 1)], 0.0));

        let (m2, p2) = kf.update(&m1, &p1, &Measurement::new(102.0, 50.0, 20.0, 40.0), 1.0);
        assert!(close(m2[0], 100.0 + 2.0 * 6.5625 / 7.5625));
        assert!(close(m2[4], 2.0 * 1.5625 / 7.5625));
        assert!(close(m2[1], 50.0));
        assert!(close(p2[(0, 0)], 6.5625 - 6.5625 * 6.5625 / 7.5625));
        assert!(close(p2[(0, 4)], 1.5625 - 6.5625 * 1.5625 / 7.5625));
        assert!(close(p2[(4, 4)], 1.578125 - 1.5625 * 1.5625 / 7.5625));
    }

    #[test]
    fn constant_velocity_is_extrapolated() {
        let kf = KalmanXywh::default();
        let mut m = Mean::zeros();
        m[0] = 10.0;
        m[2] = 5.0;
        m[3] = 10.0;
        m[4] = 2.0;
        let (m1, _) = kf.predict(&m, &Covariance::identity());
        assert!(close(m1[0], 12.0));
    }
}
