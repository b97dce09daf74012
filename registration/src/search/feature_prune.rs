//! Exact k-nearest descriptors for large sets: the brute force of [`super::feature_knn`], computed
//! only for the (query block, reference leaf) pairs a lower bound cannot rule out.
//!
//! Why: at a fine voxel a TLS station gives ~75 k source and ~290 k target descriptors, and the
//! brute force's 1.4 TFLOP took 22 s on two cores, more than the rest of FPFH + RANSAC together.
//! FPFH histograms are non-negative and each of their three 11-bin blocks sums to the same total
//! (Open3D's normalisation), so they lie on a low-dimensional set: a few principal components carry
//! most of their spread, and nearby descriptors fall into the same small region of those.
//!
//! How: descriptors are rotated into the principal-component frame of both sets together. For an
//! orthonormal frame |a − b|² = Σ (zₐ − z_b)² over all 33 coordinates ≥ the sum over the leading
//! [`DIMS`] + (ρₐ − ρ_b)², ρ the norm of the remaining coordinates (the triangle inequality there).
//! Each set is split k-d-tree fashion (median of the widest of those [`DIMS`] + 1 coordinates) into
//! leaves, each with its box in them. A block of queries visits the reference leaves nearest first
//! by the box-to-box bound and stops at the first whose bound exceeds every query's bar (the k-th
//! distance so far); a leaf is computed — one small GEMM of the original descriptors, as the brute
//! force — only when some query's point-to-box bound is below its bar.
//!
//! Exact: the distances are the brute force's floats (the same 33-term FMA chain, whatever the
//! blocking), and the lists keep the k smallest (distance, index) pairs in lexicographic order,
//! which is what the brute force's index-order scan keeps, so the results are equal bit for bit
//! whatever order the leaves are visited in. The bounds are rounded (f32 coordinates, f32 sums), so a
//! leaf is ruled out only when its bound exceeds the bar by [`SLACK`] of the norms involved, far
//! more than either rounding.
//!
//! A k-d tree walk per query (kiddo) was 5–10× slower than the brute force on 5–50 k descriptors:
//! in 33 dimensions it visits most leaves, one point at a time. Here a leaf costs one GEMM for 64
//! queries at once and the bound prunes in the few dimensions where the descriptors spread.

use std::ops::Range;

use nalgebra::{DMatrix, DMatrixView, SymmetricEigen};
use rayon::prelude::*;

use super::feature_knn::{Lists, Nearest, squared_norms};
use crate::features::{FPFH_BINS, Fpfh};

/// Leading principal components the bounds use (plus the norm of the rest).
const DIMS: usize = 10;

/// Coordinates a bound is computed in: the leading components, then ρ.
const COORDS: usize = DIMS + 1;

/// Most references per leaf (leaves hold between half and all of it).
const LEAF: usize = 128;

/// Most queries per block.
const BLOCK: usize = 64;

/// Fewest columns of a product (nalgebra computes thinner ones without matrixmultiply).
const MIN_COLUMNS: usize = 6;

/// Most descriptors the principal components are fitted on (an even sample of both sets).
const PCA_SAMPLE: usize = 40_000;

/// Relative margin by which a bound must exceed a bar to rule a leaf out: distances are
/// |a|² + |b|² − 2 a·b in f32 (a 33-term chain, error ≲ 40 ε (|a|² + |b|²)), bounds are sums of
/// f32-rounded coordinates (error ≲ a few ε of the bound); 2·10⁻⁵ is ~170 ε.
const SLACK: f32 = 2e-5;

type Coords = [f32; COORDS];

/// Each query's `k` nearest references (as [`super::feature_knn`], bit for bit).
pub(super) fn feature_knn_pruned(queries: &[Fpfh], refs: &[Fpfh], k: usize) -> Vec<Nearest> {
    let frame = Frame::fit(queries, refs);
    search(&Indexed::new(queries, &frame, BLOCK), &Indexed::new(refs, &frame, LEAF), k)
}

/// [`feature_knn_pruned`] in both directions, sharing the frame.
pub(super) fn feature_knn_pruned_both(queries: &[Fpfh], refs: &[Fpfh], k: usize) -> (Vec<Nearest>, Vec<Nearest>) {
    let frame = Frame::fit(queries, refs);
    let (q_blocks, r_leaves) = rayon::join(|| Indexed::new(queries, &frame, BLOCK), || Indexed::new(refs, &frame, LEAF));
    let fwd = search(&q_blocks, &r_leaves, k);
    drop((q_blocks, r_leaves));
    let (r_blocks, q_leaves) = rayon::join(|| Indexed::new(refs, &frame, BLOCK), || Indexed::new(queries, &frame, LEAF));
    (fwd, search(&r_blocks, &q_leaves, k))
}

/// The principal-component frame: the mean and the axes, by decreasing variance.
struct Frame {
    mean: [f64; FPFH_BINS],
    /// Row r is axis r.
    axes: DMatrix<f64>,
}

impl Frame {
    fn fit(a: &[Fpfh], b: &[Fpfh]) -> Frame {
        let total = a.len() + b.len();
        let stride = total.div_ceil(PCA_SAMPLE).max(1);
        let sample: Vec<&Fpfh> = a.iter().chain(b).step_by(stride).collect();
        let mut mean = [0f64; FPFH_BINS];
        for f in &sample {
            for (m, &v) in mean.iter_mut().zip(f.iter()) {
                *m += f64::from(v);
            }
        }
        mean.iter_mut().for_each(|m| *m /= sample.len() as f64);
        let centred = DMatrix::from_fn(FPFH_BINS, sample.len(), |r, c| f64::from(sample[c][r]) - mean[r]);
        let eigen = SymmetricEigen::new(&centred * centred.transpose());
        let mut order: Vec<usize> = (0..FPFH_BINS).collect();
        order.sort_by(|&x, &y| eigen.eigenvalues[y].total_cmp(&eigen.eigenvalues[x]));
        let axes = DMatrix::from_fn(FPFH_BINS, FPFH_BINS, |r, c| eigen.eigenvectors[(c, order[r])]);
        Frame { mean, axes }
    }

    /// The bound coordinates of each descriptor.
    fn project(&self, f: &[Fpfh]) -> Vec<Coords> {
        const CHUNK: usize = 2048;
        let mut out = vec![[0f32; COORDS]; f.len()];
        out.par_chunks_mut(CHUNK).zip(f.par_chunks(CHUNK)).for_each(|(out, f)| {
            let centred = DMatrix::from_fn(FPFH_BINS, f.len(), |r, c| f64::from(f[c][r]) - self.mean[r]);
            let z = &self.axes * centred;
            for (c, o) in out.iter_mut().enumerate() {
                let col = z.column(c);
                for (o, &v) in o.iter_mut().zip(col.iter()) {
                    *o = v as f32;
                }
                o[DIMS] = col.rows(DIMS, FPFH_BINS - DIMS).norm() as f32;
            }
        });
        out
    }
}

/// An axis-aligned box in bound coordinates.
#[derive(Clone, Copy)]
struct Bounds {
    lo: Coords,
    hi: Coords,
}

impl Bounds {
    fn of<'a>(points: impl Iterator<Item = &'a Coords>) -> Bounds {
        let mut b = Bounds { lo: [f32::INFINITY; COORDS], hi: [f32::NEG_INFINITY; COORDS] };
        for p in points {
            for d in 0..COORDS {
                b.lo[d] = b.lo[d].min(p[d]);
                b.hi[d] = b.hi[d].max(p[d]);
            }
        }
        b
    }

    /// Squared distance from this box to `other` (0 when they overlap): a lower bound of the
    /// squared distance between any point of one and any point of the other.
    #[inline]
    fn gap2(&self, other: &Bounds) -> f32 {
        let mut s = 0.0;
        for d in 0..COORDS {
            let g = (other.lo[d] - self.hi[d]).max(self.lo[d] - other.hi[d]).max(0.0);
            s += g * g;
        }
        s
    }

    /// Squared distance from `p` to this box.
    #[inline]
    fn gap2_point(&self, p: &Coords) -> f32 {
        let mut s = 0.0;
        for d in 0..COORDS {
            let g = (self.lo[d] - p[d]).max(p[d] - self.hi[d]).max(0.0);
            s += g * g;
        }
        s
    }
}

/// One set of descriptors split into compact groups: the descriptors reordered group by group,
/// their original indices, squared norms and bound coordinates in that order, and each group's
/// range and box.
struct Indexed {
    descriptors: Vec<Fpfh>,
    index: Vec<u32>,
    norms: Vec<f32>,
    coords: Vec<Coords>,
    groups: Vec<Range<usize>>,
    bounds: Vec<Bounds>,
}

impl Indexed {
    fn new(f: &[Fpfh], frame: &Frame, group: usize) -> Indexed {
        let coords = frame.project(f);
        let mut index: Vec<u32> = (0..f.len() as u32).collect();
        let groups = split(&coords, &mut index, 0, group);
        let descriptors: Vec<Fpfh> = index.iter().map(|&i| f[i as usize]).collect();
        let coords: Vec<Coords> = index.iter().map(|&i| coords[i as usize]).collect();
        let bounds = groups.iter().map(|g| Bounds::of(coords[g.clone()].iter())).collect();
        Indexed { norms: squared_norms(&descriptors), descriptors, index, coords, groups, bounds }
    }
}

/// Reorders `index` (positions `offset..` of the whole order) into groups of at most `group`, each
/// one half of its parent split at the median of the parent's widest coordinate; returns the
/// groups' ranges in order.
fn split(coords: &[Coords], index: &mut [u32], offset: usize, group: usize) -> Vec<Range<usize>> {
    if index.len() <= group {
        return vec![offset..offset + index.len()];
    }
    let b = Bounds::of(index.iter().map(|&i| &coords[i as usize]));
    let widest = (0..COORDS).max_by(|&x, &y| (b.hi[x] - b.lo[x]).total_cmp(&(b.hi[y] - b.lo[y]))).unwrap_or(0);
    let mid = index.len() / 2;
    index.select_nth_unstable_by(mid, |&x, &y| coords[x as usize][widest].total_cmp(&coords[y as usize][widest]));
    let (left, right) = index.split_at_mut(mid);
    let (mut l, r) = match left.len() > 16_384 {
        true => rayon::join(|| split(coords, left, offset, group), || split(coords, right, offset + mid, group)),
        false => (split(coords, left, offset, group), split(coords, right, offset + mid, group)),
    };
    l.extend(r);
    l
}

/// Whether a bound rules out a bar: `bound` exceeds `bar` by more than the rounding of either
/// (`scale`: the largest |a|² + |b|² involved).
#[inline]
fn beyond(bound: f32, bar: f32, scale: f32) -> bool {
    bound * (1.0 - SLACK) - SLACK * scale > bar
}

/// Each query's `k` nearest references, by query block in parallel.
fn search(queries: &Indexed, refs: &Indexed, k: usize) -> Vec<Nearest> {
    let n = queries.index.len();
    let mut out = vec![Vec::new(); n];
    if n == 0 || refs.index.is_empty() || k == 0 {
        return out;
    }
    let max_norm = |f: &Indexed| f.norms.iter().fold(0f32, |a, &b| a.max(b));
    let scale = max_norm(queries) + max_norm(refs);
    let blocks: Vec<(usize, Lists)> = queries
        .groups
        .par_iter()
        .enumerate()
        .map(|(b, block)| {
            let len = block.len();
            let q = DMatrixView::from_slice(queries.descriptors[block.clone()].as_flattened(), FPFH_BINS, len);
            let (qn, qc) = (&queries.norms[block.clone()], &queries.coords[block.clone()]);
            let qb = &queries.bounds[b];
            let mut order: Vec<(f32, u32)> = refs.bounds.iter().enumerate().map(|(l, rb)| (qb.gap2(rb), l as u32)).collect();
            order.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
            let mut lists = Lists::new(len, k);
            let mut open: Vec<usize> = Vec::with_capacity(len);
            let mut gathered: Vec<Fpfh> = Vec::with_capacity(len);
            let mut dots = DMatrix::<f32>::zeros(LEAF, BLOCK);
            for &(bound, l) in &order {
                let worst = lists.bar.iter().fold(0f32, |a, &b| a.max(b));
                if beyond(bound, worst, scale) {
                    break;
                }
                let (leaf, lb) = (refs.groups[l as usize].clone(), &refs.bounds[l as usize]);
                open.clear();
                open.extend((0..len).filter(|&c| !beyond(lb.gap2_point(&qc[c]), lists.bar[c], scale)));
                if open.is_empty() {
                    continue;
                }
                // Only the queries the leaf can still improve enter the product: late in a block's
                // walk most leaves are open to one or two queries, whose nearest lie far out. Fewer
                // than MIN_COLUMNS are padded with copies, as below it nalgebra leaves
                // matrixmultiply for a loop that rounds differently.
                let cols = match open.len() == len {
                    true => q,
                    false => {
                        gathered.clear();
                        gathered.extend(open.iter().map(|&c| queries.descriptors[block.start + c]));
                        while gathered.len() < MIN_COLUMNS {
                            gathered.push(gathered[0]);
                        }
                        DMatrixView::from_slice(gathered.as_flattened(), FPFH_BINS, gathered.len())
                    }
                };
                let width = leaf.len();
                let r = DMatrixView::from_slice_with_strides(refs.descriptors[leaf.clone()].as_flattened(), width, FPFH_BINS, FPFH_BINS, 1);
                dots.view_mut((0, 0), (width, cols.ncols())).gemm(1.0, &r, &cols, 0.0);
                let (rn, ri) = (&refs.norms[leaf.clone()], &refs.index[leaf.clone()]);
                for (g, &c) in open.iter().enumerate() {
                    let col = &dots.as_slice()[g * LEAF..g * LEAF + width];
                    for x in 0..width {
                        let d = (qn[c] + rn[x] - 2.0 * col[x]).max(0.0);
                        if d <= lists.bar[c] {
                            lists.offer_any_order(c, ri[x], d);
                        }
                    }
                }
            }
            (b, lists)
        })
        .collect();
    for (b, lists) in blocks {
        let block = queries.groups[b].clone();
        for (&i, nearest) in queries.index[block].iter().zip(lists.into_nearest()) {
            out[i as usize] = nearest;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::search::feature_knn::brute_force_knn;

    /// FPFH-like descriptors: three 11-bin blocks, each summing to 200, drawn around a few
    /// prototypes so that neighbourhoods are tight as they are in real clouds.
    fn descriptors(seed: u64, n: usize) -> Vec<Fpfh> {
        let mut s = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let mut next = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 33) as f32 / (1u64 << 31) as f32
        };
        let prototypes: Vec<[f32; FPFH_BINS]> = (0..12).map(|_| std::array::from_fn(|_| next().powi(3))).collect();
        (0..n)
            .map(|_| {
                let p = &prototypes[(next() * 12.0) as usize % 12];
                let mut f: Fpfh = std::array::from_fn(|b| (p[b] + 0.3 * next() * next()).max(0.0));
                for block in f.chunks_mut(11) {
                    let sum: f32 = block.iter().sum();
                    block.iter_mut().for_each(|v| *v *= 200.0 / sum);
                }
                f
            })
            .collect()
    }

    #[test]
    fn equals_the_brute_force_bit_for_bit() {
        let (q, r) = (descriptors(1, 3000), descriptors(2, 7000));
        for k in [1, 8] {
            assert_eq!(feature_knn_pruned(&q, &r, k), brute_force_knn(&q, &r, k), "k = {k}");
            let (fwd, bwd) = feature_knn_pruned_both(&q, &r, k);
            assert_eq!(fwd, brute_force_knn(&q, &r, k), "k = {k}");
            assert_eq!(bwd, brute_force_knn(&r, &q, k), "k = {k}");
        }
    }

    #[test]
    fn ties_go_to_the_lower_index_as_in_the_brute_force() {
        // Every descriptor four times over, in scattered positions, and a block of all-zero
        // descriptors (points without neighbours), so that many distances tie exactly.
        let base = descriptors(3, 900);
        let mut q: Vec<Fpfh> = (0..3600).map(|i| base[(i * 7) % 900]).collect();
        q.extend(std::iter::repeat_n([0f32; FPFH_BINS], 200));
        let r: Vec<Fpfh> = q.iter().rev().copied().collect();
        for k in [1, 5] {
            let got = feature_knn_pruned(&q, &r, k);
            assert_eq!(got, brute_force_knn(&q, &r, k), "k = {k}");
            assert!(got.iter().all(|l| l.len() == k));
        }
    }
}
