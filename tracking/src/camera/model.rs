//! The pinhole camera with OpenCV distortion, in DESIGN.md's conventions: `x_cam = R · X_site + t`
//! (camera looks along +z, x right, y down), pixel `(u, v) = (fx x_d + cx, fy y_d + cy)` with the
//! origin at the centre of the top-left pixel.

use nalgebra::{Matrix3, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::distortion::Distortion;
use crate::error::{Result, TrackingError};

/// Focal lengths and principal point in pixels, and the lens distortion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
    /// `[k1, k2, p1, p2, k3]`; zeros when omitted.
    #[serde(default)]
    pub distortion: Distortion,
}

/// The site-to-camera rigid transform: `x_cam = rotation · X_site + translation`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Extrinsics {
    /// Rotation matrix, rows as arrays.
    pub rotation: [[f64; 3]; 3],
    /// Translation, metres.
    pub translation: [f64; 3],
}

impl Extrinsics {
    /// From a rotation matrix and translation.
    pub fn new(rotation: &Matrix3<f64>, translation: &Vector3<f64>) -> Self {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = rotation[(i, j)];
            }
        }
        Extrinsics { rotation: r, translation: [translation.x, translation.y, translation.z] }
    }

    /// A camera at `centre` looking at `target`, with image "up" as close to site +z as possible.
    /// `None` when the viewing direction is vertical or zero.
    pub fn look_at(centre: &Point3<f64>, target: &Point3<f64>) -> Option<Self> {
        let z = (target - centre).try_normalize(1e-12)?;
        let x = z.cross(&Vector3::z()).try_normalize(1e-9)?; // right
        let y = z.cross(&x); // down
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        Some(Extrinsics::new(&r, &(-(r * centre.coords))))
    }

    /// The rotation as a matrix.
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        let r = &self.rotation;
        Matrix3::new(r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2])
    }

    /// The translation as a vector.
    pub fn translation_vector(&self) -> Vector3<f64> {
        Vector3::from(self.translation)
    }

    /// The camera centre in the site frame, `−Rᵀ t`.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(-(self.rotation_matrix().transpose() * self.translation_vector()))
    }

    /// Checks that the rotation is orthonormal with determinant +1 (to 1e-6) and all values finite.
    pub fn validate(&self) -> Result<()> {
        let r = self.rotation_matrix();
        if !r.iter().chain(self.translation.iter()).all(|v| v.is_finite()) {
            return Err(TrackingError::Input("extrinsics contain a non-finite value".into()));
        }
        let err = (r * r.transpose() - Matrix3::identity()).abs().max();
        if err > 1e-6 || (r.determinant() - 1.0).abs() > 1e-6 {
            return Err(TrackingError::Input(format!(
                "extrinsic rotation is not a rotation matrix (|R Rᵀ − I| = {err:.2e}, det = {:.6})",
                r.determinant()
            )));
        }
        Ok(())
    }
}

/// A calibrated camera: image size, intrinsics and extrinsics.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Intrinsics.
    pub intrinsics: Intrinsics,
    /// Site → camera transform.
    pub extrinsics: Extrinsics,
    rotation: Matrix3<f64>,
    translation: Vector3<f64>,
    max_radius: f64,
}

impl Camera {
    /// A camera; errors on a non-positive size or focal length, a non-finite value, or a rotation
    /// that is not one.
    pub fn new(width: u32, height: u32, intrinsics: Intrinsics, extrinsics: Extrinsics) -> Result<Self> {
        let k = &intrinsics;
        if width == 0 || height == 0 {
            return Err(TrackingError::Input(format!("camera image size {width}×{height} must be positive")));
        }
        if !(k.fx > 0.0 && k.fy > 0.0 && k.fx.is_finite() && k.fy.is_finite() && k.cx.is_finite() && k.cy.is_finite()) {
            return Err(TrackingError::Input(format!("camera intrinsics fx={}, fy={}, cx={}, cy={} are not valid", k.fx, k.fy, k.cx, k.cy)));
        }
        if !k.distortion.0.iter().all(|v| v.is_finite()) {
            return Err(TrackingError::Input("distortion coefficients must be finite".into()));
        }
        extrinsics.validate()?;
        Ok(Camera {
            width,
            height,
            intrinsics,
            extrinsics,
            rotation: extrinsics.rotation_matrix(),
            translation: extrinsics.translation_vector(),
            max_radius: intrinsics.distortion.max_radius(),
        })
    }

    /// The camera centre in the site frame.
    pub fn centre(&self) -> Point3<f64> {
        Point3::from(-(self.rotation.transpose() * self.translation))
    }

    /// Site point → camera coordinates.
    pub fn to_camera(&self, x: &Point3<f64>) -> Vector3<f64> {
        self.rotation * x.coords + self.translation
    }

    /// Normalised undistorted coordinates → pixel (applies distortion).
    pub fn normalized_to_pixel(&self, n: Vector2<f64>) -> Vector2<f64> {
        let d = self.intrinsics.distortion.distort(n);
        let k = &self.intrinsics;
        Vector2::new(k.fx * d.x + k.cx, k.fy * d.y + k.cy)
    }

    /// Projects a site point to a pixel. `None` when the point is behind the camera (z ≤ 1 mm) or
    /// beyond the radius where the lens model folds back. The pixel may lie outside the image; see
    /// [`Camera::in_image`].
    pub fn project(&self, x: &Point3<f64>) -> Option<Vector2<f64>> {
        let c = self.to_camera(x);
        if c.z <= 1e-3 {
            return None;
        }
        let n = Vector2::new(c.x / c.z, c.y / c.z);
        if n.norm() > self.max_radius {
            return None;
        }
        Some(self.normalized_to_pixel(n))
    }

    /// Whether a pixel lies inside the image, whose pixels span `[-0.5, width - 0.5]` ×
    /// `[-0.5, height - 0.5]` (pixel centres at integers).
    pub fn in_image(&self, p: &Vector2<f64>) -> bool {
        p.x >= -0.5 && p.y >= -0.5 && p.x <= self.width as f64 - 0.5 && p.y <= self.height as f64 - 0.5
    }

    /// Pixel → undistorted normalised coordinates (`None` where undistortion does not converge).
    pub fn undistort_pixel(&self, p: &Vector2<f64>) -> Option<Vector2<f64>> {
        let k = &self.intrinsics;
        let d = Vector2::new((p.x - k.cx) / k.fx, (p.y - k.cy) / k.fy);
        self.intrinsics.distortion.undistort(d)
    }

    /// The ray through a pixel in the site frame: (camera centre, unit direction).
    pub fn pixel_to_ray(&self, p: &Vector2<f64>) -> Option<(Point3<f64>, Vector3<f64>)> {
        let n = self.undistort_pixel(p)?;
        let dir_cam = Vector3::new(n.x, n.y, 1.0).normalize();
        Some((self.centre(), self.rotation.transpose() * dir_cam))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        let k = Intrinsics { fx: 460.0, fy: 455.0, cx: 321.0, cy: 178.5, distortion: Distortion([-0.25, 0.07, 3e-4, -2e-4, 0.0]) };
        let e = Extrinsics::look_at(&Point3::new(10.0, -5.0, 8.0), &Point3::new(30.0, 20.0, 0.0)).unwrap();
        Camera::new(640, 360, k, e).unwrap()
    }

    #[test]
    fn look_at_puts_the_target_on_the_principal_point() {
        let c = camera();
        let p = c.project(&Point3::new(30.0, 20.0, 0.0)).unwrap();
        assert!((p - Vector2::new(321.0, 178.5)).norm() < 1e-9);
        // Up in the world is up (smaller v) in the image.
        let up = c.project(&Point3::new(30.0, 20.0, 2.0)).unwrap();
        assert!(up.y < p.y);
        assert!((c.centre() - Point3::new(10.0, -5.0, 8.0)).norm() < 1e-12);
    }

    #[test]
    fn pixel_ray_passes_through_the_projected_point() {
        let c = camera();
        let x = Point3::new(25.0, 8.0, 0.3);
        let p = c.project(&x).unwrap();
        let (o, d) = c.pixel_to_ray(&p).unwrap();
        let v = x - o;
        let off = (v - d * v.dot(&d)).norm();
        assert!(off < 1e-9, "ray misses the point by {off}");
        assert!((d.norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn behind_the_camera_does_not_project_and_bad_input_is_refused() {
        let c = camera();
        assert!(c.project(&Point3::new(-10.0, -30.0, 8.0)).is_none());
        let mut bad = c.extrinsics;
        bad.rotation[0][0] = 2.0;
        assert!(Camera::new(640, 360, c.intrinsics, bad).is_err());
        let mut k = c.intrinsics;
        k.fx = 0.0;
        assert!(Camera::new(640, 360, k, c.extrinsics).is_err());
        assert!(Camera::new(0, 360, c.intrinsics, c.extrinsics).is_err());
    }
}
