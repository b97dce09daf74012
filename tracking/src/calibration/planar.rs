//! The planar solver, for site points on (or near) one plane — WILDTRACK's ground clicks, a slab.
//!
//! The points are expressed in the plane's own frame (centroid origin, principal axes; the third
//! axis is the normal), the homography from plane coordinates `(a, b)` to undistorted normalised
//! image coordinates is fitted by the normalised DLT (Hartley), and decomposed as
//! `H ∝ [r₁ r₂ t]` (Zhang 2000): the scale is the mean length of the first two columns, its sign
//! puts the plane's centroid in front of the camera (`t_z > 0`), and `[r₁ r₂ r₁×r₂]` is replaced by
//! its nearest rotation. The pose is exact for exact data on an exact plane and a good start for
//! Levenberg–Marquardt otherwise.

use nalgebra::{Matrix3, Point3, SMatrix, SVector, SymmetricEigen, Vector2, Vector3};

use super::pose::{nearest_rotation, Pose};
use super::spread::{Spread, COLLINEAR_RATIO};

/// Camera pose from ≥ 4 (near-)coplanar site points, no three of the four collinear, and their
/// normalised image points. `None` when the homography is degenerate.
pub(crate) fn solve(sites: &[Point3<f64>], normalised: &[Vector2<f64>]) -> Option<Pose> {
    if sites.len() < 4 || sites.len() != normalised.len() {
        return None;
    }
    let spread = Spread::of(sites.iter())?;
    if !(spread.sigma[1] > COLLINEAR_RATIO * spread.sigma[0]) {
        return None;
    }
    let plane: Vec<Vector2<f64>> = sites
        .iter()
        .map(|p| {
            let local = spread.axes.transpose() * (p - spread.centroid);
            Vector2::new(local.x, local.y)
        })
        .collect();
    let h = homography(&plane, normalised)?;
    let (c1, c2, c3) = (h.column(0).into_owned(), h.column(1).into_owned(), h.column(2).into_owned());
    let mut scale = 2.0 / (c1.norm() + c2.norm());
    if c3.z * scale < 0.0 {
        scale = -scale;
    }
    let (r1, r2) = (c1 * scale, c2 * scale);
    let rotation_plane = nearest_rotation(&Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]))?;
    let translation_plane = c3 * scale;
    // x_cam = R_p Bᵀ (X − c) + t_p, with B the plane axes.
    let rotation = rotation_plane * spread.axes.transpose();
    let translation = translation_plane - rotation * spread.centroid.coords;
    rotation.iter().chain(translation.iter()).all(|v| v.is_finite()).then_some(Pose { rotation, translation })
}

/// Similarity moving points to zero mean and mean distance √2 from the origin.
fn normalising_transform(points: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let n = points.len() as f64;
    let mean: Vector2<f64> = points.iter().sum::<Vector2<f64>>() / n;
    let spread = points.iter().map(|p| (p - mean).norm()).sum::<f64>() / n;
    if !(spread > 0.0) {
        return None;
    }
    let s = std::f64::consts::SQRT_2 / spread;
    Some(Matrix3::new(s, 0.0, -s * mean.x, 0.0, s, -s * mean.y, 0.0, 0.0, 1.0))
}

/// The homography `H` with `[u v 1]ᵀ ∝ H [x y 1]ᵀ`, by the normalised DLT: the eigenvector of AᵀA
/// with the smallest eigenvalue (AᵀA is 9×9 even for 4 points, where A itself has only 8 rows).
pub(crate) fn homography(from: &[Vector2<f64>], to: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let (tf, tt) = (normalising_transform(from)?, normalising_transform(to)?);
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    for (p, q) in from.iter().zip(to) {
        let a = tf * Vector3::new(p.x, p.y, 1.0);
        let b = tt * Vector3::new(q.x, q.y, 1.0);
        let rows = [
            [a.x, a.y, 1.0, 0.0, 0.0, 0.0, -b.x * a.x, -b.x * a.y, -b.x],
            [0.0, 0.0, 0.0, a.x, a.y, 1.0, -b.y * a.x, -b.y * a.y, -b.y],
        ];
        for row in rows {
            let r = SVector::<f64, 9>::from(row);
            ata += r * r.transpose();
        }
    }
    if !ata.iter().all(|v| v.is_finite()) {
        return None; // nalgebra's eigen-solver iterates without limit on NaN
    }
    let eig = SymmetricEigen::new(ata);
    let k = (0..9).min_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]))?;
    let v = eig.eigenvectors.column(k);
    let h_norm = Matrix3::new(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8]);
    let h = tt.try_inverse()? * h_norm * tf;
    h.iter().all(|x| x.is_finite()).then_some(h)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Extrinsics;

    #[test]
    fn exact_ground_points_give_the_exact_pose() {
        let truth = Pose::from_extrinsics(&Extrinsics::look_at(&Point3::new(-4.0, -6.0, 5.0), &Point3::new(3.0, 4.0, 0.0)).unwrap());
        // A tilted plane and the ground z = 0.
        for tilt in [0.0, 0.4] {
            let sites: Vec<Point3<f64>> = [[1.0, 2.0], [4.0, 3.0], [2.0, 6.0], [5.0, 5.0], [3.0, 1.0]]
                .iter()
                .map(|[x, y]| Point3::new(*x, *y, tilt * x))
                .collect();
            let norm: Vec<Vector2<f64>> = sites.iter().map(|s| { let c = truth.to_camera(s); Vector2::new(c.x / c.z, c.y / c.z) }).collect();
            for n in [4, 5] {
                let pose = solve(&sites[..n], &norm[..n]).unwrap();
                assert!((pose.rotation - truth.rotation).abs().max() < 1e-9, "tilt {tilt}, {n} points");
                assert!((pose.translation - truth.translation).norm() < 1e-8, "tilt {tilt}, {n} points");
            }
        }
    }
}
