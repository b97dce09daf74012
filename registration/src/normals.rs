//! Surface normals by principal component analysis over each point's neighbourhood.
//!
//! As Open3D's `EstimateNormals` with `KDTreeSearchParamHybrid(radius, max_nn)`: the neighbours of a
//! point are its `max_nn` nearest within `radius` (the point itself included), the normal is the
//! eigenvector of their covariance with the smallest eigenvalue. A point with fewer than three
//! neighbours gets no normal (the zero vector), which later stages skip.
//!
//! PCA fixes a normal's line, not its sign. FPFH depends on the sign, so the two clouds of a pair
//! must follow one rule: every normal is flipped to face a viewpoint, by default one cloud-extent
//! above the cloud's centroid ("seen from above the middle"). That rule is right for aerial and
//! drone clouds (ground normals up), and for a scan whose sensor sits near the middle of its cloud
//! (walls face the sensor). Open3D leaves signs as its eigen-solver returns them.

use std::sync::OnceLock;

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

use crate::error::{RegistrationError, Result};
use crate::search::{KdTree, Neighbour, Neighbourhoods};

/// Where normals are made to face.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Orientation {
    /// Towards a point one largest-extent above the cloud's centroid (the default).
    AboveCentroid,
    /// Towards a fixed viewpoint (e.g. a TLS station's position), in the cloud's coordinates.
    Viewpoint(Point3<f64>),
    /// Leave the sign as PCA gives it.
    None,
}

/// Neighbourhood and orientation of the normal estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalParams {
    /// Search radius in metres (default 1.0; the pipeline uses 2 × voxel, as Open3D's tutorial).
    pub radius: f64,
    /// Most neighbours used (default 30, as Open3D's tutorial).
    pub max_nn: usize,
    /// Sign rule (default [`Orientation::AboveCentroid`]).
    pub orientation: Orientation,
}

impl Default for NormalParams {
    fn default() -> Self {
        NormalParams { radius: 1.0, max_nn: 30, orientation: Orientation::AboveCentroid }
    }
}

/// Unit normals of `points` (zero where a point has under three neighbours), using `tree` built over
/// the same `points`.
pub fn estimate_normals(points: &[Point3<f64>], tree: &KdTree, params: &NormalParams) -> Vec<Vector3<f64>> {
    let viewpoint = viewpoint(points, params);
    points.par_iter().map(|p| normal_at(points, tree, params, viewpoint, p)).collect()
}

/// The normals of [`estimate_normals`], each point's neighbours taken from `neighbourhoods` (searched
/// over the same `points`) instead of a search of its own.
///
/// Errors when `neighbourhoods` do not cover the normal's radius and neighbour count, or were not
/// searched over as many points.
pub fn estimate_normals_with(points: &[Point3<f64>], neighbourhoods: &Neighbourhoods, params: &NormalParams) -> Result<Vec<Vector3<f64>>> {
    let k = params.max_nn.max(3);
    if !neighbourhoods.covers(params.radius, k) || neighbourhoods.len() != points.len() {
        return Err(RegistrationError::InvalidParameter(format!(
            "neighbourhoods of {} points within {} m (≤ {}) cannot give normals of {} points within {} m (≤ {k})",
            neighbourhoods.len(),
            neighbourhoods.radius(),
            neighbourhoods.max_nn(),
            points.len(),
            params.radius
        )));
    }
    let viewpoint = viewpoint(points, params);
    Ok((0..points.len())
        .into_par_iter()
        .map_init(Vec::new, |scratch, i| oriented_normal(points, neighbourhoods.nearest(i, k, params.radius, scratch), viewpoint, &points[i]))
        .collect())
}

/// Normals computed on first use, each exactly as [`estimate_normals`] computes it.
///
/// Fine registration against a large target (a UAV cloud of the whole site, a TLS station seeing
/// a corner of it) only ever asks for the normals of target points near the source; computing all
/// of them up front cost 98.7 s on the paper-scale site's 10.8 M points. Safe to share across
/// threads: a normal two threads ask for at once is computed once.
pub struct LazyNormals<'a> {
    points: &'a [Point3<f64>],
    tree: &'a KdTree,
    params: NormalParams,
    viewpoint: Option<Point3<f64>>,
    cache: Vec<OnceLock<Vector3<f64>>>,
}

impl<'a> LazyNormals<'a> {
    /// Normals of `points` (searched through `tree`, built over the same points), none computed yet.
    pub fn new(points: &'a [Point3<f64>], tree: &'a KdTree, params: NormalParams) -> Self {
        let viewpoint = viewpoint(points, &params);
        LazyNormals { points, tree, params, viewpoint, cache: (0..points.len()).map(|_| OnceLock::new()).collect() }
    }

    /// The normal of point `i` (zero when it has under three neighbours).
    #[inline]
    pub fn get(&self, i: usize) -> Vector3<f64> {
        *self.cache[i].get_or_init(|| normal_at(self.points, self.tree, &self.params, self.viewpoint, &self.points[i]))
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there is no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// How many normals have been computed so far.
    pub fn computed(&self) -> usize {
        self.cache.iter().filter(|c| c.get().is_some()).count()
    }
}

fn viewpoint(points: &[Point3<f64>], params: &NormalParams) -> Option<Point3<f64>> {
    match params.orientation {
        Orientation::AboveCentroid => Some(above_centroid(points)),
        Orientation::Viewpoint(v) => Some(v),
        Orientation::None => None,
    }
}

#[inline]
fn normal_at(points: &[Point3<f64>], tree: &KdTree, params: &NormalParams, viewpoint: Option<Point3<f64>>, p: &Point3<f64>) -> Vector3<f64> {
    oriented_normal(points, &tree.knn_within(p, params.max_nn.max(3), params.radius), viewpoint, p)
}

/// The PCA normal of `p` from its neighbours `nb` (itself included), facing `viewpoint`; zero with
/// under three neighbours or a degenerate neighbourhood.
#[inline]
fn oriented_normal(points: &[Point3<f64>], nb: &[Neighbour], viewpoint: Option<Point3<f64>>, p: &Point3<f64>) -> Vector3<f64> {
    if nb.len() < 3 {
        return Vector3::zeros();
    }
    let n = pca_normal(nb.iter().map(|n| &points[n.index]));
    match (n, viewpoint) {
        (Some(n), Some(v)) if n.dot(&(v - p)) < 0.0 => -n,
        (Some(n), _) => n,
        (None, _) => Vector3::zeros(),
    }
}

/// The viewpoint of [`Orientation::AboveCentroid`].
pub fn above_centroid(points: &[Point3<f64>]) -> Point3<f64> {
    if points.is_empty() {
        return Point3::origin();
    }
    let mut min = Vector3::repeat(f64::INFINITY);
    let mut max = Vector3::repeat(f64::NEG_INFINITY);
    let mut sum = Vector3::zeros();
    let origin = points[0].coords;
    for p in points {
        min = min.inf(&p.coords);
        max = max.sup(&p.coords);
        sum += p.coords - origin;
    }
    let c = origin + sum / points.len() as f64;
    Point3::from(c + Vector3::new(0.0, 0.0, (max - min).max()))
}

/// Smallest-eigenvalue eigenvector of the neighbourhood covariance, or `None` for a degenerate
/// neighbourhood (all points identical).
pub fn pca_normal<'a>(pts: impl Iterator<Item = &'a Point3<f64>> + Clone) -> Option<Vector3<f64>> {
    let (cov, _) = covariance(pts)?;
    smallest_eigenvector(&cov)
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix, `None` when the matrix is
/// zero. Closed form for the eigenvalues (trigonometric solution of the characteristic cubic), then
/// the eigenvector as the largest cross product of two rows of (A − λI), with a fallback to the
/// iterative solver when the smallest eigenvalue is (nearly) repeated.
pub fn smallest_eigenvector(cov: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let scale = cov.abs().max();
    if !scale.is_finite() || scale <= 0.0 {
        return None;
    }
    let a = cov / scale;
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let q = a.trace() / 3.0;
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p > 1e-12 {
        let b = (a - Matrix3::identity() * q) / p;
        let r = (b.determinant() / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        let l_max = q + 2.0 * p * phi.cos();
        let l_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos();
        let l_mid = 3.0 * q - l_max - l_min;
        // Well separated from the middle eigenvalue: cross products of rows of A − λI.
        if (l_mid - l_min) > 1e-6 * (l_max - l_min).max(1e-300) {
            let m = a - Matrix3::identity() * l_min;
            let (r0, r1, r2) = (m.row(0).transpose(), m.row(1).transpose(), m.row(2).transpose());
            let c = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
            let best = c.iter().max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
            let n = best.norm();
            if n > 1e-12 {
                return Some(best / n);
            }
        }
    }
    let eig = cov.symmetric_eigen();
    let (mut imin, mut imax) = (0, 0);
    for i in 1..3 {
        if eig.eigenvalues[i] < eig.eigenvalues[imin] {
            imin = i;
        }
        if eig.eigenvalues[i] > eig.eigenvalues[imax] {
            imax = i;
        }
    }
    if eig.eigenvalues[imax] <= 0.0 {
        return None;
    }
    let n = eig.eigenvectors.column(imin).into_owned();
    let norm = n.norm();
    (norm > 0.0).then(|| n / norm)
}

/// Covariance (divided by n) and mean of a set of points; `None` when empty.
pub fn covariance<'a>(pts: impl Iterator<Item = &'a Point3<f64>> + Clone) -> Option<(Matrix3<f64>, Point3<f64>)> {
    let mut it = pts.clone();
    let first = it.next()?.coords;
    let mut n = 0usize;
    let mut sum = Vector3::zeros();
    for p in pts.clone() {
        sum += p.coords - first;
        n += 1;
    }
    let mean = sum / n as f64;
    let mut cov = Matrix3::zeros();
    for p in pts {
        let d = p.coords - first - mean;
        cov += d * d.transpose();
    }
    Some((cov / n as f64, Point3::from(first + mean)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plane_normals_are_the_plane_normal_facing_the_viewpoint() {
        // A tilted plane z = 0.5 x; its unit normal is (-0.5, 0, 1)/|.|.
        let mut pts = Vec::new();
        for i in 0..30 {
            for j in 0..30 {
                let (x, y) = (i as f64 * 0.1, j as f64 * 0.1);
                pts.push(Point3::new(x, y, 0.5 * x));
            }
        }
        let tree = KdTree::new(&pts);
        let params = NormalParams { radius: 0.35, ..Default::default() };
        let normals = estimate_normals(&pts, &tree, &params);
        let expect = Vector3::new(-0.5, 0.0, 1.0).normalize();
        for n in &normals {
            assert!((n - expect).norm() < 1e-9, "{n:?}");
        }
        let down = NormalParams { orientation: Orientation::Viewpoint(Point3::new(0.0, 0.0, -100.0)), ..params };
        assert!(estimate_normals(&pts, &tree, &down).iter().all(|n| (n + expect).norm() < 1e-9));
        let lazy = LazyNormals::new(&pts, &tree, down);
        assert_eq!(lazy.computed(), 0);
        assert_eq!(lazy.get(17), estimate_normals(&pts, &tree, &down)[17]);
        assert_eq!(lazy.computed(), 1);
    }

    #[test]
    fn isolated_and_identical_points_get_no_normal() {
        let pts = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(10.0, 0.0, 0.0)];
        let tree = KdTree::new(&pts);
        assert!(estimate_normals(&pts, &tree, &NormalParams::default()).iter().all(|n| n.norm() == 0.0));
        let same = vec![Point3::new(1.0, 1.0, 1.0); 10];
        let tree = KdTree::new(&same);
        assert!(estimate_normals(&same, &tree, &NormalParams::default()).iter().all(|n| n.norm() == 0.0));
    }
}

#[cfg(test)]
mod eigen_tests {
    use nalgebra::{Rotation3, Vector3};

    use super::*;

    #[test]
    fn closed_form_eigenvector_matches_the_iterative_solver() {
        for (i, ev) in [[1.0, 2.0, 3.0], [1e-6, 0.5, 0.5], [0.2, 0.2, 4.0], [3.0, 3.0, 3.0]].iter().enumerate() {
            let r = Rotation3::from_euler_angles(0.3 * i as f64, 1.1, -0.4);
            let d = Matrix3::from_diagonal(&Vector3::new(ev[0], ev[1], ev[2]));
            let a = r * d * r.transpose();
            let n = smallest_eigenvector(&a).unwrap();
            let lambda = (a * n).dot(&n);
            let emin = ev.iter().copied().fold(f64::INFINITY, f64::min);
            assert!((lambda - emin).abs() < 1e-9, "{ev:?}: {lambda}");
            assert!((n.norm() - 1.0).abs() < 1e-12);
        }
        assert!(smallest_eigenvector(&Matrix3::zeros()).is_none());
    }
}
