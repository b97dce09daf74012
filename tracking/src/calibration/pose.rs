//! The pose being estimated and the lens it is seen through: everything the solvers, RANSAC and
//! Levenberg–Marquardt share about "where does this site point land in the image".
//!
//! Projection here is [`crate::camera::Camera::project`]'s formula (points within 1 mm of the
//! camera plane or behind it, and points beyond the radius where the distortion polynomial folds
//! back, do not project), without building a `Camera` per hypothesis: the fold radius is found once.

use nalgebra::{Matrix3, Point3, Rotation3, Vector2, Vector3};

use crate::camera::{Distortion, Extrinsics, Intrinsics};

/// Nearest depth (metres, camera z) at which a point still counts as in front of the camera; the
/// same limit as `Camera::project`.
pub(crate) const MIN_DEPTH: f64 = 1e-3;

/// A site → camera rigid transform `x_cam = rotation · X_site + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Pose {
    /// Site point → camera coordinates.
    pub fn to_camera(&self, x: &Point3<f64>) -> Vector3<f64> {
        self.rotation * x.coords + self.translation
    }

    /// The pose after a left-multiplied rotation increment `exp(omega)` and a translation increment.
    pub fn perturbed(&self, omega: &Vector3<f64>, dt: &Vector3<f64>) -> Pose {
        let r = Rotation3::from_scaled_axis(*omega).into_inner() * self.rotation;
        Pose { rotation: r, translation: self.translation + dt }
    }

    /// As the crate's serialisable extrinsics.
    pub fn extrinsics(&self) -> Extrinsics {
        Extrinsics::new(&self.rotation, &self.translation)
    }

    /// From the crate's extrinsics.
    #[cfg(test)]
    pub fn from_extrinsics(e: &Extrinsics) -> Pose {
        Pose { rotation: e.rotation_matrix(), translation: e.translation_vector() }
    }
}

/// Pinhole intrinsics with distortion, plus the fold radius of the distortion polynomial.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Lens {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub distortion: Distortion,
    max_radius: f64,
}

impl Lens {
    pub fn new(k: &Intrinsics) -> Lens {
        Lens { fx: k.fx, fy: k.fy, cx: k.cx, cy: k.cy, distortion: k.distortion, max_radius: k.distortion.max_radius() }
    }

    /// The same lens with both focal lengths multiplied by `scale` (aspect and principal point kept).
    pub fn with_focal_scale(&self, scale: f64) -> Lens {
        Lens { fx: self.fx * scale, fy: self.fy * scale, ..*self }
    }

    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics { fx: self.fx, fy: self.fy, cx: self.cx, cy: self.cy, distortion: self.distortion }
    }

    /// Pixel → undistorted normalised coordinates (`None` outside the lens model's valid region).
    pub fn normalised(&self, pixel: &[f64; 2]) -> Option<Vector2<f64>> {
        let d = Vector2::new((pixel[0] - self.cx) / self.fx, (pixel[1] - self.cy) / self.fy);
        let n = self.distortion.undistort(d)?;
        (n.norm() <= self.max_radius).then_some(n)
    }

    /// Normalised point that projects: `None` behind the camera or beyond the fold radius.
    pub fn normalised_of_camera_point(&self, c: &Vector3<f64>) -> Option<Vector2<f64>> {
        if !(c.z > MIN_DEPTH) {
            return None;
        }
        let n = Vector2::new(c.x / c.z, c.y / c.z);
        (n.norm() <= self.max_radius).then_some(n)
    }

    /// Camera-frame point → distorted pixel.
    pub fn project_camera_point(&self, c: &Vector3<f64>) -> Option<Vector2<f64>> {
        let n = self.normalised_of_camera_point(c)?;
        let d = self.distortion.distort(n);
        Some(Vector2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy))
    }

    /// Reprojection error in pixels of one correspondence; `f64::INFINITY` when the site point does
    /// not project (behind the camera, or outside the lens model).
    pub fn residual(&self, pose: &Pose, site: &Point3<f64>, pixel: &[f64; 2]) -> f64 {
        match self.project_camera_point(&pose.to_camera(site)) {
            Some(p) => (p - Vector2::new(pixel[0], pixel[1])).norm(),
            None => f64::INFINITY,
        }
    }
}

/// The rotation nearest to `m` in the Frobenius norm (`U diag(1, 1, det(U Vᵀ)) Vᵀ` from the SVD), which
/// is also the Kabsch rotation when `m = Σ a_i b_iᵀ` for centred point pairs `a_i ≈ R b_i`. `None` when
/// the SVD fails (non-finite input).
pub(crate) fn nearest_rotation(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let flip = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, (u * v_t).determinant().signum()));
    Some(u * flip * v_t)
}

/// How far apart two poses are: (rotation angle of `R_a R_bᵀ` in degrees, distance between the
/// camera centres in metres).
///
/// The angle is `atan2(‖vee(M − Mᵀ)‖ / 2, (tr M − 1) / 2)` for `M = R_a R_bᵀ`, which keeps full
/// precision for tiny angles where `acos` of the trace would lose half the digits.
pub fn pose_difference(a: &Extrinsics, b: &Extrinsics) -> (f64, f64) {
    let m = a.rotation_matrix() * b.rotation_matrix().transpose();
    let vee = Vector3::new(m[(2, 1)] - m[(1, 2)], m[(0, 2)] - m[(2, 0)], m[(1, 0)] - m[(0, 1)]);
    let angle = (0.5 * vee.norm()).atan2(0.5 * (m.trace() - 1.0));
    (angle.to_degrees(), (a.centre() - b.centre()).norm())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pose_difference_of_known_rotations() {
        let base = Extrinsics::look_at(&Point3::new(1.0, 2.0, 3.0), &Point3::new(10.0, 5.0, 0.0)).unwrap();
        let p = Pose::from_extrinsics(&base);
        for angle in [1e-10, 1e-4, 0.3, 3.0] {
            let turned = p.perturbed(&Vector3::new(0.0, angle, 0.0), &Vector3::zeros());
            let (deg, _) = pose_difference(&turned.extrinsics(), &base);
            assert!((deg.to_radians() - angle).abs() < 1e-12 * angle.max(1.0), "{angle}: {deg}");
        }
        // Translating by t moves the centre by Rᵀ t: its length.
        let moved = p.perturbed(&Vector3::zeros(), &Vector3::new(0.3, -0.4, 0.0));
        let (deg, metres) = pose_difference(&moved.extrinsics(), &base);
        assert!(deg == 0.0 && (metres - 0.5).abs() < 1e-12);
    }

    #[test]
    fn projection_matches_the_camera_model() {
        let k = Intrinsics { fx: 900.0, fy: 905.0, cx: 950.0, cy: 530.0, distortion: Distortion([-0.2, 0.05, 1e-3, -5e-4, 0.0]) };
        let e = Extrinsics::look_at(&Point3::new(0.0, 0.0, 6.0), &Point3::new(12.0, 9.0, 0.0)).unwrap();
        let cam = crate::camera::Camera::new(1920, 1080, k, e).unwrap();
        let lens = Lens::new(&k);
        let pose = Pose::from_extrinsics(&e);
        let x = Point3::new(10.0, 7.0, 0.5);
        let ours = lens.project_camera_point(&pose.to_camera(&x)).unwrap();
        assert!((ours - cam.project(&x).unwrap()).norm() < 1e-12);
        let n = lens.normalised(&[ours.x, ours.y]).unwrap();
        let c = pose.to_camera(&x);
        assert!((n - Vector2::new(c.x / c.z, c.y / c.z)).norm() < 1e-12);
        assert_eq!(lens.residual(&pose, &Point3::new(-5.0, -5.0, 6.0), &[0.0, 0.0]), f64::INFINITY);
    }
}
