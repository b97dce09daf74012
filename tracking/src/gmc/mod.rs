//! Camera motion compensation as BoT-SORT applies it: a per-frame 2×3 affine `[R | t]` (from the
//! previous frame's pixels to the current one's) warps every track state before association.
//!
//! The affine comes from the video: [`sparse_flow::SparseFlow`] measures it from consecutive frames
//! (BoT-SORT's `sparseOptFlow`: [`corners`] → [`pyramid`] → [`lucas_kanade`] → [`partial_affine`]);
//! the server's video ingest runs it next to the detector and hands it on in
//! [`crate::io::FrameDetections::motion`] (JSONL `"motion"`), so recorded detection files replay
//! with the same compensation. As in BoT-SORT, `R` is applied blockwise to all four `(x, y)`-like pairs of the state —
//! `(cx, cy)`, `(w, h)`, `(vcx, vcy)`, `(vw, vh)` — and `t` only to the centre; the covariance becomes
//! `R₈ P R₈ᵀ` with `R₈ = I₄ ⊗ R`.

mod border;
pub mod corners;
pub mod lucas_kanade;
pub mod partial_affine;
pub mod pyramid;
pub mod sparse_flow;

pub use sparse_flow::{SparseFlow, SparseFlowConfig};

use crate::kalman::{Covariance, Mean};

/// A 2×3 affine, row-major: `[[a, b, tx], [c, d, ty]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Affine2(pub [[f64; 3]; 2]);

impl Affine2 {
    /// The identity (no camera motion).
    pub const IDENTITY: Affine2 = Affine2([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);

    /// Where the affine takes pixel `(x, y)`.
    pub fn map(&self, x: f64, y: f64) -> (f64, f64) {
        let m = &self.0;
        (m[0][0] * x + m[0][1] * y + m[0][2], m[1][0] * x + m[1][1] * y + m[1][2])
    }

    /// Warps a Kalman state in place.
    pub fn apply(&self, mean: &mut Mean, cov: &mut Covariance) {
        let m = &self.0;
        let mut r8 = Covariance::zeros();
        for b in 0..4 {
            let o = 2 * b;
            r8[(o, o)] = m[0][0];
            r8[(o, o + 1)] = m[0][1];
            r8[(o + 1, o)] = m[1][0];
            r8[(o + 1, o + 1)] = m[1][1];
        }
        *mean = r8 * *mean;
        mean[0] += m[0][2];
        mean[1] += m[1][2];
        *cov = r8 * *cov * r8.transpose();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn translation_moves_only_the_centre_and_rotation_turns_pairs() {
        let mut mean = Mean::from_column_slice(&[10.0, 20.0, 4.0, 8.0, 1.0, 0.0, 0.0, 0.0]);
        let mut cov = Covariance::identity();
        Affine2([[1.0, 0.0, 5.0], [0.0, 1.0, -3.0]]).apply(&mut mean, &mut cov);
        assert_eq!(mean.as_slice(), &[15.0, 17.0, 4.0, 8.0, 1.0, 0.0, 0.0, 0.0]);
        assert_eq!(cov, Covariance::identity());
        // 90° rotation: (x, y) → (−y, x) for every pair.
        Affine2([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]).apply(&mut mean, &mut cov);
        assert_eq!(
            mean.as_slice(),
            &[-17.0, 15.0, -8.0, 4.0, 0.0, 1.0, 0.0, 0.0]
        );
    }
}
