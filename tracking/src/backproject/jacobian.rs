//! Pixel covariance → 3D covariance through the Jacobian of back-projection (the paper's Eq. 3).
//!
//! Back-projection is `X(u) = C + λ(u)·d(u)` with the ray meeting a surface; near a hit the surface
//! is its local plane, so the Jacobian is that of a ray–plane intersection. It is taken by central
//! differences of the exact mapping (undistortion included) rather than by hand: the mapping is
//! cheap, and one function then serves the map, the homography and the upper-body fallback. The
//! resulting covariance is rank 2 (on the plane) and stretches along the ray's ground track as the
//! ray grazes the surface: `|∂X/∂v| ∝ range / (f · |n·d|)`.

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Point3, Vector3};

use crate::camera::Camera;

/// Step of the central differences, pixels: small against the pixel noise, large against rounding.
const STEP_PX: f64 = 0.25;

/// `J Σ Jᵀ` for a pixel → point mapping `f`, with `J` by central differences at `pixel`.
pub fn propagate(pixel: [f64; 2], cov: &Matrix2<f64>, f: impl Fn([f64; 2]) -> Option<Point3<f64>>) -> Option<Matrix3<f64>> {
    let mut j = Matrix3x2::zeros();
    for axis in 0..2 {
        let (mut a, mut b) = (pixel, pixel);
        a[axis] += STEP_PX;
        b[axis] -= STEP_PX;
        let d = (f(a)? - f(b)?) / (2.0 * STEP_PX);
        j.set_column(axis, &d);
    }
    let s = j * cov * j.transpose();
    s.iter().all(|v| v.is_finite()).then_some(s)
}

/// Where the ray `o + λ d` (λ > 0) meets the plane through `p0` with normal `n`.
pub fn ray_plane(o: &Point3<f64>, d: &Vector3<f64>, p0: &Point3<f64>, n: &Vector3<f64>) -> Option<Point3<f64>> {
    let denom = n.dot(d);
    if denom.abs() < 1e-9 {
        return None;
    }
    let lambda = n.dot(&(p0 - o)) / denom;
    (lambda > 0.0).then(|| o + d * lambda)
}

/// The covariance of a point hit on the plane (`p0`, `n`) by the ray of `pixel`, plus `surface_std`
/// across the plane (the map's own thickness).
pub fn on_plane(camera: &Camera, pixel: [f64; 2], cov: &Matrix2<f64>, p0: &Point3<f64>, n: &Vector3<f64>, surface_std: f64) -> Option<Matrix3<f64>> {
    let along = propagate(pixel, cov, |p| {
        let (o, d) = camera.pixel_to_ray(&p.into())?;
        ray_plane(&o, &d, p0, n)
    })?;
    Some(along + n * n.transpose() * surface_std * surface_std)
}

/// `σ² I`.
pub fn floor(std: f64) -> Matrix3<f64> {
    Matrix3::identity() * (std * std)
}

/// Angular standard deviation of a pixel's ray, radians (mean focal length, both axes pooled).
pub fn ray_std(camera: &Camera, cov: &Matrix2<f64>) -> f64 {
    let k = &camera.intrinsics;
    (cov.trace() / 2.0).max(0.0).sqrt() / (0.5 * (k.fx + k.fy))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Distortion, Extrinsics, Intrinsics};

    fn camera(height: f64) -> Camera {
        let k = Intrinsics { fx: 500.0, fy: 500.0, cx: 319.5, cy: 179.5, distortion: Distortion::none() };
        Camera::new(640, 360, k, Extrinsics::look_at(&Point3::new(0.0, 0.0, height), &Point3::new(0.0, 30.0, 0.0)).unwrap()).unwrap()
    }

    fn ground_cov(cam: &Camera, target: Point3<f64>) -> Matrix3<f64> {
        let px = cam.project(&target).unwrap();
        on_plane(cam, [px.x, px.y], &Matrix2::identity(), &Point3::origin(), &Vector3::z(), 0.0).unwrap()
    }

    #[test]
    fn matches_the_closed_form_for_a_flat_ground() {
        // Camera at height h looking along +y; a ground point at distance y: a 1 px step in v moves
        // it by (y² + h²)/(f·h) along y (the derivative of y = h·cot(angle)), and a 1 px step in u
        // by the range over f along x.
        let (h, y) = (8.0, 30.0);
        let s = ground_cov(&camera(h), Point3::new(0.0, y, 0.0));
        let along = (y * y + h * h) / (500.0 * h);
        let across = (y * y + h * h).sqrt() / 500.0;
        assert!((s[(1, 1)].sqrt() / along - 1.0).abs() < 1e-3, "{} vs {along}", s[(1, 1)].sqrt());
        assert!((s[(0, 0)].sqrt() / across - 1.0).abs() < 1e-3, "{} vs {across}", s[(0, 0)].sqrt());
        assert!(s[(2, 2)].abs() < 1e-12);
    }

    #[test]
    fn grows_along_the_ray_as_it_grazes() {
        let near = ground_cov(&camera(8.0), Point3::new(0.0, 15.0, 0.0));
        let far = ground_cov(&camera(8.0), Point3::new(0.0, 60.0, 0.0));
        let low = ground_cov(&camera(3.0), Point3::new(0.0, 60.0, 0.0));
        assert!(far[(1, 1)] > 10.0 * near[(1, 1)]);
        assert!(low[(1, 1)] > 5.0 * far[(1, 1)]);
        // Across the ray it grows only with range.
        assert!(far[(0, 0)] < 20.0 * near[(0, 0)]);
    }

    #[test]
    fn a_ray_parallel_to_the_plane_has_no_intersection() {
        assert!(ray_plane(&Point3::new(0.0, 0.0, 1.0), &Vector3::x(), &Point3::origin(), &Vector3::z()).is_none());
        assert!(ray_plane(&Point3::new(0.0, 0.0, 1.0), &Vector3::z(), &Point3::origin(), &Vector3::z()).is_none());
    }
}
