//! Fitting a plane-to-plane homography: Hartley-normalised DLT, then Levenberg–Marquardt on the
//! transfer error in the target plane (the metres a user cares about).
//!
//! Both point sets are normalised (centroid to the origin, mean distance √2) so the DLT's 9×9
//! normal matrix is well conditioned; LM works on the normalised homography too. The target
//! normalisation is a similarity, so minimising the normalised transfer error minimises the metric
//! one. The homography's scale is fixed by keeping `‖h‖ = 1`; LM's damping absorbs the null
//! direction along `h`.

use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SymmetricEigen, Vector2, Vector3};

/// Largest number of LM iterations.
const LM_ITERATIONS: usize = 50;

/// The similarity taking `pts` to centroid 0, mean distance √2; `None` when all points coincide.
pub(crate) fn normaliser(pts: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let n = pts.len() as f64;
    let c = pts.iter().sum::<Vector2<f64>>() / n;
    let mean = pts.iter().map(|p| (p - c).norm()).sum::<f64>() / n;
    if !(mean > 0.0 && mean.is_finite()) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / mean;
    Some(Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0))
}

/// Ratio of the smaller to the larger spread of a 2D point set (0 when collinear).
pub(crate) fn spread_ratio(pts: &[Vector2<f64>]) -> f64 {
    let n = pts.len() as f64;
    let c = pts.iter().sum::<Vector2<f64>>() / n;
    let cov = pts.iter().map(|p| (p - c) * (p - c).transpose()).sum::<nalgebra::Matrix2<f64>>() / n;
    let e = cov.symmetric_eigenvalues();
    let (lo, hi) = (e.min(), e.max());
    if hi > 0.0 { lo.max(0.0) / hi } else { 0.0 }
}

#[inline]
fn apply(h: &Matrix3<f64>, p: &Vector2<f64>) -> Vector3<f64> {
    h * Vector3::new(p.x, p.y, 1.0)
}

/// The homography taking `from[i]` to `to[i]` (≥ 4 points, neither set collinear: checked by the
/// caller), or `None` when the solve degenerates.
pub(crate) fn fit(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let (tf, tt) = (normaliser(from)?, normaliser(to)?);
    let a: Vec<Vector2<f64>> = from.iter().map(|p| (tf * Vector3::new(p.x, p.y, 1.0)).xy()).collect();
    let b: Vec<Vector2<f64>> = to.iter().map(|p| (tt * Vector3::new(p.x, p.y, 1.0)).xy()).collect();
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (p, q) in a.iter().zip(&b) {
        let r1 = SMatrix::<f64, 1, 9>::from_row_slice(&[p.x, p.y, 1.0, 0.0, 0.0, 0.0, -q.x * p.x, -q.x * p.y, -q.x]);
        let r2 = SMatrix::<f64, 1, 9>::from_row_slice(&[0.0, 0.0, 0.0, p.x, p.y, 1.0, -q.y * p.x, -q.y * p.y, -q.y]);
        ata += r1.transpose() * r1 + r2.transpose() * r2;
    }
    let eig = SymmetricEigen::new(ata);
    let k = eig.eigenvalues.imin();
    let h = eig.eigenvectors.column(k);
    let hn = Matrix3::from_row_slice(h.as_slice());
    let hn = refine_lm(hn, &a, &b);
    let tt_inv = tt.try_inverse()?;
    let h = tt_inv * hn * tf;
    let norm = h.norm();
    (norm > 0.0 && h.iter().all(|v| v.is_finite())).then(|| h / norm)
}

/// Transfer residuals `H(a_i) − b_i` stacked, or `None` when a point maps to infinity.
fn residuals(h: &Matrix3<f64>, a: &[Vector2<f64>], b: &[Vector2<f64>]) -> Option<DVector<f64>> {
    let mut r = DVector::zeros(2 * a.len());
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        let m = apply(h, p);
        if m.z.abs() < 1e-12 {
            return None;
        }
        r[2 * i] = m.x / m.z - q.x;
        r[2 * i + 1] = m.y / m.z - q.y;
    }
    Some(r)
}

/// Levenberg–Marquardt on the transfer error, starting from `h`.
fn refine_lm(mut h: Matrix3<f64>, a: &[Vector2<f64>], b: &[Vector2<f64>]) -> Matrix3<f64> {
    h /= h.norm();
    let Some(mut r) = residuals(&h, a, b) else { return h };
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    for _ in 0..LM_ITERATIONS {
        let mut j = DMatrix::zeros(2 * a.len(), 9);
        for (i, p) in a.iter().enumerate() {
            let m = apply(&h, p);
            let (x, y, w) = (m.x / m.z, m.y / m.z, m.z);
            let v = [p.x / w, p.y / w, 1.0 / w];
            for c in 0..3 {
                j[(2 * i, c)] = v[c];
                j[(2 * i, 6 + c)] = -x * v[c];
                j[(2 * i + 1, 3 + c)] = v[c];
                j[(2 * i + 1, 6 + c)] = -y * v[c];
            }
        }
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut improved = false;
        for _ in 0..10 {
            let mut m = jtj.clone();
            for d in 0..9 {
                m[(d, d)] += lambda * jtj[(d, d)].max(1e-12);
            }
            let Some(step) = m.cholesky().map(|c| c.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let mut cand = h + Matrix3::from_row_slice(step.as_slice());
            cand /= cand.norm();
            if let Some(rc) = residuals(&cand, a, b) {
                let c = rc.norm_squared();
                if c < cost {
                    let done = cost - c < 1e-15 * cost.max(1e-300);
                    h = cand;
                    r = rc;
                    cost = c;
                    lambda = (lambda * 0.3).max(1e-12);
                    improved = !done;
                    break;
                }
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    h
}
