//! OpenCV's lens distortion model `[k1, k2, p1, p2, k3]` on normalised image coordinates.
//!
//! For a normalised point (x, y) = (X/Z, Y/Z) with r² = x² + y²:
//! `x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)` and
//! `y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y` — the formula of OpenCV's
//! `projectPoints`. Undistortion has no closed form; [`Distortion::undistort`] runs Gauss–Newton on
//! the 2×2 Jacobian from the distorted point, which converges to machine precision in a few steps
//! inside the valid radius (OpenCV's `undistortPoints` uses a fixed-point iteration that is slower to
//! converge for strong barrel distortion).
//!
//! The polynomial folds back beyond some radius for barrel distortion (k1 < 0): points far outside
//! the field of view would land inside the image again. [`Distortion::max_radius`] is the first radius
//! where the radial map stops increasing; projection refuses points beyond it.

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// Distortion coefficients in OpenCV order `[k1, k2, p1, p2, k3]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(transparent)]
pub struct Distortion(pub [f64; 5]);

/// Largest normalised radius ever considered (a 170° field of view), for lenses that never fold.
const RADIUS_CAP: f64 = 11.4;

impl Distortion {
    /// No distortion.
    pub fn none() -> Self {
        Distortion([0.0; 5])
    }

    /// The distorted normalised point of `p` (no validity check; see [`Distortion::max_radius`]).
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        let [k1, k2, p1, p2, k3] = self.0;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        Vector2::new(
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// Jacobian of [`Distortion::distort`] at `p`.
    pub fn jacobian(&self, p: Vector2<f64>) -> Matrix2<f64> {
        let [k1, k2, p1, p2, k3] = self.0;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // d(radial)/d(r²)
        let dr = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        let dxx = radial + x * dr * 2.0 * x + 2.0 * p1 * y + p2 * 6.0 * x;
        let dxy = x * dr * 2.0 * y + 2.0 * p1 * x + p2 * 2.0 * y;
        let dyx = y * dr * 2.0 * x + p1 * 2.0 * x + 2.0 * p2 * y;
        let dyy = radial + y * dr * 2.0 * y + p1 * 6.0 * y + 2.0 * p2 * x;
        Matrix2::new(dxx, dxy, dyx, dyy)
    }

    /// The first radius where the radial factor r·(1 + k1 r² + k2 r⁴ + k3 r⁶) stops increasing
    /// (capped at a 170° field of view). Inside it the distortion is one-to-one along each ray from
    /// the centre.
    pub fn max_radius(&self) -> f64 {
        let [k1, k2, _, _, k3] = self.0;
        // d/dr [r + k1 r³ + k2 r⁵ + k3 r⁷] = 1 + 3 k1 r² + 5 k2 r⁴ + 7 k3 r⁶; scan for its first zero.
        let deriv = |r: f64| {
            let r2 = r * r;
            1.0 + r2 * (3.0 * k1 + r2 * (5.0 * k2 + 7.0 * k3 * r2))
        };
        let step = 1e-3;
        let mut r = 0.0;
        while r < RADIUS_CAP {
            if deriv(r + step) <= 0.0 {
                // Bisect inside [r, r + step].
                let (mut lo, mut hi) = (r, r + step);
                for _ in 0..40 {
                    let mid = 0.5 * (lo + hi);
                    if deriv(mid) > 0.0 { lo = mid } else { hi = mid }
                }
                return lo;
            }
            r += step;
        }
        RADIUS_CAP
    }

    /// The undistorted normalised point whose distortion is `d`, by Gauss–Newton from `d`.
    /// `None` when it does not converge to 1e-12 (a point outside the valid region).
    pub fn undistort(&self, d: Vector2<f64>) -> Option<Vector2<f64>> {
        if self.0.iter().all(|c| *c == 0.0) {
            return Some(d);
        }
        let mut p = d;
        for _ in 0..50 {
            let err = self.distort(p) - d;
            if err.norm() < 1e-13 {
                return Some(p);
            }
            let step = self.jacobian(p).try_inverse()? * err;
            p -= step;
            if !p.iter().all(|v| v.is_finite()) {
                return None;
            }
        }
        let ok = (self.distort(p) - d).norm() < 1e-10;
        ok.then_some(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LENS: Distortion = Distortion([-0.28, 0.09, 4e-4, -3e-4, -0.01]);

    #[test]
    fn jacobian_matches_finite_differences() {
        let p = Vector2::new(0.31, -0.22);
        let j = LENS.jacobian(p);
        let h = 1e-7;
        for c in 0..2 {
            let mut e = Vector2::zeros();
            e[c] = h;
            let num = (LENS.distort(p + e) - LENS.distort(p - e)) / (2.0 * h);
            assert!((num - j.column(c)).norm() < 1e-7, "column {c}: {num} vs {}", j.column(c));
        }
    }

    #[test]
    fn undistort_inverts_distort() {
        for &(x, y) in &[(0.0, 0.0), (0.5, 0.3), (-0.7, 0.39), (0.1, -0.6)] {
            let p = Vector2::new(x, y);
            let back = LENS.undistort(LENS.distort(p)).unwrap();
            assert!((back - p).norm() < 1e-11, "{p} -> {back}");
        }
    }

    #[test]
    fn known_value_against_the_formula() {
        // k1 only: x_d = x (1 + k1 r²). x = 0.5, y = 0: r² = 0.25, x_d = 0.5 (1 - 0.05) = 0.475.
        let d = Distortion([-0.2, 0.0, 0.0, 0.0, 0.0]);
        let v = d.distort(Vector2::new(0.5, 0.0));
        assert!((v.x - 0.475).abs() < 1e-15 && v.y == 0.0);
        // Fold radius of r - 0.2 r³: derivative 1 - 0.6 r² = 0 at r = sqrt(1/0.6).
        assert!((d.max_radius() - (1.0f64 / 0.6).sqrt()).abs() < 1e-6);
        assert_eq!(Distortion::none().max_radius(), RADIUS_CAP);
    }
}
