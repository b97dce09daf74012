//! Rigid-transform helpers: the pose-error measure, the GPS-sized prior, 4×4 text matrices.
//!
//! Pose error is measured as the data README defines it: the rotation angle of GT⁻¹·T, and the
//! distance between where T and GT put the source cloud's centroid. The centroid form keeps clouds in
//! UTM coordinates from being penalised for a rotation about a far-away origin. The [`Prior`] bounds
//! an answer the same way, relative to the initial transform.

use nalgebra::{Matrix3, Matrix4, Point3};

use crate::error::{RegistrationError, Result};

/// Rotation angle (radians, in [0, π]) of the rotation part of `m`.
pub fn rotation_angle(m: &Matrix3<f64>) -> f64 {
    let c = ((m.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    c.acos()
}

/// Applies a 4×4 homogeneous transform to a point.
#[inline]
pub fn transform_point(t: &Matrix4<f64>, p: &Point3<f64>) -> Point3<f64> {
    let r = t.fixed_view::<3, 3>(0, 0);
    let tr = t.fixed_view::<3, 1>(0, 3);
    Point3::from(r * p.coords + tr)
}

/// Pose error of `estimate` against `truth` for a source cloud with centroid `centroid`: (rotation
/// angle in degrees, centroid displacement in metres).
pub fn pose_error(truth: &Matrix4<f64>, estimate: &Matrix4<f64>, centroid: &Point3<f64>) -> (f64, f64) {
    let rt = truth.fixed_view::<3, 3>(0, 0).into_owned();
    let re = estimate.fixed_view::<3, 3>(0, 0).into_owned();
    let angle = rotation_angle(&(rt.transpose() * re)).to_degrees();
    let d = (transform_point(truth, centroid) - transform_point(estimate, centroid)).norm();
    (angle, d)
}

/// How far an answer may stray from the initial transform: the rotation angle of the correction and
/// the displacement of the source centroid. `f64::INFINITY` leaves a bound open (the default).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    /// Largest rotation of the correction, radians.
    pub max_rotation: f64,
    /// Largest displacement of the source centroid, metres.
    pub max_translation: f64,
}

impl Default for Prior {
    fn default() -> Self {
        Prior { max_rotation: f64::INFINITY, max_translation: f64::INFINITY }
    }
}

impl Prior {
    /// A prior from degrees and metres.
    pub fn new(max_rotation_deg: f64, max_translation_m: f64) -> Self {
        Prior { max_rotation: max_rotation_deg.to_radians(), max_translation: max_translation_m }
    }

    /// True when neither bound is set.
    pub fn is_unbounded(&self) -> bool {
        self.max_rotation.is_infinite() && self.max_translation.is_infinite()
    }

    /// Whether a correction `delta` (applied after the initial transform) respects the bounds for a
    /// source centroid `centroid` (in the initial-transform frame).
    pub fn admits(&self, delta: &Matrix4<f64>, centroid: &Point3<f64>) -> bool {
        let r = delta.fixed_view::<3, 3>(0, 0).into_owned();
        rotation_angle(&r) <= self.max_rotation && (transform_point(delta, centroid) - centroid).norm() <= self.max_translation
    }

    /// Upper bound on how far any point `p` can move under an admitted correction: the centroid's
    /// displacement plus the rotation's sweep of `p` about the centroid.
    pub fn reach(&self, p: &Point3<f64>, centroid: &Point3<f64>) -> f64 {
        let ang = self.max_rotation.min(std::f64::consts::PI);
        self.max_translation + 2.0 * (ang * 0.5).sin() * (p - centroid).norm()
    }

    /// Validates the bounds (non-negative, not NaN).
    pub fn validate(&self) -> Result<()> {
        if self.max_rotation.is_nan() || self.max_rotation < 0.0 || self.max_translation.is_nan() || self.max_translation < 0.0 {
            return Err(RegistrationError::InvalidParameter("prior bounds must be non-negative".into()));
        }
        Ok(())
    }
}

/// Parses a 4×4 matrix written as 16 whitespace- or comma-separated numbers, row by row (the
/// `gt_source_to_target.txt` and `--init` format). The last row must be 0 0 0 1 and the rotation
/// block orthonormal to 1e-3 (text matrices often carry 6–9 digits, and published ground truths are
/// not always orthonormalised: 3DMatch's demo pair is off by 1.2e-4). See [`orthonormalise`].
pub fn parse_matrix4(text: &str) -> Result<Matrix4<f64>> {
    let vals: Vec<f64> = text
        .split(|c: char| c.is_whitespace() || c == ',' || c == '[' || c == ']')
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<f64>().map_err(|_| RegistrationError::InvalidInput(format!("not a number in matrix: {s:?}"))))
        .collect::<Result<_>>()?;
    if vals.len() != 16 {
        return Err(RegistrationError::InvalidInput(format!("a 4x4 matrix needs 16 numbers, found {}", vals.len())));
    }
    if vals.iter().any(|v| !v.is_finite()) {
        return Err(RegistrationError::InvalidInput("matrix has a non-finite entry".into()));
    }
    let m = Matrix4::from_row_slice(&vals);
    let last = m.row(3);
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(RegistrationError::InvalidInput("the last row of a rigid transform must be 0 0 0 1".into()));
    }
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    if (r.transpose() * r - Matrix3::identity()).norm() > 1e-3 || r.determinant() < 0.0 {
        return Err(RegistrationError::InvalidInput("the matrix is not a rigid transform (rotation block not orthonormal)".into()));
    }
    Ok(m)
}

/// Re-orthonormalises the rotation block of a rigid transform read from text (nearest rotation).
pub fn orthonormalise(m: &Matrix4<f64>) -> Matrix4<f64> {
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    let svd = r.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return *m };
    let mut out = *m;
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&(u * vt));
    out
}

#[cfg(test)]
mod tests {
    use nalgebra::{Rotation3, Vector3};

    use super::*;

    #[test]
    fn pose_error_of_a_known_offset() {
        let gt = Matrix4::identity();
        let mut est = Rotation3::from_axis_angle(&Vector3::z_axis(), 2f64.to_radians()).to_homogeneous();
        est[(0, 3)] = 0.3;
        let c = Point3::new(0.0, 0.0, 0.0);
        let (a, d) = pose_error(&gt, &est, &c);
        assert!((a - 2.0).abs() < 1e-9 && (d - 0.3).abs() < 1e-12);
    }

    #[test]
    fn prior_admits_and_refuses() {
        let p = Prior::new(10.0, 5.0);
        let c = Point3::new(100.0, 0.0, 0.0);
        let small = Rotation3::from_axis_angle(&Vector3::z_axis(), 5f64.to_radians()).to_homogeneous();
        // Rotating about the origin moves a centroid 100 m out by 8.7 m: refused on translation.
        assert!(!p.admits(&small, &c));
        assert!(p.admits(&small, &Point3::origin()));
        let big = Rotation3::from_axis_angle(&Vector3::z_axis(), 20f64.to_radians()).to_homogeneous();
        assert!(!p.admits(&big, &Point3::origin()));
        assert!(Prior::default().admits(&big, &c));
    }

    #[test]
    fn parses_text_matrices_and_refuses_bad_ones() {
        let m = parse_matrix4("1 0 0 1\n0 1 0 2\n0 0 1 3\n0 0 0 1\n").unwrap();
        assert_eq!(m[(1, 3)], 2.0);
        assert!(parse_matrix4("1 0 0 1 0 1 0 2").is_err());
        assert!(parse_matrix4("2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1").is_err());
        assert!(parse_matrix4("1 0 0 0 0 1 0 0 0 0 1 0 0 0 1 1").is_err());
        assert!(parse_matrix4("1 0 0 x 0 1 0 0 0 0 1 0 0 0 0 1").is_err());
    }
}
