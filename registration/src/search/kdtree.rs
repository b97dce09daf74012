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
/// queries return nothing.
pub struct KdTree {
    tree: Option<ImmutableKdTree<f64, 3>>,
    len: usize,
}

impl KdTree {
    /// Builds a tree over `points`; neighbour indices refer to this slice.
    pub fn new(points: &[Point3<f64>]) -> Self {
        if points.is_empty() {
            return KdTree { tree: None, len: 0 };
        }
        let entries: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&entries).ok();
        KdTree { tree, len: points.len() }
    }

    /// Number of points in the tree.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The nearest point to `q`, if the tree is not empty.
    #[inline]
    pub fn nearest(&self, q: &Point3<f64>) -> Option<Neighbour> {
        let tree = self.tree.as_ref()?;
        let r = tree.query(&[q.x, q.y, q.z]).nearest_one::<SquaredEuclidean<f64>>().execute();
        Some(Neighbour { index: r.item as usize, dist_sq: r.distance })
    }

    /// The nearest point to `q` if one lies within `radius` (metres). Faster than [`KdTree::nearest`]
    /// when most queries have a near neighbour: the search prunes everything beyond the radius.
    #[inline]
    pub fn nearest_within(&self, q: &Point3<f64>, radius: f64) -> Option<Neighbour> {
        let tree = self.tree.as_ref()?;
        let k = NonZero::new(1usize)?;
        let r = tree.query(&[q.x, q.y, q.z]).nearest_n::<SquaredEuclidean<f64>>(k).within(radius * radius).execute();
        r.first().map(|n| Neighbour { index: n.item as usize, dist_sq: n.distance })
    }

    /// Up to `k` nearest points to `q` within `radius` (metres), nearest first.
    pub fn knn_within(&self, q: &Point3<f64>, k: usize, radius: f64) -> Vec<Neighbour> {
        let (Some(tree), Some(k)) = (self.tree.as_ref(), NonZero::new(k)) else {
            return Vec::new();
        };
        let r2 = radius * radius;
        tree.query(&[q.x, q.y, q.z])
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .within(r2)
            .execute()
            .into_iter()
            .map(|n| Neighbour { index: n.item as usize, dist_sq: n.distance })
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
            assert!((n.dist_sq - d).abs() < 1e-12);
            let w = tree.nearest_within(&q, 0.3);
            assert_eq!(w.map(|n| n.index), (d <= 0.09).then(|| n.index));
            let k = tree.knn_within(&q, 10, 1.0);
            assert!(k.len() <= 10 && k.iter().all(|n| n.dist_sq <= 1.0));
            assert!(k.windows(2).all(|w| w[0].dist_sq <= w[1].dist_sq));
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
