//! Spatial search: the nearest-neighbour queries every stage after voxelisation runs.
//!
//! - [`KdTree`]: an immutable kiddo 6 k-d tree over 3-D points, with the three queries the pipeline
//!   needs (nearest one, k nearest within a radius, all within a radius). Coordinates are shifted to
//!   the tree's own origin and held in `f64`, so UTM- or ECEF-sized coordinates lose nothing.
//! - [`feature_knn`]: exact k-nearest FPFH descriptors by blocked brute force (a GEMM), which
//!   beats a k-d tree in 33 dimensions.
//!
//! A voxel hash map was tried as the ICP correspondence index; the k-d tree is not the bottleneck at
//! the cloud sizes we measure (see the stage table in the comparison script), so only the tree ships.

mod feature_knn;
mod kdtree;

pub use feature_knn::feature_knn;
pub use kdtree::{KdTree, Neighbour};
