//! A 3-D k-d tree (kiddo 6 `ImmutableKdTree`) behind a small, stable interface.

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

/// One neighbour found by a query: its index in the slice the tree was built from, and its
/// **squared** distance to the query point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index into the points the tree was built from.
    pub index: usize,
    /// Squared Euclidean distance to the query, in squared metres.
    pub dist_sq: f64,
}

/// An immutable k-d tree over 3-D points.
///
/// Built once, queried from many threads (`Sync`). An empty point set gives an empty tree whose
/// queries return nothing. Points are stored in `f32` **relative to the centre of their bounds**
/// (kiddo's f32 leaves are searched with twice the SIMD width of f64): for a cloud 10 km across
/// that is 0.5 mm resolution at worst, so UTM or ECEF inputs are safe. The returned squared
/// distances are recomputed in `f64` from a copy of the points, so they are exact.
pub struct KdTree {
    tree: Option<ImmutableKdTree<f32, 3>>,
    origin: [f64; 3],
    points: Vec<Point3<f64>>,
}

impl KdTree {
    /// Builds a tree over `points`; neighbour indices refer to this slice.
    pub fn new(points: &[Point3<f64>]) -> Self {
        if points.is_empty() {
            return KdTree { tree: None, origin: [0.0; 3], points: Vec::new() };
        }
        let (mut min, mut max) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in points {
            for i in 0..3 {
                min[i] = min[i].min(p[i]);
                max[i] = max[i].max(p[i]);
            }
        }
        let origin = [0.5 * (min[0] + max[0]), 0.5 * (min[1] + max[1]), 0.5 * (min[2] + max[2])];
        let entries: Vec<[f32; 3]> =
            points.iter().map(|p| [(p.x - origin[0]) as f32, (p.y - origin[1]) as f32, (p.z - origin[2]) as f32]).collect();
        let tree = ImmutableKdTree::new_from_slice(&entries).ok();
        KdTree { tree, origin, points: points.to_vec() }
    }

    #[inline]
    fn hit(&self, item: u32, q: &Point3<f64>) -> Neighbour {
        let index = item as usize;
        Neighbour { index, dist_sq: (self.points[index] - q).norm_squared() }
    }

    #[inline]
    fn local(&self, q: &Point3<f64>) -> [f32; 3] {
        [(q.x - self.origin[0]) as f32, (q.y - self.origin[1]) as f32, (q.z - self.origin[2]) as f32]
    }

    /// Number of points in the tree.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The nearest point to `q`, if the tree is not empty.
    #[inline]
    pub fn nearest(&self, q: &Point3<f64>) -> Option<Neighbour> {
        let tree = self.tree.as_ref()?;
        let r = tree.query(&self.local(q)).nearest_one::<SquaredEuclidean<f32>>().execute();
        Some(self.hit(r.item, q))
    }

    /// The nearest point to `q` if one lies within `radius` (metres). Faster than [`KdTree::nearest`]
    /// when most queries have a near neighbour: the search prunes everything beyond the radius.
    #[inline]
    pub fn nearest_within(&self, q: &Point3<f64>, radius: f64) -> Option<Neighbour> {
        let tree = self.tree.as_ref()?;
        let k = NonZero::new(1usize)?;
        let r = tree.query(&self.local(q)).nearest_n::<SquaredEuclidean<f32>>(k).within((radius * radius) as f32).execute();
        // The f32 radius test can admit a point a hair beyond the radius: re-check in f64.
        r.first().map(|n| self.hit(n.item, q)).filter(|n| n.dist_sq <= radius * radius)
    }

    /// Up to `k` nearest points to `q` within `radius` (metres), nearest first.
    pub fn knn_within(&self, q: &Point3<f64>, k: usize, radius: f64) -> Vec<Neighbour> {
        let (Some(tree), Some(k)) = (self.tree.as_ref(), NonZero::new(k)) else {
            return Vec::new();
        };
        let r2 = (radius * radius) as f32;
        tree.query(&self.local(q))
            .nearest_n::<SquaredEuclidean<f32>>(k)
            .within(r2)
            .execute()
            .into_iter()
            .map(|n| self.hit(n.item, q))
            .filter(|n| n.dist_sq <= radius * radius)
            .collect()
    }

    /// The `k` nearest points to `q`, nearest first.
    pub fn knn(&self, q: &Point3<f64>, k: usize) -> Vec<Neighbour> {
        self.knn_within(q, k, f64::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(points: &[Point3<f64>], q: &Point3<f64>) -> (usize, f64) {
        let mut best = (0, f64::INFINITY);
        for (i, p) in points.iter().enumerate() {
            let d = (p - q).norm_squared();
            if d < best.1 {
                best = (i, d);
            }
        }
        best
    }

    #[test]
    fn nearest_matches_brute_force() {
        let mut s = 12345u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<Point3<f64>> = (0..2000).map(|_| Point3::new(rnd() * 10.0, rnd() * 10.0, rnd())).collect();
        let tree = KdTree::new(&pts);
        for _ in 0..200 {
            let q = Point3::new(rnd() * 10.0, rnd() * 10.0, rnd());
            let n = tree.nearest(&q).unwrap();
            let (_, d) = brute(&pts, &q);
            assert!((n.dist_sq - d).abs() < 1e-12, "{} vs {d}", n.dist_sq);
            let w = tree.nearest_within(&q, 0.3);
            assert_eq!(w.map(|n| n.index), (d <= 0.09).then(|| n.index));
            let k = tree.knn_within(&q, 10, 1.0);
            assert!(k.len() <= 10 && k.iter().all(|n| n.dist_sq <= 1.0));
            assert!(k.windows(2).all(|w| w[0].dist_sq <= w[1].dist_sq));
        }
    }

    #[test]
    fn utm_sized_coordinates_keep_their_neighbours() {
        let base = Point3::new(373_000.0, 4_300_000.0, 50.0);
        let pts: Vec<Point3<f64>> = (0..1000).map(|i| base + nalgebra::Vector3::new((i % 40) as f64 * 0.01, (i / 40) as f64 * 0.01, 0.0)).collect();
        let tree = KdTree::new(&pts);
        for (i, p) in pts.iter().enumerate().step_by(37) {
            let n = tree.nearest(&(p + nalgebra::Vector3::new(0.001, 0.0, 0.0))).unwrap();
            assert_eq!(n.index, i);
            assert!((n.dist_sq.sqrt() - 0.001).abs() < 1e-5);
        }
    }

    #[test]
    fn identical_points_and_empty_tree_do_not_panic() {
        let pts = vec![Point3::new(1.0, 2.0, 3.0); 500];
        let tree = KdTree::new(&pts);
        assert_eq!(tree.knn(&Point3::origin(), 5).len(), 5);
        let empty = KdTree::new(&[]);
        assert!(empty.nearest(&Point3::origin()).is_none());
        assert!(empty.knn(&Point3::origin(), 3).is_empty());
    }
}
