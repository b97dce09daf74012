//! Least-squares rigid and similarity transforms between point sets (Umeyama 1991).
//!
//! Minimises Σ wᵢ |s R xᵢ + t − yᵢ|². With centred sets X, Y and Σ = Σ wᵢ yᵢ xᵢᵀ / W = U D Vᵀ, the
//! rotation is R = U S Vᵀ with S = diag(1, 1, det(U)det(V)) (so a reflection is never returned),
//! the scale s = tr(D S) / σ²ₓ, and t = ȳ − s R x̄. Sums are taken about the first point, so
//! UTM-sized coordinates keep their precision.

use nalgebra::{Matrix3, Matrix4, Point3, Vector3};

/// A similarity transform y = scale · R · x + t (scale 1 for a rigid one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    /// Rotation matrix (proper: det = +1).
    pub rotation: Matrix3<f64>,
    /// Translation.
    pub translation: Vector3<f64>,
    /// Uniform scale factor.
    pub scale: f64,
}

impl Similarity {
    /// The 4×4 homogeneous matrix.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(self.rotation * self.scale));
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }

    /// Applies the transform to a point.
    pub fn apply(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation * p.coords * self.scale + self.translation)
    }
}

/// Umeyama's estimate of the transform taking `src[i]` to `dst[i]` (unweighted). `None` when the
/// sets differ in length, have fewer than three points, or the source is degenerate (all points
/// collinear or identical), where the rotation is not determined.
pub fn umeyama(src: &[Point3<f64>], dst: &[Point3<f64>], with_scale: bool) -> Option<Similarity> {
    if src.len() != dst.len() {
        return None;
    }
    let w = vec![1.0; src.len()];
    estimate(src.iter().zip(dst).zip(&w).map(|((a, b), w)| (*a, *b, *w)), with_scale)
}

/// Weighted rigid estimate from `(source, target, weight)` triples (weights ≥ 0).
pub fn weighted_rigid(pairs: impl Iterator<Item = (Point3<f64>, Point3<f64>, f64)> + Clone) -> Option<Similarity> {
    estimate(pairs, false)
}

fn estimate(pairs: impl Iterator<Item = (Point3<f64>, Point3<f64>, f64)> + Clone, with_scale: bool) -> Option<Similarity> {
    let (a0, b0, _) = pairs.clone().next()?;
    let (mut wsum, mut n) = (0.0, 0usize);
    let (mut ma, mut mb) = (Vector3::zeros(), Vector3::zeros());
    for (a, b, w) in pairs.clone() {
        if !w.is_finite() || w < 0.0 {
            return None;
        }
        wsum += w;
        ma += (a - a0) * w;
        mb += (b - b0) * w;
        n += 1;
    }
    if n < 3 || wsum <= 0.0 {
        return None;
    }
    ma /= wsum;
    mb /= wsum;
    let mut cov = Matrix3::zeros();
    let mut var_a = 0.0;
    for (a, b, w) in pairs {
        let da = a - a0 - ma;
        let db = b - b0 - mb;
        cov += db * da.transpose() * w;
        var_a += da.norm_squared() * w;
    }
    cov /= wsum;
    var_a /= wsum;
    if var_a.is_nan() || var_a <= 0.0 {
        return None;
    }
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = svd.singular_values;
    // Degenerate: fewer than two significant directions of correlation (collinear/identical points).
    if d[1] <= d[0] * 1e-12 || !d[0].is_finite() {
        return None;
    }
    let mut s = Matrix3::identity();
    if (u.determinant() * vt.determinant()) < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let rotation = u * s * vt;
    let scale = if with_scale { (d[0] * s[(0, 0)] + d[1] * s[(1, 1)] + d[2] * s[(2, 2)]) / var_a } else { 1.0 };
    let ca = a0.coords + ma;
    let cb = b0.coords + mb;
    let translation = cb - rotation * ca * scale;
    Some(Similarity { rotation, translation, scale })
}

#[cfg(test)]
mod tests {
    use nalgebra::{Rotation3, Unit};

    use super::*;

    fn cloud() -> Vec<Point3<f64>> {
        (0..50).map(|i| {
            let f = i as f64;
            Point3::new((f * 0.37).sin() * 3.0, (f * 0.71).cos() * 2.0, (f * 1.3).sin() + f * 0.01)
        }).collect()
    }

    #[test]
    fn recovers_an_exact_similarity() {
        let r = Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::new(0.3, -1.0, 0.5)), 1.1);
        let t = Vector3::new(373_000.0, 4_300_000.0, 50.0);
        let s = 1.7;
        let src = cloud();
        let dst: Vec<_> = src.iter().map(|p| Point3::from(r * p.coords * s + t)).collect();
        let est = umeyama(&src, &dst, true).unwrap();
        // UTM-sized targets carry ~1e-9 m of rounding on a 3 m cloud: 1e-9 is f64's limit here.
        assert!((est.rotation - r.matrix()).norm() < 1e-9);
        assert!((est.scale - s).abs() < 1e-9);
        assert!((est.translation - t).norm() < 1e-7);
        let rigid = umeyama(&src, &dst.iter().map(|p| Point3::from((p.coords - t) / s + t)).collect::<Vec<_>>(), false).unwrap();
        assert!((rigid.rotation - r.matrix()).norm() < 1e-9 && rigid.scale == 1.0);
        // Near the origin the estimate is exact to rounding.
        let near: Vec<_> = src.iter().map(|p| Point3::from(r * p.coords + Vector3::new(1.0, 2.0, 3.0))).collect();
        assert!((umeyama(&src, &near, false).unwrap().rotation - r.matrix()).norm() < 1e-13);
    }

    #[test]
    fn reflections_are_not_returned_and_degenerate_sets_are_refused() {
        let src = cloud();
        let mirrored: Vec<_> = src.iter().map(|p| Point3::new(-p.x, p.y, p.z)).collect();
        let est = umeyama(&src, &mirrored, false).unwrap();
        assert!((est.rotation.determinant() - 1.0).abs() < 1e-12);
        let line: Vec<_> = (0..10).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(umeyama(&line, &line, false).is_none());
        let same = vec![Point3::new(1.0, 2.0, 3.0); 5];
        assert!(umeyama(&same, &same, false).is_none());
        assert!(umeyama(&src[..2], &src[..2], false).is_none());
    }
}
