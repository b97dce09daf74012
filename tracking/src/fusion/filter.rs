//! A 3D constant-velocity Kalman filter for one object's ground contact point.
//!
//! State `[x, y, z, vx, vy, vz]` in metres and m/s; process noise is white acceleration with
//! separate horizontal and vertical spectral densities (people turn and stop in the plane, while
//! their height only follows the terrain). Measurements are positions with their own covariance
//! (each camera's back-projection gives one), so updates from several cameras at different times are
//! simply sequential updates at their own timestamps.

use nalgebra::{Matrix3, Matrix6, Matrix3x6, Point3, Vector3, Vector6};

/// Filter state and covariance at time `t`.
#[derive(Debug, Clone, PartialEq)]
pub struct CvFilter {
    /// Time of the state, seconds.
    pub t: f64,
    x: Vector6<f64>,
    p: Matrix6<f64>,
}

/// `H`: the position part of the state.
fn h() -> Matrix3x6<f64> {
    Matrix3x6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
}

impl CvFilter {
    /// A filter at rest at `position`, with the measurement's covariance and `speed_std` on the velocity.
    pub fn new(t: f64, position: &Point3<f64>, covariance: &Matrix3<f64>, speed_std: f64) -> Self {
        let mut x = Vector6::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&position.coords);
        let mut p = Matrix6::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(covariance);
        p.fixed_view_mut::<3, 3>(3, 3).copy_from(&Matrix3::from_diagonal(&Vector3::new(speed_std * speed_std, speed_std * speed_std, 0.01 * speed_std * speed_std)));
        CvFilter { t, x, p }
    }

    /// Position.
    pub fn position(&self) -> Point3<f64> {
        Point3::from(self.x.fixed_rows::<3>(0).into_owned())
    }

    /// Velocity.
    pub fn velocity(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    /// Position covariance.
    pub fn position_covariance(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// The state predicted to `t` (unchanged when `t` is not later), with white-acceleration noise of
    /// spectral density `q_h` (horizontal) and `q_v` (vertical), m²/s³, and velocity decaying with time
    /// constant `velocity_tau` seconds (coasting objects slow down instead of flying off).
    pub fn predicted(&self, t: f64, q_h: f64, q_v: f64, velocity_tau: f64) -> CvFilter {
        let dt = t - self.t;
        if !(dt > 0.0) {
            return self.clone();
        }
        let decay = (-dt / velocity_tau).exp();
        // Position integrates the decaying velocity exactly: ∫₀^dt e^{-s/τ} ds (= dt for τ = ∞).
        let travel = if velocity_tau.is_finite() { -velocity_tau * (-dt / velocity_tau).exp_m1() } else { dt };
        let mut f = Matrix6::identity();
        for i in 0..3 {
            f[(i, i + 3)] = travel;
            f[(i + 3, i + 3)] = decay;
        }
        let mut q = Matrix6::zeros();
        for (i, qs) in [(0, q_h), (1, q_h), (2, q_v)] {
            q[(i, i)] = qs * dt.powi(3) / 3.0;
            q[(i, i + 3)] = qs * dt.powi(2) / 2.0;
            q[(i + 3, i)] = q[(i, i + 3)];
            q[(i + 3, i + 3)] = qs * dt;
        }
        CvFilter { t, x: f * self.x, p: f * self.p * f.transpose() + q }
    }

    /// Squared Mahalanobis distance of a position measurement and `ln det` of the innovation
    /// covariance (for a likelihood-based cost). `None` if the covariance is singular.
    pub fn gate(&self, z: &Point3<f64>, r: &Matrix3<f64>) -> Option<(f64, f64)> {
        let s = self.position_covariance() + r;
        let chol = s.cholesky()?;
        let v = z - self.position();
        let d2 = v.dot(&chol.solve(&v));
        let ln_det = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
        Some((d2, ln_det))
    }

    /// Kalman update with a position measurement (Joseph form, so `P` stays symmetric positive).
    pub fn update(&mut self, z: &Point3<f64>, r: &Matrix3<f64>) {
        let h = h();
        let s = h * self.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = self.p * h.transpose() * s_inv;
        let innovation = z.coords - h * self.x;
        self.x += k * innovation;
        let ikh = Matrix6::identity() - k * h;
        self.p = ikh * self.p * ikh.transpose() + k * r * k.transpose();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learns_a_constant_velocity_from_noiseless_positions() {
        let r = Matrix3::identity() * 0.01;
        let mut f = CvFilter::new(0.0, &Point3::origin(), &r, 2.0);
        for k in 1..=50 {
            let t = k as f64 * 0.1;
            f = f.predicted(t, 0.5, 0.05, 1e9);
            f.update(&Point3::new(1.2 * t, -0.5 * t, 0.0), &r);
        }
        assert!((f.velocity() - Vector3::new(1.2, -0.5, 0.0)).norm() < 0.02, "{:?}", f.velocity());
        let ahead = f.predicted(6.0, 0.5, 0.05, 1e9);
        assert!((ahead.position() - Point3::new(7.2, -3.0, 0.0)).norm() < 0.05);
        assert!(ahead.position_covariance()[(0, 0)] > f.position_covariance()[(0, 0)]);
    }

    #[test]
    fn coasting_slows_down_and_gates_by_mahalanobis() {
        let mut f = CvFilter::new(0.0, &Point3::origin(), &(Matrix3::identity() * 0.01), 0.1);
        f.x[3] = 1.0;
        let far = f.predicted(10.0, 0.5, 0.05, 1.0);
        // τ = 1 s: the object coasts about 1 m, not 10.
        assert!((far.position().x - 1.0).abs() < 0.01);
        let (d_near, _) = f.gate(&Point3::new(0.1, 0.0, 0.0), &(Matrix3::identity() * 0.01)).unwrap();
        let (d_far, _) = f.gate(&Point3::new(1.0, 0.0, 0.0), &(Matrix3::identity() * 0.01)).unwrap();
        assert!((d_near - 0.5).abs() < 1e-9 && d_far > 49.0);
    }
}
