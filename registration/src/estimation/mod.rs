//! Transformation estimation from corresponding points: the "factors" of registration.
//!
//! - [`point_to_point`]: the closed-form least-squares rigid or similarity transform (Umeyama 1991),
//!   optionally weighted; used by RANSAC (3-point hypotheses), by its refinement, by point-to-point
//!   ICP and (with scale) by georeferencing.
//! - [`point_to_plane`]: one Gauss–Newton step of Σ wᵢ (nᵢ·(R pᵢ + t − qᵢ))², linearised about the
//!   identity, with the conditioning of its normal equations (how well the geometry constrains the
//!   six degrees of freedom), which the convergence verdict uses.

pub mod point_to_plane;
pub mod point_to_point;

pub use point_to_plane::{point_to_plane_step, PlaneStep, PlaneSystem};
pub use point_to_point::{umeyama, weighted_rigid, Similarity};
