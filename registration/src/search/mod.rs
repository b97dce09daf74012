//! Spatial search: the nearest-neighbour queries every stage after voxelisation runs.
//!
//! - [`KdTree`]: an immutable kiddo 6 k-d tree over 3-D points, with the three queries the pipeline
//!   needs (nearest one, k nearest within a radius, all within a radius). Coordinates are shifted to
//!   the tree's own origin (the centre of the points' bounds) and held in `f32` there, so UTM- or
//!   ECEF-sized inputs keep sub-millimetre resolution for any cloud up to ~10 km across.
//! - [`feature_knn`]: exact k-nearest FPFH descriptors by blocked brute force (a GEMM), which
//!   beats a k-d tree in 33 dimensions.
//!
//! No voxel hash map ships: with the bounded-radius query ICP uses, the tree has been fast enough at
//! the sizes we measure; a VGICP-style voxel map is the next step for paper-scale clouds.

mod feature_knn;
mod kdtree;

pub use feature_knn::{feature_knn, feature_nn_both};
pub use kdtree::{KdTree, Neighbour};
