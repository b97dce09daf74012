//! A 3D constant-velocity Kalman filter for one object's ground contact point.
//!
//! State `[x, y, z, vx, vy, vz]` in metres and m/s; process noise is white acceleration with
//! separate horizontal and vertical spectral densities (people turn and stop in the plane, while
//! their height only follows the terrain). Measurements are positions with their own covariance
//! (each camera's back-projection gives one), so updates from several cameras at different times are
//! simply sequential updates at their own timestamps. [`CvFilter::smoothed_by`] is the
//! Rauch–Tung–Striebel backward step over the same model, for offline runs that may use later
//! measurements too ([`super::smoother`]).

use nalgebra::{Cholesky, Matrix3, Matrix6, Matrix3x6, Point3, U3, Vector3, Vector6};

/// Filter state and covariance at time `t`.
#[derive(Debug, Clone, PartialEq)]
pub struct CvFilter {
    /// Time of the state, seconds.
    pub t: f64,
    x: Vector6<f64>,
    p: Matrix6<f64>,
}

/// The process model between two states: white acceleration of spectral density `q_h` (horizontal)
/// and `q_v` (vertical), m²/s³, and velocity decaying with time constant `velocity_tau` seconds
/// (infinite: constant velocity).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Process {
    /// Horizontal acceleration density, m²/s³.
    pub q_h: f64,
    /// Vertical acceleration density, m²/s³.
    pub q_v: f64,
    /// Velocity decay time constant, s.
    pub velocity_tau: f64,
}

impl Process {
    /// `F` and `Q` over `dt > 0` seconds.
    fn transition(&self, dt: f64) -> (Matrix6<f64>, Matrix6<f64>) {
        let tau = self.velocity_tau;
        let decay = (-dt / tau).exp();
        // Position integrates the decaying velocity exactly: ∫₀^dt e^{-s/τ} ds (= dt for τ = ∞).
        let travel = if tau.is_finite() { -tau * (-dt / tau).exp_m1() } else { dt };
        let mut f = Matrix6::identity();
        for i in 0..3 {
            f[(i, i + 3)] = travel;
            f[(i + 3, i + 3)] = decay;
        }
        let mut q = Matrix6::zeros();
        for (i, qs) in [(0, self.q_h), (1, self.q_h), (2, self.q_v)] {
            q[(i, i)] = qs * dt.powi(3) / 3.0;
            q[(i, i + 3)] = qs * dt.powi(2) / 2.0;
            q[(i + 3, i)] = q[(i, i + 3)];
            q[(i + 3, i + 3)] = qs * dt;
        }
        (f, q)
    }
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
        self.predicted_by(t, &Process { q_h, q_v, velocity_tau })
    }

    /// [`CvFilter::predicted`] with the process model as one value.
    pub fn predicted_by(&self, t: f64, process: &Process) -> CvFilter {
        let dt = t - self.t;
        if !(dt > 0.0) {
            return self.clone();
        }
        let (f, q) = process.transition(dt);
        CvFilter { t, x: f * self.x, p: f * self.p * f.transpose() + q }
    }

    /// Rauch–Tung–Striebel backward step: this filtered state refined by `later`, the smoothed state
    /// of the same object at a later time, which `process` predicted this state to. The prediction is
    /// recomputed here, so the caller keeps only filtered states. `self` unchanged when `later` is
    /// not later or the predicted covariance is singular.
    pub fn smoothed_by(&self, later: &CvFilter, process: &Process) -> CvFilter {
        let dt = later.t - self.t;
        if !(dt > 0.0) {
            // Same time (a late frame fused without prediction): the later state already holds
            // every measurement this one does.
            return CvFilter { t: self.t, ..later.clone() };
        }
        let (f, q) = process.transition(dt);
        let prior_x = f * self.x;
        let prior_p = f * self.p * f.transpose() + q;
        let Some(chol) = prior_p.cholesky() else { return self.clone() };
        // C = P Fᵀ (P⁻)⁻¹, computed as the solve (P⁻) Cᵀ = F P.
        let c = chol.solve(&(f * self.p)).transpose();
        let x = self.x + c * (later.x - prior_x);
        let p = self.p + c * (later.p - prior_p) * c.transpose();
        CvFilter { t: self.t, x, p: (p + p.transpose()) * 0.5 }
    }

    /// Squared Mahalanobis distance of a position measurement and `ln det` of the innovation
    /// covariance (for a likelihood-based cost). `None` if the covariance is singular.
    pub fn gate(&self, z: &Point3<f64>, r: &Matrix3<f64>) -> Option<(f64, f64)> {
        let s = self.position_covariance() + r;
        let chol = s.cholesky()?;
        let v = z - self.position();
        let d2 = v.dot(&chol.solve(&v));
        Some((d2, ln_det(&chol)))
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

/// `ln det` of a covariance from its Cholesky factor (twice the log of the factor's diagonal).
pub fn ln_det(chol: &Cholesky<f64, U3>) -> f64 {
    2.0 * chol.l_dirty().diagonal().iter().map(|d| d.ln()).sum::<f64>()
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
    fn smoothing_without_process_noise_is_the_least_squares_line() {
        // With Q = 0 the model is a straight line at constant velocity, so the smoothed state at
        // every time must be the weighted least-squares line through all measurements (the prior
        // from the first measurement is that measurement; the velocity prior is vague).
        let r = Matrix3::from_diagonal(&Vector3::new(0.04, 0.09, 0.01));
        let process = Process { q_h: 0.0, q_v: 0.0, velocity_tau: f64::INFINITY };
        let ts: Vec<f64> = (0..12).map(|k| 0.3 * k as f64 + if k % 3 == 0 { 0.05 } else { 0.0 }).collect();
        let noise = [0.13, -0.2, 0.07, 0.31, -0.11, 0.02, -0.27, 0.18, 0.05, -0.09, 0.22, -0.15];
        let z: Vec<Point3<f64>> = ts.iter().zip(noise).map(|(&t, e)| Point3::new(1.0 + 0.8 * t + e, -2.0 - 0.4 * t - 0.5 * e, 0.1 * t + 0.2 * e)).collect();
        let mut filtered = vec![CvFilter::new(ts[0], &z[0], &r, 1e4)];
        for k in 1..ts.len() {
            let mut f = filtered[k - 1].predicted_by(ts[k], &process);
            f.update(&z[k], &r);
            filtered.push(f);
        }
        let mut smoothed = filtered.clone();
        for k in (0..ts.len() - 1).rev() {
            smoothed[k] = filtered[k].smoothed_by(&smoothed[k + 1], &process);
        }
        // Closed form per axis (equal weights within an axis): slope and intercept of the fit.
        let n = ts.len() as f64;
        let (mt, mtt) = (ts.iter().sum::<f64>() / n, ts.iter().map(|t| t * t).sum::<f64>() / n);
        for axis in 0..3 {
            let mz = z.iter().map(|p| p[axis]).sum::<f64>() / n;
            let mtz = ts.iter().zip(&z).map(|(t, p)| t * p[axis]).sum::<f64>() / n;
            let slope = (mtz - mt * mz) / (mtt - mt * mt);
            for (k, s) in smoothed.iter().enumerate() {
                let line = mz + slope * (ts[k] - mt);
                assert!((s.position()[axis] - line).abs() < 1e-6, "axis {axis} step {k}: {} against {line}", s.position()[axis]);
                assert!((s.velocity()[axis] - slope).abs() < 1e-6);
            }
        }
        // The middle is known better after smoothing than the filter knew it then.
        assert!(smoothed[5].position_covariance()[(0, 0)] < 0.5 * filtered[5].position_covariance()[(0, 0)]);
        assert_eq!(smoothed.last(), filtered.last());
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
