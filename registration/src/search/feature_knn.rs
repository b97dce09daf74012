//! Exact k-nearest descriptors by blocked brute force.
//!
//! k-d trees lose their edge in 33 dimensions (a kiddo tree was 5–10× slower than this on our
//! pairs). Squared distances are |a|² + |b|² − 2 a·b, and the a·b of a block of 256 queries against
//! every reference descriptor is one single-precision matrix product (nalgebra → matrixmultiply's
//! SIMD GEMM), so the cost is a few GFLOP even at 50 000 × 50 000 descriptors. Blocks run in
//! parallel; memory is 256 × N floats per thread.

use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::features::{Fpfh, FPFH_BINS};

const BLOCK: usize = 256;

/// For each descriptor in `queries`, the indices and squared distances of its `k` nearest in
/// `refs`, nearest first (fewer when `refs` has fewer than `k`).
pub fn feature_knn(queries: &[Fpfh], refs: &[Fpfh], k: usize) -> Vec<Vec<(usize, f32)>> {
    if queries.is_empty() || refs.is_empty() || k == 0 {
        return vec![Vec::new(); queries.len()];
    }
    let m = refs.len();
    // B as an M × 33 matrix (row j is refs[j]); B·Aᵀ gives, per query, a contiguous column.
    let b = DMatrix::<f32>::from_fn(m, FPFH_BINS, |r, c| refs[r][c]);
    let bn: Vec<f32> = refs.iter().map(|f| f.iter().map(|v| v * v).sum()).collect();
    let (bn, b) = (&bn, &b);
    queries
        .par_chunks(BLOCK)
        .flat_map_iter(|block| {
            let at = DMatrix::<f32>::from_fn(FPFH_BINS, block.len(), |r, c| block[c][r]);
            let dots = b * &at; // M × block, column-major: column i = query i against every ref
            block.iter().enumerate().map(move |(i, q)| {
                let an: f32 = q.iter().map(|v| v * v).sum();
                let mut best: Vec<(usize, f32)> = Vec::with_capacity(k + 1);
                let col = &dots.as_slice()[i * m..(i + 1) * m];
                for j in 0..m {
                    let d = (an + bn[j] - 2.0 * col[j]).max(0.0);
                    if best.len() < k || d < best[best.len() - 1].1 {
                        let at = best.partition_point(|x| x.1 <= d);
                        best.insert(at, (j, d));
                        best.truncate(k);
                    }
                }
                best
            }).collect::<Vec<_>>()
        })
        .collect()
}

/// Nearest descriptor in both directions with one set of matrix products: for each query its
/// nearest reference, and for each reference its nearest query (what the mutual filter needs). Half
/// the work of two [`feature_knn`] calls with k = 1.
pub fn feature_nn_both(queries: &[Fpfh], refs: &[Fpfh]) -> (Vec<Option<usize>>, Vec<Option<usize>>) {
    if queries.is_empty() || refs.is_empty() {
        return (vec![None; queries.len()], vec![None; refs.len()]);
    }
    let m = refs.len();
    let b = DMatrix::<f32>::from_fn(m, FPFH_BINS, |r, c| refs[r][c]);
    let bn: Vec<f32> = refs.iter().map(|f| f.iter().map(|v| v * v).sum()).collect();
    let (bn, b) = (&bn, &b);
    type Block = (Vec<Option<usize>>, Vec<(f32, usize)>);
    let blocks: Vec<Block> = queries
        .par_chunks(BLOCK)
        .enumerate()
        .map(|(bi, block)| {
            let at = DMatrix::<f32>::from_fn(FPFH_BINS, block.len(), |r, c| block[c][r]);
            let dots = b * &at;
            let mut col_best = vec![(f32::INFINITY, usize::MAX); m];
            let rows = block
                .iter()
                .enumerate()
                .map(|(i, q)| {
                    let an: f32 = q.iter().map(|v| v * v).sum();
                    let col = &dots.as_slice()[i * m..(i + 1) * m];
                    let (mut best, mut bj) = (f32::INFINITY, None);
                    for j in 0..m {
                        let d = (an + bn[j] - 2.0 * col[j]).max(0.0);
                        if d < best {
                            best = d;
                            bj = Some(j);
                        }
                        if d < col_best[j].0 {
                            col_best[j] = (d, bi * BLOCK + i);
                        }
                    }
                    bj
                })
                .collect();
            (rows, col_best)
        })
        .collect();
    let mut fwd = Vec::with_capacity(queries.len());
    let mut best = vec![(f32::INFINITY, usize::MAX); m];
    for (rows, cols) in blocks {
        fwd.extend(rows);
        for (b, c) in best.iter_mut().zip(cols) {
            if c.0 < b.0 {
                *b = c;
            }
        }
    }
    let bwd = best.into_iter().map(|(_, i)| (i != usize::MAX).then_some(i)).collect();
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
}
