//! The reference path: the paper's rule by sphere tracing on a k-d tree.
//!
//! From the ray's entry into the bounds, the nearest map point's distance `d` bounds the empty
//! ball around the sample, so the march advances by `max(d − τ, min_step)` (`min_step` =
//! [`MIN_STEP_FRACTION`]·τ) and stops at the first sample with `d < τ`. It therefore lands at most
//! `min_step` past the exact first range the fast path computes — the one systematic difference
//! between the two. The hit is refined like the fast path's but with the literal plane fit: PCA
//! of the points within `normal_radius` of the probe (up to [`MAX_NEIGHBOURS`]) from the k-d tree,
//! so comparing the two paths also checks the cell-block planes of [`super::planes`].
//!
//! Built lazily on the first reference march: it costs ~40 bytes per point more.

use nalgebra::{Point3, Vector3};
use sitetwin_registration::search::KdTree;

use super::outcome::RayHit;
use super::planes::Moments;
use super::refine::refine;

/// Smallest sphere-tracing step, as a fraction of τ.
pub const MIN_STEP_FRACTION: f64 = 0.1;
/// At most this many neighbours in the reference plane fit.
pub const MAX_NEIGHBOURS: usize = 256;

/// The map points (grid coordinates) and their k-d tree.
pub(crate) struct Reference {
    tree: KdTree,
    points: Vec<Point3<f64>>,
}

impl Reference {
    pub fn new(points: Vec<Point3<f64>>) -> Reference {
        Reference { tree: KdTree::new(&points), points }
    }

    /// Sphere-traces from `t_start` to `t_end` (grid coordinates, unit `d`) and refines the hit.
    pub fn march(&self, o: &Vector3<f64>, d: &Vector3<f64>, tau: f64, normal_radius: f64, t_start: f64, t_end: f64) -> Option<RayHit> {
        let min_step = MIN_STEP_FRACTION * tau;
        let mut t = t_start;
        while t <= t_end {
            let nearest = self.tree.nearest(&(o + d * t).into())?;
            let dist = nearest.dist_sq.sqrt();
            if dist < tau {
                let p_star = self.points[nearest.index].coords;
                return Some(refine(o, d, t, &p_star, tau, |p| self.plane_near(p, normal_radius)));
            }
            t += (dist - tau).max(min_step);
        }
        None
    }

    fn plane_near(&self, p: &Vector3<f64>, radius: f64) -> Option<super::planes::Plane> {
        let mut m = Moments::default();
        for n in self.tree.knn_within(&(*p).into(), MAX_NEIGHBOURS, radius) {
            m.add(&self.points[n.index].coords);
        }
        m.plane()
    }
}
