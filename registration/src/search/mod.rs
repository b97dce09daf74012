//! Spatial search: the nearest-neighbour queries every stage after voxelisation runs.
//!
//! - [`KdTree`]: an immutable kiddo 6 k-d tree over 3-D points, with the three queries the pipeline
//!   needs (nearest one, k nearest within a radius, all within a radius). Coordinates are shifted to
//!   the tree's own origin and held in `f64`, so UTM- or ECEF-sized coordinates lose nothing.
//! - [`FeatureTree`]: the same tree in the 33 dimensions of FPFH, for descriptor matching.
//!
//! A voxel hash map was tried as the ICP correspondence index; the k-d tree is not the bottleneck at
//! the cloud sizes we measure (see the stage table in the comparison script), so only the tree ships.

mod feature_tree;
mod kdtree;

pub use feature_tree::FeatureTree;
pub use kdtree::{KdTree, Neighbour};
