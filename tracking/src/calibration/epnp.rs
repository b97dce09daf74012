//! EPnP (Lepetit, Moreno-Noguer, Fua 2009) for site points spread in 3D.
//!
//! Every site point is written as a barycentric combination of four control points (the centroid
//! and one step of a standard deviation along each principal axis). In the camera frame the same
//! weights hold, so each normalised image point gives two linear equations in the 12 camera-frame
//! control-point coordinates: `M x = 0`. The solution lies in the span of the right singular vectors
//! of `M` with the smallest singular values; the combination `x = Σ β_k v_k` is fixed by requiring
//! the control points to keep their site-frame distances. As in the paper, β is first estimated in
//! closed form using 1, 2 or 3 of the vectors (linearised on the products β_i β_j), then polished by
//! Gauss–Newton on all four against the six distances; the candidate with the lowest reprojection
//! error wins. The pose follows from the camera-frame points by Kabsch.
//!
//! Needs ≥ 4 points not on a plane; returns `None` when the control-point frame or a linear solve is
//! degenerate (the caller treats that sample as failed).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, Point3, SymmetricEigen, Vector2, Vector3, Vector4};

use super::pose::{nearest_rotation, Pose};
use super::spread::Spread;

/// Gauss–Newton steps on β (the paper uses 5; a few more cost nothing and help exact data).
const BETA_GAUSS_NEWTON_STEPS: usize = 10;

/// The six control-point pairs whose distances fix β.
const PAIRS: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

/// Camera pose from ≥ 4 non-coplanar site points and their undistorted normalised image points.
pub(crate) fn solve(sites: &[Point3<f64>], normalised: &[Vector2<f64>]) -> Option<Pose> {
    if sites.len() < 4 || sites.len() != normalised.len() {
        return None;
    }
    let spread = Spread::of(sites.iter())?;
    if !(spread.sigma[2] > 0.0) {
        return None;
    }
    let mut control = [spread.centroid; 4];
    for k in 0..3 {
        control[k + 1] = spread.centroid + spread.axes.column(k) * spread.sigma[k];
    }
    let basis = Matrix3::from_columns(&[control[1] - control[0], control[2] - control[0], control[3] - control[0]]);
    let to_alpha = basis.try_inverse()?;
    let alphas: Vec<Vector4<f64>> = sites
        .iter()
        .map(|p| {
            let a = to_alpha * (p - control[0]);
            Vector4::new(1.0 - a.sum(), a.x, a.y, a.z)
        })
        .collect();

    // MᵀM, accumulated row by row (12×12 regardless of the number of points).
    let mut mtm = DMatrix::<f64>::zeros(12, 12);
    for (a, n) in alphas.iter().zip(normalised) {
        for (axis, coord) in [(0usize, n.x), (1usize, n.y)] {
            let mut row = DVector::<f64>::zeros(12);
            for j in 0..4 {
                row[3 * j + axis] = a[j];
                row[3 * j + 2] = -a[j] * coord;
            }
            mtm += &row * row.transpose();
        }
    }
    if !mtm.iter().all(|v| v.is_finite()) {
        return None; // nalgebra's eigen-solver iterates without limit on NaN
    }
    let eig = SymmetricEigen::new(mtm);
    let mut order: Vec<usize> = (0..12).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let null: Vec<[Vector3<f64>; 4]> = order[..4]
        .iter()
        .map(|&k| {
            let v = eig.eigenvectors.column(k);
            std::array::from_fn(|j| Vector3::new(v[3 * j], v[3 * j + 1], v[3 * j + 2]))
        })
        .collect();

    let rho: [f64; 6] = PAIRS.map(|(a, b)| (control[a] - control[b]).norm_squared());
    let diffs: Vec<[Vector3<f64>; 6]> = null.iter().map(|v| PAIRS.map(|(a, b)| v[a] - v[b])).collect();

    let mut best: Option<(f64, Pose)> = None;
    for initial in [beta_one(&diffs, &rho), beta_linearised(&diffs, &rho, 2), beta_linearised(&diffs, &rho, 3)] {
        let Some(beta) = initial else { continue };
        let beta = refine_beta(&diffs, &rho, beta);
        let Some(pose) = pose_from_beta(&null, &beta, &alphas, sites) else { continue };
        let err = normalised_error(&pose, sites, normalised);
        if best.as_ref().is_none_or(|(e, _)| err < *e) {
            best = Some((err, pose));
        }
    }
    best.map(|(_, p)| p)
}

/// N = 1: `β₁² = Σ ρ ‖d₁‖² / Σ ‖d₁‖⁴`.
fn beta_one(diffs: &[[Vector3<f64>; 6]], rho: &[f64; 6]) -> Option<Vector4<f64>> {
    let (mut num, mut den) = (0.0, 0.0);
    for (d, r) in diffs[0].iter().zip(rho) {
        num += d.norm_squared() * r;
        den += d.norm_squared().powi(2);
    }
    (den > 0.0).then(|| Vector4::new((num / den).abs().sqrt(), 0.0, 0.0, 0.0))
}

/// N = 2 or 3: least squares on the products `β_i β_j` (i ≤ j < N), then the βs from the squares
/// (signs from the cross products with β₁).
fn beta_linearised(diffs: &[[Vector3<f64>; 6]], rho: &[f64; 6], n: usize) -> Option<Vector4<f64>> {
    let products: Vec<(usize, usize)> = (0..n).flat_map(|i| (i..n).map(move |j| (i, j))).collect();
    let l = DMatrix::from_fn(6, products.len(), |row, col| {
        let (i, j) = products[col];
        let factor = if i == j { 1.0 } else { 2.0 };
        factor * diffs[i][row].dot(&diffs[j][row])
    });
    if !l.iter().all(|v| v.is_finite()) {
        return None;
    }
    let b = l.svd(true, true).solve(&DVector::from_column_slice(rho), 1e-14).ok()?;
    // Every (i, j) asked for below is in `products`.
    let product = |pair: (usize, usize)| products.iter().position(|&p| p == pair).map_or(0.0, |k| b[k]);
    let square = |i: usize| product((i, i));
    let cross = |j: usize| product((0, j));
    let b11 = square(0);
    let mut beta = Vector4::zeros();
    beta[0] = b11.abs().sqrt();
    for j in 1..n {
        // Sign of β_j relative to β₁ from b_1j; its magnitude from b_jj.
        beta[j] = square(j).abs().sqrt() * (cross(j) * b11.signum()).signum();
    }
    beta.iter().all(|v| v.is_finite()).then_some(beta)
}

/// Gauss–Newton on the six residuals `‖Σ β_k d_k‖² − ρ`.
fn refine_beta(diffs: &[[Vector3<f64>; 6]], rho: &[f64; 6], mut beta: Vector4<f64>) -> Vector4<f64> {
    for _ in 0..BETA_GAUSS_NEWTON_STEPS {
        let (mut jtj, mut jtr) = (Matrix4::<f64>::zeros(), Vector4::<f64>::zeros());
        for (row, r) in rho.iter().enumerate() {
            let d: Vector3<f64> = (0..4).map(|k| diffs[k][row] * beta[k]).sum();
            let jac = Vector4::from_fn(|k, _| 2.0 * d.dot(&diffs[k][row]));
            jtj += jac * jac.transpose();
            jtr += jac * (d.norm_squared() - r);
        }
        let Some(step) = jtj.try_inverse().map(|inv| inv * jtr) else { break };
        let next = beta - step;
        if !next.iter().all(|v| v.is_finite()) {
            break;
        }
        beta = next;
    }
    beta
}

/// Camera-frame points from β, their sign chosen so they lie in front, then Kabsch onto the site.
fn pose_from_beta(null: &[[Vector3<f64>; 4]], beta: &Vector4<f64>, alphas: &[Vector4<f64>], sites: &[Point3<f64>]) -> Option<Pose> {
    let control: [Vector3<f64>; 4] = std::array::from_fn(|j| (0..4).map(|k| null[k][j] * beta[k]).sum());
    let mut cam: Vec<Vector3<f64>> = alphas.iter().map(|a| (0..4).map(|j| control[j] * a[j]).sum()).collect();
    if cam.iter().map(|c| c.z).sum::<f64>() < 0.0 {
        cam.iter_mut().for_each(|c| *c = -*c);
    }
    let n = sites.len() as f64;
    let cam_mean: Vector3<f64> = cam.iter().sum::<Vector3<f64>>() / n;
    let site_mean: Vector3<f64> = sites.iter().map(|p| p.coords).sum::<Vector3<f64>>() / n;
    let h: Matrix3<f64> = cam.iter().zip(sites).map(|(c, s)| (c - cam_mean) * (s.coords - site_mean).transpose()).sum();
    let rotation = nearest_rotation(&h)?;
    Some(Pose { rotation, translation: cam_mean - rotation * site_mean })
}

/// Sum of squared normalised-plane reprojection errors (points behind count as large).
pub(crate) fn normalised_error(pose: &Pose, sites: &[Point3<f64>], normalised: &[Vector2<f64>]) -> f64 {
    sites
        .iter()
        .zip(normalised)
        .map(|(s, n)| {
            let c = pose.to_camera(s);
            if c.z <= 0.0 { 1e6 } else { (Vector2::new(c.x / c.z, c.y / c.z) - n).norm_squared() }
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Extrinsics;

    #[test]
    fn exact_points_give_the_exact_pose() {
        let truth = Pose::from_extrinsics(&Extrinsics::look_at(&Point3::new(-4.0, -6.0, 5.0), &Point3::new(3.0, 4.0, 0.5)).unwrap());
        let all = [[1.0, 2.0, 0.0], [4.0, 3.0, 1.5], [2.0, 6.0, 0.2], [5.0, 5.0, 3.0], [3.0, 1.0, 2.2], [0.5, 4.0, 0.9]];
        for n in [4, 6] {
            let sites: Vec<Point3<f64>> = all[..n].iter().map(|p| Point3::from(*p)).collect();
            let norm: Vec<Vector2<f64>> = sites.iter().map(|s| { let c = truth.to_camera(s); Vector2::new(c.x / c.z, c.y / c.z) }).collect();
            let pose = solve(&sites, &norm).unwrap();
            assert!((pose.rotation - truth.rotation).abs().max() < 1e-7, "{n} points: {}", pose.rotation);
            assert!((pose.translation - truth.translation).norm() < 1e-6, "{n} points");
        }
    }
}
