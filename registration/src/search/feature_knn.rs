//! Exact k-nearest descriptors by tiled brute force, in both directions from one pass.
//!
//! k-d trees lose their edge in 33 dimensions (a kiddo tree was 5–10× slower than this on our
//! pairs). Squared distances are |a|² + |b|² − 2 a·b, and the a·b of a tile of reference
//! descriptors against a block of queries is one single-precision matrix product (nalgebra →
//! matrixmultiply's SIMD GEMM), so the cost is a few GFLOP even at 50 000 × 50 000 descriptors.
//!
//! Mutual matching needs each query's nearest references **and** each reference's nearest queries.
//! Both come from the same distances: one pass keeps a top-k list per row and per column, which
//! halves the GEMM work of two one-sided searches (the gated matcher ran two). The work is split by
//! **reference tiles**, one parallel job each, that walk every query block by block: a job owns its
//! columns, so their lists see all queries in order and settle after a few dozen (a list split by
//! query block instead is re-filled in every block: ~10× the insertions), and a tile's distances
//! (≤ 1 300 × 64 floats) stay in the core's L2 cache instead of streaming a 256 × M block through
//! memory. Rows get one list per tile, merged in tile order afterwards.
//!
//! Results are exact and do not depend on the tiling or the thread count: each list holds the k
//! smallest (distance, index) pairs, ties to the lower index, as a scan in index order keeps them;
//! merging tiles in index order keeps the same. Every a·b is the same 33-term FMA chain in either
//! direction and |a|² + |b|² commutes, so a row's distance to a column and the column's to the row
//! are the same float.
//!
//! Large sets (a TLS station at a fine voxel: 75 k × 290 k descriptors) go to
//! [`super::feature_prune`] instead, which computes the same distances only where a lower bound in
//! a principal-component frame cannot rule them out, and returns the same lists. The rule is by
//! the number of pairs, [`PRUNE_MIN_PAIRS`]: below it the brute force's few large GEMMs beat the
//! pruned search's many small ones plus its frame and partitions (measured sizes there).

use nalgebra::{DMatrix, DMatrixView};
use rayon::prelude::*;

use super::feature_prune::{feature_knn_pruned, feature_knn_pruned_both};
use crate::features::{Fpfh, FPFH_BINS};

/// Queries per matrix product.
const QUERY_BLOCK: usize = 64;

/// Distances computed and tested against the lists' bars together (one AVX register of floats).
const LANES: usize = 8;

/// Fewest references a tile gets: below it the GEMM's packing and the rows' per-tile lists cost
/// more than the parallelism saves.
const MIN_TILE: usize = 256;

/// Nearest neighbours with their squared distances, nearest first.
pub type Nearest = Vec<(usize, f32)>;

/// Fewest query × reference pairs for which [`super::feature_prune`]'s pruned search replaces the
/// brute force (both are exact and give the same lists). Wall seconds of one-pass mutual matching
/// (`examples/bench_match`, ungated, median of 5, idle two-core machine), brute force → pruned:
///
/// | pair, voxel | pairs | brute force | pruned |
/// |---|---|---|---|
/// | KITTI 0.5 m / 0.2 m | 7.3·10⁶ / 6.5·10⁷ | 0.009 / 0.066 | 0.021 / 0.070 |
/// | 3DMatch 5 cm | 1.9·10⁷ | 0.023 | 0.025 |
/// | synthetic TLS station 0.7 m | 4.4·10⁸ | 0.42 | 0.44 |
/// | SERC 0.5 / 0.3 / 0.2 m | 1.6·10⁸ / 4.9·10⁸ / 9.8·10⁸ | 0.17 / 0.47 / 0.71 | 0.27 / 0.70 / 1.46 |
/// | synthetic TLS station 0.5 m | 1.2·10⁹ | 2.36 | 0.78 |
/// | SERC 0.1 m | 1.8·10⁹ | 3.08 | 1.52 |
/// | synthetic TLS station 0.1 m | 2.2·10¹⁰ | 150 CPU s (loaded) | 10.3 |
///
/// How well the bounds prune depends on how the descriptors spread, not on the count alone (SERC
/// at 0.2 m prunes badly), but every set of 10⁹ pairs or fewer measured is as fast or faster by
/// brute force, and every larger one 2–3× faster pruned; 2³⁰ lies between.
const PRUNE_MIN_PAIRS: usize = 1 << 30;

/// Whether the pruned search is used for `n` queries and `m` references.
fn pruned(n: usize, m: usize) -> bool {
    n.saturating_mul(m) >= PRUNE_MIN_PAIRS
}

/// For each descriptor in `queries`, the indices and squared distances of its `k` nearest in
/// `refs`, nearest first (fewer when `refs` has fewer than `k`).
pub fn feature_knn(queries: &[Fpfh], refs: &[Fpfh], k: usize) -> Vec<Nearest> {
    if pruned(queries.len(), refs.len()) {
        return feature_knn_pruned(queries, refs, k);
    }
    brute_force_knn(queries, refs, k)
}

/// [`feature_knn`] in both directions from one pass: each query's `k` nearest references and each
/// reference's `k` nearest queries, as `feature_knn(queries, refs, k)` and
/// `feature_knn(refs, queries, k)` give them.
pub fn feature_knn_both(queries: &[Fpfh], refs: &[Fpfh], k: usize) -> (Vec<Nearest>, Vec<Nearest>) {
    if pruned(queries.len(), refs.len()) {
        return feature_knn_pruned_both(queries, refs, k);
    }
    scan(queries, refs, k, true)
}

/// Nearest descriptor in both directions: for each query its nearest reference, and for each
/// reference its nearest query (what the ungated mutual filter needs).
pub fn feature_nn_both(queries: &[Fpfh], refs: &[Fpfh]) -> (Vec<Option<usize>>, Vec<Option<usize>>) {
    let first = |lists: Vec<Nearest>| lists.into_iter().map(|l| l.first().map(|n| n.0)).collect();
    let (fwd, bwd) = feature_knn_both(queries, refs, 1);
    (first(fwd), first(bwd))
}

/// [`feature_knn`] by the brute force, whatever the sizes.
pub(super) fn brute_force_knn(queries: &[Fpfh], refs: &[Fpfh], k: usize) -> Vec<Nearest> {
    scan(queries, refs, k, false).0
}

/// Top-k lists of many items in flat arrays: per item its length, its entries (distance, index)
/// nearest first, and the distance a newcomer must beat (infinite until the list is full).
pub(super) struct Lists {
    k: usize,
    len: Vec<u32>,
    entries: Vec<(f32, u32)>,
    pub(super) bar: Vec<f32>,
}

impl Lists {
    pub(super) fn new(items: usize, k: usize) -> Self {
        Lists { k, len: vec![0; items], entries: vec![(f32::INFINITY, 0); items * k], bar: vec![f32::INFINITY; items] }
    }

    /// Offers `index` at distance `d` to item `at`'s list; kept when `d` is below the bar, after
    /// every entry at the same distance (`index` must be higher than theirs).
    #[inline]
    fn offer(&mut self, at: usize, index: u32, d: f32) {
        if d < self.bar[at] {
            self.insert(at, index, d);
        }
    }

    /// Offers `index` at distance `d` to item `at`'s list in any index order: kept when (d, index)
    /// comes before the list's last entry, ties to the lower index, so that offers in any order
    /// leave the list an index-order scan would.
    #[inline]
    pub(super) fn offer_any_order(&mut self, at: usize, index: u32, d: f32) {
        let bar = self.bar[at];
        if d < bar || (d == bar && index < self.entries[at * self.k + self.k - 1].1) {
            self.insert(at, index, d);
        }
    }

    /// Inserts unconditionally (the caller tested the bar); returns the new bar.
    #[inline(never)]
    fn insert(&mut self, at: usize, index: u32, d: f32) -> f32 {
        let k = self.k;
        let n = self.len[at] as usize;
        let list = &mut self.entries[at * k..(at + 1) * k];
        // Entries after (d, index) move up one (a full list drops its last); a short list's
        // insertion sort beats a binary search and a memmove call. In index order the tie test
        // never fires (every earlier entry has a lower index).
        let mut pos = n.min(k - 1);
        while pos > 0 && (list[pos - 1].0 > d || (list[pos - 1].0 == d && list[pos - 1].1 > index)) {
            list[pos] = list[pos - 1];
            pos -= 1;
        }
        list[pos] = (d, index);
        let kept = (n + 1).min(k);
        self.len[at] = kept as u32;
        if kept == k {
            self.bar[at] = list[k - 1].0;
        }
        self.bar[at]
    }

    fn list(&self, at: usize) -> &[(f32, u32)] {
        &self.entries[at * self.k..at * self.k + self.len[at] as usize]
    }

    pub(super) fn into_nearest(self) -> impl Iterator<Item = Nearest> {
        (0..self.len.len()).map(move |i| self.list(i).iter().map(|&(d, j)| (j as usize, d)).collect())
    }
}

pub(super) fn squared_norms(f: &[Fpfh]) -> Vec<f32> {
    f.iter().map(|f| f.iter().map(|v| v * v).sum()).collect()
}

/// Offers query `i` (squared norm `an`) at its distances to the references `j0..` (their dot
/// products `dots` and squared norms `rn`) to its row list and, with `COLUMNS`, to their column
/// lists (indexed from `j0`). Distances go in lanes tested against the bars as they stood before
/// the lane (a vector compare); only the distances that beat their bar are offered (the bars only
/// fall, so one that did not beat it then cannot later), the row's in order, re-tested against its
/// bar as each insertion lowers it; each column's bar is its own and is tested once.
#[inline]
fn scan_row<const COLUMNS: bool>(an: f32, i: usize, dots: &[f32], rn: &[f32], j0: usize, rows: &mut Lists, cols: &mut Lists) {
    let distance = |dot: f32, bn: f32| (an + bn - 2.0 * dot).max(0.0);
    let mut row_bar = rows.bar[i];
    let (lanes, tail) = dots.as_chunks::<LANES>();
    let (norms, _) = rn.as_chunks::<LANES>();
    for (l, (dots, norms)) in lanes.iter().zip(norms).enumerate() {
        let j = l * LANES;
        let mut d = [0f32; LANES];
        for x in 0..LANES {
            d[x] = distance(dots[x], norms[x]);
        }
        let mut to_row = 0u32;
        for (x, &d) in d.iter().enumerate() {
            to_row |= u32::from(d < row_bar) << x;
        }
        let mut to_col = 0u32;
        if COLUMNS {
            for (x, (&d, &bar)) in d.iter().zip(&cols.bar[j..j + LANES]).enumerate() {
                to_col |= u32::from(d < bar) << x;
            }
        }
        // In lane order for the row, whose bar falls as it takes some.
        while to_row != 0 {
            let x = to_row.trailing_zeros() as usize;
            if d[x] < row_bar {
                row_bar = rows.insert(i, (j0 + j + x) as u32, d[x]);
            }
            to_row &= to_row - 1;
        }
        while to_col != 0 {
            let x = to_col.trailing_zeros() as usize;
            cols.insert(j + x, i as u32, d[x]);
            to_col &= to_col - 1;
        }
    }
    let start = lanes.len() * LANES;
    for (x, &dot) in tail.iter().enumerate() {
        let (j, d) = (start + x, distance(dot, rn[start + x]));
        rows.offer(i, (j0 + j) as u32, d);
        if COLUMNS {
            cols.offer(j, i as u32, d);
        }
    }
}

/// The rows' lists (each query's nearest references) and, when `columns`, the columns' (each
/// reference's nearest queries; empty otherwise).
fn scan(queries: &[Fpfh], refs: &[Fpfh], k: usize, columns: bool) -> (Vec<Nearest>, Vec<Nearest>) {
    let (n, m) = (queries.len(), refs.len());
    if n == 0 || m == 0 || k == 0 {
        return (vec![Vec::new(); n], vec![Vec::new(); if columns { m } else { 0 }]);
    }
    let (qn, rn) = (squared_norms(queries), squared_norms(refs));
    // Column i of this 33 × n view is query i, as the descriptors lie in memory.
    let q = DMatrixView::from_slice(queries.as_flattened(), FPFH_BINS, n);
    let tiles = (2 * rayon::current_num_threads()).clamp(1, m.div_ceil(MIN_TILE));
    let tile = m.div_ceil(tiles);
    let parts: Vec<(Lists, Lists)> = (0..m.div_ceil(tile))
        .into_par_iter()
        .map(|t| {
            let (j0, j1) = (t * tile, ((t + 1) * tile).min(m));
            let width = j1 - j0;
            // Row j of this width × 33 view is reference j0 + j.
            let r = DMatrixView::from_slice_with_strides(refs[j0..j1].as_flattened(), width, FPFH_BINS, FPFH_BINS, 1);
            let rn = &rn[j0..j1];
            let mut dots = DMatrix::<f32>::zeros(width, QUERY_BLOCK);
            let mut rows = Lists::new(n, k);
            let mut cols = Lists::new(if columns { width } else { 0 }, k);
            for i0 in (0..n).step_by(QUERY_BLOCK) {
                let block = QUERY_BLOCK.min(n - i0);
                dots.columns_mut(0, block).gemm(1.0, &r, &q.columns(i0, block), 0.0);
                for (c, i) in (i0..i0 + block).enumerate() {
                    let col = &dots.as_slice()[c * width..(c + 1) * width];
                    match columns {
                        true => scan_row::<true>(qn[i], i, col, rn, j0, &mut rows, &mut cols),
                        false => scan_row::<false>(qn[i], i, col, rn, j0, &mut rows, &mut cols),
                    }
                }
            }
            (rows, cols)
        })
        .collect();
    // Rows: the tiles' lists merged in tile order (ascending reference index); columns: the tiles'
    // own, in tile order.
    let mut rows = Lists::new(n, k);
    for (part, _) in &parts {
        for i in 0..n {
            for &(d, j) in part.list(i) {
                rows.offer(i, j, d);
            }
        }
    }
    let fwd = rows.into_nearest().collect();
    let bwd = match columns {
        true => parts.into_iter().flat_map(|(_, cols)| cols.into_nearest()).collect(),
        false => Vec::new(),
    };
    (fwd, bwd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_naive_search() {
        let mk = |seed: u32, n: usize| -> Vec<Fpfh> {
            (0..n).map(|i| {
                let mut f = [0f32; FPFH_BINS];
                for (b, v) in f.iter_mut().enumerate() {
                    *v = (((i as u32).wrapping_mul(2654435761) ^ (b as u32).wrapping_mul(40503) ^ seed) % 1000) as f32 / 10.0;
                }
                f
            }).collect()
        };
        let (q, r) = (mk(1, 300), mk(7, 500));
        let got = feature_knn(&q, &r, 3);
        let (fwd, bwd) = feature_nn_both(&q, &r);
        let back = feature_knn(&r, &q, 1);
        for (i, g) in got.iter().enumerate() {
            assert_eq!(fwd[i], Some(g[0].0));
        }
        for (j, b) in back.iter().enumerate() {
            assert_eq!(bwd[j], Some(b[0].0));
        }
        for (i, qi) in q.iter().enumerate() {
            let mut all: Vec<(usize, f32)> = r.iter().enumerate().map(|(j, rj)| (j, qi.iter().zip(rj).map(|(a, b)| (a - b) * (a - b)).sum())).collect();
            all.sort_by(|a, b| a.1.total_cmp(&b.1));
            assert_eq!(got[i][0].0, all[0].0);
            assert!((got[i][2].1 - all[2].1).abs() <= 1e-2 * all[2].1.max(1.0));
        }
    }

    #[test]
    fn both_directions_equal_two_one_sided_searches_with_ties_to_the_lower_index() {
        // Every descriptor three times over and few distinct values, so that many distances tie;
        // enough references and queries for several tiles either way.
        let mk = |seed: u32, n: usize| -> Vec<Fpfh> {
            (0..n)
                .map(|i| {
                    let mut f = [0f32; FPFH_BINS];
                    for (b, v) in f.iter_mut().enumerate() {
                        *v = ((((i / 3) as u32).wrapping_mul(2654435761) ^ (b as u32).wrapping_mul(40503) ^ seed) % 7) as f32;
                    }
                    f
                })
                .collect()
        };
        let (q, r) = (mk(1, 700), mk(7, 1900));
        for k in [1, 5, 40] {
            let (fwd, bwd) = feature_knn_both(&q, &r, k);
            assert_eq!(fwd, feature_knn(&q, &r, k), "k = {k}");
            assert_eq!(bwd, feature_knn(&r, &q, k), "k = {k}");
            for lists in [&fwd, &bwd] {
                for l in lists.iter() {
                    assert_eq!(l.len(), k);
                    assert!(l.windows(2).all(|w| w[0].1 < w[1].1 || (w[0].1 == w[1].1 && w[0].0 < w[1].0)), "{l:?}");
                }
            }
        }
        // A query's copies are at distance 0 from each other: the first copy comes first.
        let (fwd, _) = feature_knn_both(&q, &q, 3);
        assert_eq!(fwd[4].iter().map(|n| n.0).collect::<Vec<_>>(), vec![3, 4, 5]);
    }
}
