//! The camera's motion from point pairs: a 4-degree-of-freedom "partial" affine (rotation, uniform
//! scale, translation), estimated robustly as OpenCV's `estimateAffinePartial2D` does for BoT-SORT.
//!
//! Why this model: between two frames a fixed or panning site camera mostly translates the image, a
//! little rotation and zoom on top; a full affine or homography would also fit shear and
//! perspective that are not there, and fit them to noise. Why robust: some pairs are wrong (a
//! corner on something that moved, a Lucas–Kanade mismatch). RANSAC draws 2-pair minimal samples
//! (two pairs fix the model exactly), keeps the model with the most pairs within the reprojection
//! threshold (3 px by default), then refits by least squares on those inliers — for this model
//! the least-squares fit is linear (Umeyama without the SVD), so the refinement is exact, where
//! OpenCV iterates Levenberg–Marquardt towards the same minimum. Sampling uses a fixed-seed
//! generator, so equal inputs give equal answers.

use crate::gmc::Affine2;

/// RANSAC parameters; the default is `estimateAffinePartial2D`'s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacConfig {
    /// A pair is an inlier when the model maps its first point within this many pixels of its
    /// second. Default 3.
    pub threshold: f64,
    /// Samples at most. Default 2000.
    pub max_iterations: usize,
    /// Stop sampling once a sample of inliers only has been drawn with this probability. Default 0.99.
    pub confidence: f64,
}

impl Default for RansacConfig {
    fn default() -> Self {
        RansacConfig { threshold: 3.0, max_iterations: 2000, confidence: 0.99 }
    }
}

/// The model `q = [[a, −b], [b, a]] p + t` and how many pairs agree with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartialAffineFit {
    /// The estimate.
    pub affine: Affine2,
    /// Pairs within the threshold of the final model.
    pub inliers: usize,
}

/// `(a, b, tx, ty)`.
type Params = [f64; 4];

fn to_affine(m: &Params) -> Affine2 {
    Affine2([[m[0], -m[1], m[2]], [m[1], m[0], m[3]]])
}

fn residual2(m: &Params, p: [f64; 2], q: [f64; 2]) -> f64 {
    let x = m[0] * p[0] - m[1] * p[1] + m[2] - q[0];
    let y = m[1] * p[0] + m[0] * p[1] + m[3] - q[1];
    x * x + y * y
}

/// The exact model through two pairs; `None` when the two source points (nearly) coincide.
fn through_two(p1: [f64; 2], q1: [f64; 2], p2: [f64; 2], q2: [f64; 2]) -> Option<Params> {
    let (dpx, dpy) = (p2[0] - p1[0], p2[1] - p1[1]);
    let (dqx, dqy) = (q2[0] - q1[0], q2[1] - q1[1]);
    let n = dpx * dpx + dpy * dpy;
    if n < 1e-10 {
        return None;
    }
    // (a + ib) = dq / dp as complex numbers.
    let a = (dqx * dpx + dqy * dpy) / n;
    let b = (dqy * dpx - dqx * dpy) / n;
    Some([a, b, q1[0] - (a * p1[0] - b * p1[1]), q1[1] - (b * p1[0] + a * p1[1])])
}

/// Least squares over the pairs `pick` selects: centroids give the translation, the centred sums
/// the rotation-and-scale. `None` when the selected source points all coincide.
fn least_squares(src: &[[f64; 2]], dst: &[[f64; 2]], pick: impl Fn(usize) -> bool) -> Option<Params> {
    let (mut n, mut ps, mut qs) = (0.0, [0.0; 2], [0.0; 2]);
    for i in (0..src.len()).filter(|&i| pick(i)) {
        n += 1.0;
        ps = [ps[0] + src[i][0], ps[1] + src[i][1]];
        qs = [qs[0] + dst[i][0], qs[1] + dst[i][1]];
    }
    if n < 2.0 {
        return None;
    }
    let (pc, qc) = ([ps[0] / n, ps[1] / n], [qs[0] / n, qs[1] / n]);
    let (mut spp, mut sa, mut sb) = (0.0, 0.0, 0.0);
    for i in (0..src.len()).filter(|&i| pick(i)) {
        let (px, py) = (src[i][0] - pc[0], src[i][1] - pc[1]);
        let (qx, qy) = (dst[i][0] - qc[0], dst[i][1] - qc[1]);
        spp += px * px + py * py;
        sa += px * qx + py * qy;
        sb += px * qy - py * qx;
    }
    if spp < 1e-10 {
        return None;
    }
    let (a, b) = (sa / spp, sb / spp);
    Some([a, b, qc[0] - (a * pc[0] - b * pc[1]), qc[1] - (b * pc[0] + a * pc[1])])
}

/// SplitMix64: a tiny, fixed-seed generator, enough to draw sample indices reproducibly.
struct SplitMix(u64);

impl SplitMix {
    fn below(&mut self, n: usize) -> usize {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z as u128 * n as u128) >> 64) as usize
    }
}

/// Estimates the partial affine mapping `src[k]` to `dst[k]`. `None` with fewer than two pairs,
/// mismatched lengths, non-finite coordinates, or when no two pairs have distinct source points.
pub fn estimate_partial_affine(src: &[[f64; 2]], dst: &[[f64; 2]], cfg: &RansacConfig) -> Option<PartialAffineFit> {
    let n = src.len();
    if n < 2 || dst.len() != n || !src.iter().chain(dst).flatten().all(|v| v.is_finite()) {
        return None;
    }
    let thr2 = cfg.threshold * cfg.threshold;
    let count = |m: &Params| (0..n).filter(|&i| residual2(m, src[i], dst[i]) <= thr2).count();
    let mut rng = SplitMix(0x5EED_6D0C);
    let mut best: Option<(Params, usize)> = None;
    let mut needed = cfg.max_iterations;
    let mut drawn = 0;
    while drawn < needed {
        drawn += 1;
        let i = rng.below(n);
        let j = (i + 1 + rng.below(n - 1)) % n;
        let Some(m) = through_two(src[i], dst[i], src[j], dst[j]) else { continue };
        let inliers = count(&m);
        if best.is_none_or(|(_, b)| inliers > b) {
            best = Some((m, inliers));
            // Samples still needed for `confidence` of one all-inlier pair, at this inlier rate.
            let w = inliers as f64 / n as f64;
            let miss = 1.0 - w * w;
            if miss <= f64::EPSILON {
                needed = drawn;
            } else {
                let k = (1.0 - cfg.confidence).ln() / miss.ln();
                if k.is_finite() && k >= 0.0 {
                    needed = needed.min(k.ceil() as usize);
                }
            }
        }
    }
    let (mut model, _) = best?;
    // Refit on the inliers; refitting can change who is an inlier, so repeat until it settles.
    for _ in 0..5 {
        let inside: Vec<bool> = (0..n).map(|i| residual2(&model, src[i], dst[i]) <= thr2).collect();
        let Some(refit) = least_squares(src, dst, |i| inside[i]) else { break };
        let same = (0..n).all(|i| (residual2(&refit, src[i], dst[i]) <= thr2) == inside[i]);
        model = refit;
        if same {
            break;
        }
    }
    Some(PartialAffineFit { affine: to_affine(&model), inliers: count(&model) })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(m: &Affine2, p: [f64; 2]) -> [f64; 2] {
        let a = &m.0;
        [a[0][0] * p[0] + a[0][1] * p[1] + a[0][2], a[1][0] * p[0] + a[1][1] * p[1] + a[1][2]]
    }

    fn truth() -> Affine2 {
        let (s, th) = (1.02f64, 0.03f64);
        Affine2([[s * th.cos(), -s * th.sin(), 4.5], [s * th.sin(), s * th.cos(), -2.25]])
    }

    #[test]
    fn recovers_the_model_despite_a_third_of_gross_outliers() {
        let t = truth();
        let src: Vec<[f64; 2]> = (0..60).map(|k| [(k * 37 % 600) as f64, (k * 53 % 340) as f64]).collect();
        let mut dst: Vec<[f64; 2]> = src.iter().map(|&p| map(&t, p)).collect();
        for (k, d) in dst.iter_mut().enumerate() {
            if k % 3 == 0 {
                *d = [d[0] + 25.0 + k as f64, d[1] - 40.0];
            } else {
                // Sub-threshold noise, zero-mean over the inliers.
                d[0] += if k % 2 == 0 { 0.2 } else { -0.2 };
            }
        }
        let fit = estimate_partial_affine(&src, &dst, &RansacConfig::default()).unwrap();
        assert_eq!(fit.inliers, 40);
        for p in [[0.0, 0.0], [640.0, 360.0], [320.0, 0.0]] {
            let (a, b) = (map(&fit.affine, p), map(&t, p));
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) < 0.1, "{p:?}: {a:?} vs {b:?}");
        }
    }

    #[test]
    fn two_pairs_are_enough_and_fewer_or_degenerate_give_nothing() {
        let t = truth();
        let src = [[10.0, 20.0], [300.0, 200.0]];
        let dst = src.map(|p| map(&t, p));
        let fit = estimate_partial_affine(&src, &dst, &RansacConfig::default()).unwrap();
        for (x, y) in fit.affine.0.iter().flatten().zip(t.0.iter().flatten()) {
            assert!((x - y).abs() < 1e-9);
        }
        assert!(estimate_partial_affine(&src[..1], &dst[..1], &RansacConfig::default()).is_none());
        assert!(estimate_partial_affine(&[[5.0, 5.0]; 4], &[[6.0, 5.0]; 4], &RansacConfig::default()).is_none());
        assert!(estimate_partial_affine(&[[0.0, f64::NAN], [1.0, 1.0]], &dst, &RansacConfig::default()).is_none());
        assert!(estimate_partial_affine(&src, &dst[..1], &RansacConfig::default()).is_none());
    }
}
