//! RANSAC over minimal samples of four correspondences, scored by reprojection error in pixels.
//!
//! Each sample is solved by the solver its own shape calls for ([`initial_pose`]: the homography
//! solver on a (near-)plane, EPnP otherwise), so a mostly-ground set with a few raised points still
//! gets good hypotheses from its ground-only samples. Hypotheses are scored MSAC-style (Torr &
//! Zisserman 2000): `Σ min(e², T²)` over all points, which prefers the tighter of two poses with the
//! same inlier count. The sampler is a SplitMix64 with a fixed seed, so a run is reproducible; the
//! loop stops early once the standard bound `log(1 − 0.999) / log(1 − w⁴)` for the best inlier
//! ratio `w` so far is reached.

use nalgebra::{Point3, Vector2};
use sitetwin_registration::rng::SplitMix64;

use super::pose::{Lens, Pose};
use super::spread::{Shape, Spread};
use super::{epnp, planar, Solver};

/// Points per minimal sample (both solvers need four).
pub(crate) const SAMPLE_SIZE: usize = 4;
/// Probability of drawing at least one all-inlier sample that the early stop aims for.
const CONFIDENCE: f64 = 0.999;
/// The sampler's seed: any fixed value; this one is SplitMix64's customary golden-ratio increment.
const SEED: u64 = 0x9E37_79B9_7F4A_7C15;

/// The correspondences in the forms the stages need.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Problem<'a> {
    pub sites: &'a [Point3<f64>],
    pub pixels: &'a [[f64; 2]],
    /// Undistorted normalised image coordinates of `pixels`.
    pub normalised: &'a [Vector2<f64>],
    pub lens: &'a Lens,
}

/// The best hypothesis: its pose, the solver that produced it, and its inliers.
#[derive(Debug, Clone)]
pub(crate) struct Consensus {
    pub pose: Pose,
    pub solver: Solver,
    pub inliers: Vec<bool>,
}

impl Consensus {
    pub fn count(&self) -> usize {
        self.inliers.iter().filter(|i| **i).count()
    }
}

/// A pose from the correspondences at `indices`, by the solver their shape calls for.
pub(crate) fn initial_pose(problem: &Problem, indices: &[usize]) -> Option<(Pose, Solver)> {
    let sites: Vec<Point3<f64>> = indices.iter().map(|&i| problem.sites[i]).collect();
    let normalised: Vec<Vector2<f64>> = indices.iter().map(|&i| problem.normalised[i]).collect();
    match Spread::of(sites.iter())?.shape() {
        Shape::Identical | Shape::Collinear => None,
        Shape::Planar => planar::solve(&sites, &normalised).map(|p| (p, Solver::Planar)),
        Shape::General => epnp::solve(&sites, &normalised).map(|p| (p, Solver::Epnp)),
    }
}

/// Which correspondences reproject within `threshold_px` under `pose`, and the MSAC score.
pub(crate) fn score(problem: &Problem, pose: &Pose, threshold_px: f64) -> (Vec<bool>, f64) {
    let cap = threshold_px * threshold_px;
    let mut total = 0.0;
    let inliers = problem
        .sites
        .iter()
        .zip(problem.pixels)
        .map(|(s, p)| {
            let e2 = problem.lens.residual(pose, s, p).powi(2);
            total += e2.min(cap);
            e2 < cap
        })
        .collect();
    (inliers, total)
}

/// The best hypothesis over at most `iterations` samples; `None` when no sample gave a pose.
pub(crate) fn ransac(problem: &Problem, threshold_px: f64, iterations: usize) -> Option<Consensus> {
    let n = problem.sites.len();
    let mut rng = SplitMix64(SEED);
    let mut best: Option<(f64, Consensus)> = None;
    let mut needed = iterations;
    let mut done = 0;
    while done < needed.min(iterations) {
        done += 1;
        let sample = distinct(&mut rng, SAMPLE_SIZE, n);
        let Some((pose, solver)) = initial_pose(problem, &sample) else { continue };
        let (inliers, total) = score(problem, &pose, threshold_px);
        if best.as_ref().is_some_and(|(b, _)| *b <= total) {
            continue;
        }
        let consensus = Consensus { pose, solver, inliers };
        let ratio = consensus.count() as f64 / n as f64;
        needed = iterations_for(ratio);
        best = Some((total, consensus));
        if n == SAMPLE_SIZE {
            break; // every sample is the same one
        }
    }
    best.map(|(_, c)| c)
}

/// Samples needed to draw one all-inlier sample with probability [`CONFIDENCE`] at inlier ratio `w`.
fn iterations_for(w: f64) -> usize {
    let all_inlier = w.powi(SAMPLE_SIZE as i32);
    if all_inlier >= 1.0 - 1e-12 {
        return 1;
    }
    if all_inlier <= 0.0 {
        return usize::MAX;
    }
    let k = (1.0 - CONFIDENCE).ln() / (1.0 - all_inlier).ln();
    if k.is_finite() { k.ceil().max(1.0) as usize } else { usize::MAX }
}


/// `k` distinct indices in `0..n` (k ≤ n).
fn distinct(rng: &mut SplitMix64, k: usize, n: usize) -> Vec<usize> {
    let mut out = Vec::with_capacity(k);
    while out.len() < k {
        let i = rng.below(n);
        if !out.contains(&i) {
            out.push(i);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sampler_is_deterministic_and_distinct() {
        let (mut a, mut b) = (SplitMix64(SEED), SplitMix64(SEED));
        for _ in 0..100 {
            let s = distinct(&mut a, 4, 6);
            assert_eq!(s, distinct(&mut b, 4, 6));
            let mut sorted = s.clone();
            sorted.sort();
            sorted.dedup();
            assert_eq!(sorted.len(), 4);
            assert!(s.iter().all(|&i| i < 6));
        }
    }

    #[test]
    fn early_stop_bound() {
        assert_eq!(iterations_for(1.0), 1);
        // w = 0.5: log(0.001) / log(1 − 1/16) = 107.03 → 108.
        assert_eq!(iterations_for(0.5), 108);
        assert_eq!(iterations_for(0.0), usize::MAX);
    }
}
