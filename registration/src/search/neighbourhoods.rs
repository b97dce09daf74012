//! The nearest points within a radius of every point of a cloud, searched once for several stages.
//!
//! Normals (≤ 30 neighbours within 2 voxels) and FPFH (≤ 100 within 5 voxels) each searched the
//! downsampled cloud per point. One search at the larger of both radii and neighbour counts serves
//! both, exactly: the `k` nearest within `r` of a point are the first `k` of its `K` nearest within
//! `R` that lie within `r`, whenever k ≤ K and r ≤ R. Either the list holds fewer than K, so it
//! holds every point within R, or its farthest entry lies beyond r and so every point within r is
//! in it, or all K lie within r and so do the nearest k. ([`Neighbourhoods::nearest`] picks them.)
//!
//! The search itself runs on a [`ColumnGrid`], in parallel over blocks of points, each block's
//! lists written into one flat array (no allocation per point). Lists are sets, not rankings: no
//! consumer depends on the order (PCA and histograms sum over them), and sorting them cost as much
//! as finding them. Which K are kept when more lie within R is decided by (distance, index), so
//! the lists do not depend on the thread count. Copies of a point are all kept: Open3D counts them
//! as neighbours, and so do normals and FPFH.

use nalgebra::Point3;
use rayon::prelude::*;

use super::{ColumnGrid, KdTree, Neighbour};
use crate::error::Result;

/// Points per parallel block of queries.
const BLOCK: usize = 256;

/// Each point's nearest points within a radius, the point itself included, in no particular order
/// (see the module docs).
pub struct Neighbourhoods {
    radius: f64,
    max_nn: usize,
    /// Point i's list is `items[starts[i]..starts[i + 1]]`.
    starts: Vec<usize>,
    items: Vec<Neighbour>,
}

impl Neighbourhoods {
    /// The `max_nn` nearest points within `radius` (inclusive) of every point of `points`, through a
    /// column grid built for the purpose.
    ///
    /// Errors on a radius that is not a positive finite number and on clouds of 2³² points or more.
    pub fn new(points: &[Point3<f64>], radius: f64, max_nn: usize) -> Result<Self> {
        let grid = ColumnGrid::new(points, radius)?;
        let blocks: Vec<(Vec<usize>, Vec<Neighbour>)> = points
            .par_chunks(BLOCK)
            .map(|block| {
                let (mut counts, mut items, mut found) = (Vec::with_capacity(block.len()), Vec::new(), Vec::new());
                for q in block {
                    found.clear();
                    grid.within(q, radius, &mut found);
                    keep_nearest(&mut found, max_nn);
                    counts.push(found.len());
                    items.extend_from_slice(&found);
                }
                (counts, items)
            })
            .collect();
        Ok(Self::from_blocks(radius, max_nn, blocks))
    }

    /// The same lists, searched through a k-d tree built over `points` (which stores the points in
    /// `f32`: distances at the radius may rank differently from [`Neighbourhoods::new`]'s by float
    /// rounding). Any radius is searched as given (a NaN one finds nothing).
    pub fn from_tree(points: &[Point3<f64>], tree: &KdTree, radius: f64, max_nn: usize) -> Self {
        let blocks: Vec<(Vec<usize>, Vec<Neighbour>)> = points
            .par_chunks(BLOCK)
            .map(|block| {
                let (mut counts, mut items) = (Vec::with_capacity(block.len()), Vec::new());
                for q in block {
                    let mut found = tree.knn_within(q, max_nn, radius);
                    keep_nearest(&mut found, max_nn);
                    counts.push(found.len());
                    items.extend_from_slice(&found);
                }
                (counts, items)
            })
            .collect();
        Self::from_blocks(radius, max_nn, blocks)
    }

    fn from_blocks(radius: f64, max_nn: usize, blocks: Vec<(Vec<usize>, Vec<Neighbour>)>) -> Self {
        let n: usize = blocks.iter().map(|b| b.0.len()).sum();
        let mut starts = Vec::with_capacity(n + 1);
        let mut items = Vec::with_capacity(blocks.iter().map(|b| b.1.len()).sum());
        starts.push(0);
        for (counts, block_items) in blocks {
            for c in counts {
                starts.push(starts[starts.len() - 1] + c);
            }
            items.extend_from_slice(&block_items);
        }
        Neighbourhoods { radius, max_nn, starts, items }
    }

    /// Radius searched, metres.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Most neighbours kept per point.
    pub fn max_nn(&self) -> usize {
        self.max_nn
    }

    /// Number of points (lists).
    pub fn len(&self) -> usize {
        self.starts.len() - 1
    }

    /// True when there is no point.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True when [`Neighbourhoods::nearest`] answers exactly for `k` neighbours within `radius`.
    pub fn covers(&self, radius: f64, k: usize) -> bool {
        radius <= self.radius && k <= self.max_nn
    }

    /// Point `i`'s whole list.
    #[inline]
    pub fn of(&self, i: usize) -> &[Neighbour] {
        &self.items[self.starts[i]..self.starts[i + 1]]
    }

    /// The `k` nearest points within `radius` of point `i` (ties by index), in no particular
    /// order: what a search for them would find when [`Neighbourhoods::covers`]`(radius, k)`, a
    /// subset otherwise. The whole list when it qualifies, else picked into `scratch`.
    #[inline]
    pub fn nearest<'a>(&'a self, i: usize, k: usize, radius: f64, scratch: &'a mut Vec<Neighbour>) -> &'a [Neighbour] {
        let list = self.of(i);
        if list.len() <= k && radius >= self.radius {
            return list;
        }
        scratch.clear();
        scratch.extend(list.iter().filter(|n| n.dist_sq <= radius * radius));
        keep_nearest(scratch, k);
        scratch
    }
}

/// Keeps the `k` nearest of `found` by (distance, index), in no particular order.
fn keep_nearest(found: &mut Vec<Neighbour>, k: usize) {
    if found.len() <= k {
        return;
    }
    if k == 0 {
        found.clear();
        return;
    }
    found.select_nth_unstable_by(k - 1, |a, b| a.dist_sq.total_cmp(&b.dist_sq).then(a.index.cmp(&b.index)));
    found.truncate(k);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize, seed: u64) -> Vec<Point3<f64>> {
        let mut rnd = crate::search::test_clouds::uniform(seed);
        (0..n).map(|i| Point3::new(rnd() * 2.0, rnd() * 2.0, if i % 2 == 0 { 0.05 * rnd() } else { rnd() })).collect()
    }

    fn sorted(list: &[Neighbour]) -> Vec<(f64, usize)> {
        let mut v: Vec<(f64, usize)> = list.iter().map(|n| (n.dist_sq, n.index)).collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        v
    }

    #[test]
    fn lists_are_the_nearest_within_the_radius() {
        let pts = cloud(4000, 5);
        let nb = Neighbourhoods::new(&pts, 0.12, 20).unwrap();
        assert_eq!(nb.len(), pts.len());
        let mut capped = 0;
        for (i, p) in pts.iter().enumerate().step_by(7) {
            let mut all: Vec<(f64, usize)> =
                pts.iter().enumerate().map(|(j, o)| ((o - p).norm_squared(), j)).filter(|&(d, _)| d <= 0.12 * 0.12).collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            all.truncate(20);
            capped += usize::from(all.len() == 20);
            assert_eq!(sorted(nb.of(i)), all);
        }
        assert!(capped > 50, "the cap was exercised only {capped} times");
    }

    #[test]
    fn a_subset_equals_a_search_with_smaller_parameters() {
        let pts = cloud(3000, 9);
        let big = Neighbourhoods::new(&pts, 0.2, 60).unwrap();
        let mut scratch = Vec::new();
        for (r, k) in [(0.2, 60), (0.08, 60), (0.2, 10), (0.05, 5)] {
            let small = Neighbourhoods::new(&pts, r, k).unwrap();
            assert!(big.covers(r, k));
            for i in 0..pts.len() {
                assert_eq!(sorted(big.nearest(i, k, r, &mut scratch)), sorted(small.of(i)), "r {r} k {k} point {i}");
            }
        }
        assert!(!big.covers(0.3, 10) && !big.covers(0.1, 61));
    }

    #[test]
    fn the_tree_search_finds_the_same_neighbours() {
        let pts = cloud(2000, 13);
        let tree = KdTree::new(&pts);
        let a = Neighbourhoods::new(&pts, 0.15, 30).unwrap();
        let b = Neighbourhoods::from_tree(&pts, &tree, 0.15, 30);
        for i in 0..pts.len() {
            assert_eq!(sorted(a.of(i)), sorted(b.of(i)), "point {i}");
        }
    }

    #[test]
    fn copies_count_and_bad_parameters_are_errors() {
        let pts = vec![Point3::new(1.0, 1.0, 1.0); 5];
        let nb = Neighbourhoods::new(&pts, 0.5, 3).unwrap();
        assert!((0..5).all(|i| nb.of(i).len() == 3 && nb.of(i).iter().all(|n| n.dist_sq == 0.0)));
        assert_eq!(sorted(nb.of(4)).iter().map(|n| n.1).collect::<Vec<_>>(), vec![0, 1, 2]);
        assert!(Neighbourhoods::new(&pts, 0.5, 0).unwrap().of(0).is_empty());
        assert!(Neighbourhoods::new(&pts, -1.0, 3).is_err());
        assert!(Neighbourhoods::new(&pts, f64::INFINITY, 3).is_err());
        assert!(Neighbourhoods::from_tree(&pts, &KdTree::new(&pts), f64::NAN, 3).of(0).is_empty());
        assert!(Neighbourhoods::new(&[], 1.0, 3).unwrap().is_empty());
    }
}
