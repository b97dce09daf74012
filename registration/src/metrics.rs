//! Alignment quality, computed as Open3D's `EvaluateRegistration` computes it (its code, not its
//! docs: Open3D documents fitness over target points but computes it over source points).
//!
//! For a threshold d and the source moved by T:
//! - **fitness** = |{source points whose nearest target point is within d}| / |source points|;
//! - **inlier RMSE** = √(mean of squared nearest distances over those inliers), 0 when there is none.
//!
//! Both depend on the source's sampling: evaluate on the full source cloud to report, on the
//! downsampled one to compare hypotheses.

use nalgebra::{Matrix4, Point3};
use rayon::prelude::*;

use crate::pose::transform_point;
use crate::search::KdTree;

/// Fitness and inlier RMSE at one threshold.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Evaluation {
    /// Threshold d, metres.
    pub threshold: f64,
    /// Share of source points with a target point within d.
    pub fitness: f64,
    /// RMS nearest distance over those points, metres.
    pub inlier_rmse: f64,
    /// Number of those points.
    pub inliers: usize,
}

/// Evaluates `t` at one threshold.
pub fn evaluate(src: &[Point3<f64>], dst_tree: &KdTree, t: &Matrix4<f64>, threshold: f64) -> Evaluation {
    evaluate_thresholds(src, dst_tree, t, &[threshold])[0]
}

/// Evaluates `t` at several thresholds with one nearest-neighbour search per source point.
pub fn evaluate_thresholds(src: &[Point3<f64>], dst_tree: &KdTree, t: &Matrix4<f64>, thresholds: &[f64]) -> Vec<Evaluation> {
    let max = thresholds.iter().copied().fold(0.0, f64::max);
    let d2: Vec<f64> = src
        .par_iter()
        .map(|p| dst_tree.nearest_within(&transform_point(t, p), max).map_or(f64::INFINITY, |n| n.dist_sq))
        .collect();
    thresholds
        .iter()
        .map(|&th| {
            let th2 = th * th;
            let (mut n, mut sum) = (0usize, 0.0);
            for &d in &d2 {
                if d <= th2 {
                    n += 1;
                    sum += d;
                }
            }
            Evaluation {
                threshold: th,
                fitness: if src.is_empty() { 0.0 } else { n as f64 / src.len() as f64 },
                inlier_rmse: if n == 0 { 0.0 } else { (sum / n as f64).sqrt() },
                inliers: n,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fitness_and_rmse_by_hand() {
        // Target: the origin. Source: points at distances 0.1, 0.2, 2.0.
        let dst = vec![Point3::origin()];
        let tree = KdTree::new(&dst);
        let src = vec![Point3::new(0.1, 0.0, 0.0), Point3::new(0.0, 0.2, 0.0), Point3::new(0.0, 0.0, 2.0)];
        let e = evaluate_thresholds(&src, &tree, &Matrix4::identity(), &[0.15, 0.5, 5.0]);
        assert_eq!(e[0].inliers, 1);
        assert!((e[0].inlier_rmse - 0.1).abs() < 1e-12);
        assert!((e[1].fitness - 2.0 / 3.0).abs() < 1e-12);
        assert!((e[1].inlier_rmse - (0.025f64).sqrt()).abs() < 1e-12);
        assert_eq!(e[2].fitness, 1.0);
    }
}
