//! RANSAC over feature correspondences, with pre-checks, early exit and the GPS prior.
//!
//! Each hypothesis: sample three correspondences, reject unless the edge lengths agree
//! ([`EdgeLengthChecker`]), fit the rigid transform (Umeyama), reject it if the prior does not admit
//! it, reject unless every sampled pair lands within the inlier distance ([`DistanceChecker`]). A
//! survivor is scored by how many of **all** correspondences it brings within the inlier distance —
//! first on a fixed random subset, so a hypothesis that cannot compete is dropped after a few hundred
//! distance checks. Iterations run in parallel batches with per-iteration seeds (the result does not
//! depend on the thread count), and stop once `log(1 − confidence) / log(1 − w³)` iterations have
//! run for the best inlier ratio w seen (the standard RANSAC bound, as Open3D's
//! `RANSACConvergenceCriteria`).
//!
//! The best few distinct hypotheses are then refined (Umeyama on their inliers, three rounds) and
//! judged as Open3D judges its RANSAC result: by fitness on the downsampled clouds (share of source
//! points with a target point within the inlier distance), then inlier RMSE. Scoring by
//! correspondence count in the loop and by geometry at the end is what lets us run 10-100× fewer
//! nearest-neighbour searches than Open3D, which scores every hypothesis geometrically.

use nalgebra::{Matrix4, Point3};
use rayon::prelude::*;

use crate::correspondence::{Correspondence, DistanceChecker, EdgeLengthChecker};
use crate::estimation::umeyama;
use crate::metrics::evaluate;
use crate::pose::{transform_point, Prior};
use crate::rng::SplitMix64;
use crate::search::KdTree;

/// RANSAC options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Inlier distance in metres (default 0.75; the pipeline uses 1.5 × voxel, as Open3D's tutorial).
    pub max_correspondence_distance: f64,
    /// Hard cap on iterations (default 100 000, Open3D's tutorial value).
    pub max_iterations: usize,
    /// Confidence of the early exit (default 0.999, Open3D's tutorial value).
    pub confidence: f64,
    /// Edge-length pre-check (default 0.9).
    pub edge_length: EdgeLengthChecker,
    /// How many distinct hypotheses are refined and judged geometrically (default 12).
    pub refine_top: usize,
    /// Seed of the sampler (default 0).
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        RansacParams {
            max_correspondence_distance: 0.75,
            max_iterations: 100_000,
            confidence: 0.999,
            edge_length: EdgeLengthChecker::default(),
            refine_top: 12,
            seed: 0,
        }
    }
}

/// The accepted hypothesis.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacResult {
    /// Transform taking source points (as given) onto the target.
    pub transform: Matrix4<f64>,
    /// Correspondences within the inlier distance under `transform`.
    pub inlier_correspondences: usize,
    /// Fitness on the clouds given (downsampled), at the inlier distance.
    pub fitness: f64,
    /// Inlier RMSE on the clouds given, metres.
    pub inlier_rmse: f64,
    /// Iterations run.
    pub iterations: usize,
}

/// The prior as RANSAC uses it: bounds plus the source centroid they refer to.
#[derive(Debug, Clone, Copy)]
pub struct PriorCheck {
    /// Bounds on the correction.
    pub prior: Prior,
    /// Centroid of the source, in the frame of `src`.
    pub centroid: Point3<f64>,
}

const BATCH: usize = 1024;
const SUBSET: usize = 256;

/// Runs RANSAC. `dst_tree` is built over `dst`. `Ok(None)` when no hypothesis survives (too few
/// correspondences, all degenerate or outside the prior).
pub fn ransac(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    dst_tree: &KdTree,
    corr: &[Correspondence],
    params: &RansacParams,
    prior: Option<&PriorCheck>,
) -> Option<RansacResult> {
    if corr.len() < 3 {
        return None;
    }
    let d2 = params.max_correspondence_distance.powi(2);
    let dist_check = DistanceChecker { max_distance: params.max_correspondence_distance };
    let n = corr.len();
    let subset: Vec<usize> = {
        let mut rng = SplitMix64(params.seed ^ 0x5eed);
        (0..SUBSET.min(n)).map(|_| rng.below_scaled(n)).collect()
    };
    let count = |t: &Matrix4<f64>, idx: &mut dyn Iterator<Item = usize>| -> usize {
        idx.filter(|&k| {
            let (i, j) = corr[k];
            (transform_point(t, &src[i]) - dst[j]).norm_squared() <= d2
        })
        .count()
    };
    let mut top: Vec<(usize, Matrix4<f64>)> = Vec::new();
    let mut done = 0usize;
    let mut needed = params.max_iterations;
    while done < needed.min(params.max_iterations) {
        let best = top.first().map_or(0, |b| b.0);
        // A hypothesis must show at least half the best's inlier rate on the subset to be fully scored.
        let subset_floor = (best as f64 / n as f64 * subset.len() as f64 * 0.5) as usize;
        let batch: Vec<(usize, Matrix4<f64>)> = (done..done + BATCH)
            .into_par_iter()
            .filter_map(|it| {
                let mut rng = SplitMix64(params.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (it as u64).wrapping_mul(0xD1B5_4A32_D192_ED03));
                let (a, b, c) = (rng.below_scaled(n), rng.below_scaled(n), rng.below_scaled(n));
                if a == b || b == c || a == c {
                    return None;
                }
                let s = [src[corr[a].0], src[corr[b].0], src[corr[c].0]];
                let d = [dst[corr[a].1], dst[corr[b].1], dst[corr[c].1]];
                if !params.edge_length.check(&s, &d) {
                    return None;
                }
                let t = umeyama(&s, &d, false)?.to_matrix();
                if let Some(p) = prior
                    && !p.prior.admits(&t, &p.centroid)
                {
                    return None;
                }
                if !dist_check.check(&t, &s, &d) {
                    return None;
                }
                if count(&t, &mut subset.iter().copied()) < subset_floor {
                    return None;
                }
                Some((count(&t, &mut (0..n)), t))
            })
            .collect();
        done += BATCH;
        for h in batch {
            push_top(&mut top, h, params.refine_top.max(1), params.max_correspondence_distance);
        }
        if let Some(&(best, _)) = top.first() {
            let w = best as f64 / n as f64;
            let miss = 1.0 - w * w * w;
            if miss <= 0.0 {
                needed = done;
            } else {
                let k = ((1.0 - params.confidence).ln() / miss.ln()).ceil();
                needed = if k.is_finite() { k.max(0.0) as usize } else { params.max_iterations };
            }
        }
    }
    // Refine and judge the best few geometrically.
    let judged: Vec<RansacResult> = top
        .par_iter()
        .filter_map(|(_, t0)| {
            let mut t = *t0;
            for _ in 0..3 {
                let (s, d): (Vec<_>, Vec<_>) = corr
                    .iter()
                    .filter(|&&(i, j)| (transform_point(&t, &src[i]) - dst[j]).norm_squared() <= d2)
                    .map(|&(i, j)| (src[i], dst[j]))
                    .unzip();
                match umeyama(&s, &d, false) {
                    Some(r) => t = r.to_matrix(),
                    None => break,
                }
            }
            if let Some(p) = prior
                && !p.prior.admits(&t, &p.centroid)
            {
                t = *t0;
            }
            let inl = count(&t, &mut (0..n));
            let m = evaluate(src, dst_tree, &t, params.max_correspondence_distance);
            Some(RansacResult { transform: t, inlier_correspondences: inl, fitness: m.fitness, inlier_rmse: m.inlier_rmse, iterations: done })
        })
        .collect();
    judged.into_iter().max_by(|a, b| {
        a.fitness.partial_cmp(&b.fitness).unwrap_or(std::cmp::Ordering::Equal).then(b.inlier_rmse.partial_cmp(&a.inlier_rmse).unwrap_or(std::cmp::Ordering::Equal))
    })
}

/// Keeps the `k` best hypotheses by score, dropping near-duplicates of a better one (translations
/// within the inlier distance and rotations within ~1°).
fn push_top(top: &mut Vec<(usize, Matrix4<f64>)>, h: (usize, Matrix4<f64>), k: usize, dist: f64) {
    let same = |a: &Matrix4<f64>, b: &Matrix4<f64>| {
        let ra = a.fixed_view::<3, 3>(0, 0);
        let rb = b.fixed_view::<3, 3>(0, 0);
        (ra - rb).norm() < 0.02 && (a.fixed_view::<3, 1>(0, 3) - b.fixed_view::<3, 1>(0, 3)).norm() < dist
    };
    if let Some(pos) = top.iter().position(|x| same(&x.1, &h.1)) {
        if top[pos].0 >= h.0 {
            return;
        }
        top.remove(pos);
    }
    let at = top.partition_point(|x| x.0 >= h.0);
    top.insert(at, h);
    top.truncate(k);
}

