//! Least-squares intersection of rays from several cameras (as multi-drone trackers do).
//!
//! The point minimising `Σ w_k ‖(I − d_k d_kᵀ)(X − o_k)‖²` — the weighted squared perpendicular
//! distances to the rays — solves `A X = b` with `A = Σ w_k (I − d_k d_kᵀ)`. With `w_k` the inverse
//! variance of a ray's lateral error at the point (angular std × range)², `A⁻¹` is the covariance of
//! the estimate. Nearly parallel rays make `A` ill-conditioned; they are refused by a minimum angle.

use nalgebra::{Matrix3, Point3, Vector3};

/// One ray: origin, unit direction, angular standard deviation (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightedRay {
    /// Camera centre (or the ray's origin shifted to the common time).
    pub origin: Point3<f64>,
    /// Unit direction.
    pub direction: Vector3<f64>,
    /// Angular standard deviation, radians.
    pub std: f64,
}

/// The intersection and its covariance, or `None` with fewer than two rays, rays closer than
/// `min_angle` (radians) to parallel, or a point behind any ray's origin.
pub fn triangulate(rays: &[WeightedRay], min_angle: f64) -> Option<(Point3<f64>, Matrix3<f64>)> {
    if rays.len() < 2 {
        return None;
    }
    let widest = rays
        .iter()
        .enumerate()
        .flat_map(|(i, a)| rays[i + 1..].iter().map(move |b| a.direction.dot(&b.direction).clamp(-1.0, 1.0).acos()))
        .fold(0.0f64, f64::max);
    if widest < min_angle {
        return None;
    }
    // Unweighted first to know the ranges, then weighted by the lateral std at that range.
    let solve = |weights: &dyn Fn(&WeightedRay) -> f64| -> Option<(Point3<f64>, Matrix3<f64>)> {
        let (mut a, mut b) = (Matrix3::zeros(), Vector3::zeros());
        for r in rays {
            let m = (Matrix3::identity() - r.direction * r.direction.transpose()) * weights(r);
            a += m;
            b += m * r.origin.coords;
        }
        let a_inv = a.try_inverse()?;
        Some((Point3::from(a_inv * b), a_inv))
    };
    let (first, _) = solve(&|_| 1.0)?;
    let (point, cov) = solve(&|r| {
        let range = (first - r.origin).dot(&r.direction).max(0.1);
        1.0 / (r.std.max(1e-6) * range).powi(2)
    })?;
    let in_front = rays.iter().all(|r| (point - r.origin).dot(&r.direction) > 0.0);
    (in_front && cov.iter().all(|v| v.is_finite())).then_some((point, cov))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray_to(origin: Point3<f64>, target: Point3<f64>, std: f64) -> WeightedRay {
        WeightedRay { origin, direction: (target - origin).normalize(), std }
    }

    #[test]
    fn exact_rays_meet_at_the_target_and_the_covariance_shrinks_with_the_baseline() {
        let x = Point3::new(3.0, 20.0, 0.1);
        let rays = [ray_to(Point3::new(0.0, 0.0, 8.0), x, 0.002), ray_to(Point3::new(20.0, 5.0, 9.0), x, 0.002), ray_to(Point3::new(-10.0, 30.0, 7.0), x, 0.002)];
        let (p, cov) = triangulate(&rays, 0.1).unwrap();
        assert!((p - x).norm() < 1e-9);
        let (_, narrow) = triangulate(&[rays[0], ray_to(Point3::new(2.0, 0.0, 8.0), x, 0.002)], 0.01).unwrap();
        assert!(narrow.trace() > 10.0 * cov.trace());
    }

    #[test]
    fn refuses_parallel_rays_and_points_behind() {
        let x = Point3::new(0.0, 50.0, 0.0);
        assert!(triangulate(&[ray_to(Point3::new(0.0, 0.0, 8.0), x, 0.002), ray_to(Point3::new(0.1, 0.0, 8.0), x, 0.002)], 0.1).is_none());
        assert!(triangulate(&[ray_to(Point3::origin(), x, 0.01)], 0.0).is_none());
        let away = [WeightedRay { origin: Point3::new(0.0, 0.0, 0.0), direction: Vector3::new(0.0, -1.0, 0.0), std: 0.01 }, WeightedRay { origin: Point3::new(10.0, 0.0, 0.0), direction: Vector3::new(0.7071, 0.7071, 0.0), std: 0.01 }];
        assert!(triangulate(&away, 0.1).is_none());
    }
}
