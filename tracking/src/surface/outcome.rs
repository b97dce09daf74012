//! What a ray march returns.

use nalgebra::{Point3, Vector3};

/// How a march ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RayOutcome {
    /// The ray met the map.
    Hit(RayHit),
    /// The ray was inside the map's bounds and left them at `range` without a hit.
    LeftMap {
        /// Range at which it left the bounds, metres.
        range: f64,
    },
    /// `max_range` was reached while still inside the bounds.
    OutOfRange,
    /// The ray never enters the bounds (its origin is outside and it points away or past them). A
    /// ray whose origin is outside but which enters the bounds is marched from where it enters.
    StartsOutside,
    /// The origin or direction is not finite, or the direction is (near) zero. Directions need not
    /// be unit: they are normalised, and ranges are metres along the normalised direction.
    InvalidRay,
}

impl RayOutcome {
    /// The hit, if any.
    pub fn hit(&self) -> Option<&RayHit> {
        match self {
            RayOutcome::Hit(h) => Some(h),
            _ => None,
        }
    }
}

/// Where a ray met the map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// The refined hit: the ray intersected with the local plane fit (site frame). When no
    /// trustworthy plane is there (too few points, the plane nearly parallel to the ray, or its
    /// intersection outside the τ-band the coarse hit allows) it is the point of the ray nearest to
    /// the map point that caused the hit, and `planarity` says how poor the fit was.
    pub point: Point3<f64>,
    /// Distance from the origin along the (normalised) direction to `point`, metres.
    pub range: f64,
    /// Local surface normal at the hit, unit, facing the ray origin (`normal · dir < 0`). When no
    /// plane could be fitted it is `−dir`.
    pub normal: Vector3<f64>,
    /// Plane-fit quality in [0, 1]: `(λ₁ − λ₀) / λ₂` of the neighbourhood's covariance eigenvalues
    /// `λ₀ ≤ λ₁ ≤ λ₂` (Weinmann et al.'s planarity): ≈ 1 on a flat patch, low on edges, corners,
    /// lines and clutter; 0 when no plane was fitted.
    pub planarity: f64,
    /// Range of the paper-rule hit before refinement: the first range at which the ray is within
    /// τ of a map point.
    pub coarse_range: f64,
}
