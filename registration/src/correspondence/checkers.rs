//! Pre-checks on a RANSAC sample, as Open3D's `CorrespondenceChecker`s: rejecting a hypothesis here
//! costs a few flops, scoring it costs a pass over every correspondence.

use nalgebra::{Matrix4, Point3};

use crate::pose::transform_point;

/// Rigid motions preserve distances: for every two sampled correspondences, the source edge and the
/// target edge must have similar lengths, `min(a, b) ≥ similarity · max(a, b)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeLengthChecker {
    /// Default 0.9 (Open3D's tutorial value).
    pub similarity: f64,
}

impl Default for EdgeLengthChecker {
    fn default() -> Self {
        EdgeLengthChecker { similarity: 0.9 }
    }
}

impl EdgeLengthChecker {
    /// True when every pair of edges passes.
    pub fn check(&self, src: &[Point3<f64>], dst: &[Point3<f64>]) -> bool {
        for i in 0..src.len() {
            for j in i + 1..src.len() {
                let a = (src[i] - src[j]).norm();
                let b = (dst[i] - dst[j]).norm();
                if a.min(b) < self.similarity * a.max(b) {
                    return false;
                }
            }
        }
        true
    }
}

/// After estimating a hypothesis from the sample, every sampled source point must land within
/// `max_distance` of its target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DistanceChecker {
    /// Metres (the pipeline uses 1.5 × voxel, as Open3D's tutorial).
    pub max_distance: f64,
}

impl DistanceChecker {
    /// True when every sampled pair is within the distance under `t`.
    pub fn check(&self, t: &Matrix4<f64>, src: &[Point3<f64>], dst: &[Point3<f64>]) -> bool {
        let d2 = self.max_distance * self.max_distance;
        src.iter().zip(dst).all(|(s, d)| (transform_point(t, s) - d).norm_squared() <= d2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_lengths_must_agree() {
        let s = [Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0), Point3::new(0.0, 1.0, 0.0)];
        let ok = [Point3::new(5.0, 0.0, 0.0), Point3::new(5.0, 0.95, 0.0), Point3::new(4.0, 0.0, 0.0)];
        let bad = [Point3::new(5.0, 0.0, 0.0), Point3::new(5.0, 2.0, 0.0), Point3::new(4.0, 0.0, 0.0)];
        let c = EdgeLengthChecker::default();
        assert!(c.check(&s, &ok));
        assert!(!c.check(&s, &bad));
    }
}
