//! The shape of a set of site points, from the eigenvalues of its covariance: all at one spot, on a
//! line, on a plane, or spread in 3D. It picks the minimal solver (EPnP is degenerate on a plane,
//! the homography solver needs one) and refuses sets no solver can use.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};

/// Standard deviation (metres) along the main axis below which the points count as one spot.
pub(crate) const IDENTICAL_SPREAD_M: f64 = 1e-6;
/// Second-axis over first-axis standard deviation below which the points count as collinear.
pub(crate) const COLLINEAR_RATIO: f64 = 1e-3;
/// Third-axis over second-axis standard deviation below which the points count as coplanar: the
/// planar solver then initialises (EPnP's control points would span almost no volume).
pub(crate) const PLANAR_RATIO: f64 = 0.03;

/// What a point set looks like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Shape {
    Identical,
    Collinear,
    Planar,
    General,
}

/// Centroid, principal axes (columns, largest variance first, right-handed) and the standard
/// deviation along each.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Spread {
    pub centroid: Point3<f64>,
    pub axes: Matrix3<f64>,
    pub sigma: Vector3<f64>,
}

impl Spread {
    /// `None` for an empty set, or coordinates so large that their covariance overflows.
    pub fn of<'a>(points: impl Iterator<Item = &'a Point3<f64>> + Clone) -> Option<Spread> {
        let n = points.clone().count();
        if n == 0 {
            return None;
        }
        let centroid = Point3::from(points.clone().fold(Vector3::zeros(), |s, p| s + p.coords) / n as f64);
        let cov = points.fold(Matrix3::zeros(), |s, p| {
            let d = p - centroid;
            s + d * d.transpose()
        }) / n as f64;
        // nalgebra's eigen-solver iterates without limit; never hand it non-finite numbers.
        if !cov.iter().all(|v| v.is_finite()) {
            return None;
        }
        let eig = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let e1 = eig.eigenvectors.column(order[0]).into_owned();
        let e2 = eig.eigenvectors.column(order[1]).into_owned();
        let e3 = e1.cross(&e2); // right-handed, so a frame built on these axes is a rotation
        let sigma = Vector3::from_iterator(order.iter().map(|&i| eig.eigenvalues[i].max(0.0).sqrt()));
        Some(Spread { centroid, axes: Matrix3::from_columns(&[e1, e2, e3]), sigma })
    }

    pub fn shape(&self) -> Shape {
        let s = &self.sigma;
        if !(s[0] >= IDENTICAL_SPREAD_M) {
            Shape::Identical
        } else if s[1] < COLLINEAR_RATIO * s[0] {
            Shape::Collinear
        } else if s[2] < PLANAR_RATIO * s[1] {
            Shape::Planar
        } else {
            Shape::General
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(points: &[[f64; 3]]) -> Shape {
        let p: Vec<Point3<f64>> = points.iter().map(|v| Point3::from(*v)).collect();
        Spread::of(p.iter()).unwrap().shape()
    }

    #[test]
    fn classifies_by_eigenvalues() {
        assert_eq!(shape(&[[1.0, 2.0, 3.0]; 5]), Shape::Identical);
        assert_eq!(shape(&[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [5.0, 5.0, 5.0]]), Shape::Collinear);
        // A tilted plane z = x + y.
        assert_eq!(shape(&[[0.0, 0.0, 0.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [3.0, 2.0, 5.0]]), Shape::Planar);
        assert_eq!(shape(&[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), Shape::General);
        let p = [Point3::new(0.0, 0.0, 0.0), Point3::new(4.0, 0.0, 0.0), Point3::new(0.0, 2.0, 0.0)];
        let s = Spread::of(p.iter()).unwrap();
        assert!((s.axes.determinant() - 1.0).abs() < 1e-12 && s.sigma[0] > s.sigma[1]);
    }
}
