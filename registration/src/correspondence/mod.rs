//! Correspondences between two clouds: a plain list of `(source index, target index)` pairs passed
//! between stages, as in Open3D.
//!
//! - [`matching`]: nearest-descriptor matching with the mutual filter, optionally gated by the
//!   GPS prior (a target point the prior cannot reach is not a candidate);
//! - [`checkers`]: the cheap tests RANSAC runs on a sampled hypothesis before scoring it.

pub mod checkers;
pub mod matching;

pub use checkers::{DistanceChecker, EdgeLengthChecker};
pub use matching::{match_features, MatchParams};

/// A correspondence: index into the source cloud, index into the target cloud.
pub type Correspondence = (usize, usize);
