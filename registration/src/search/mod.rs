//! Spatial search: the nearest-neighbour queries every stage after voxelisation runs.
//!
//! - [`KdTree`]: an immutable kiddo 6 k-d tree over 3-D points, with the three queries the pipeline
//!   needs (nearest one, k nearest within a radius, all within a radius). Coordinates are shifted to
//!   the tree's own origin (the centre of the points' bounds) and held in `f32` there, so UTM- or
//!   ECEF-sized inputs keep sub-millimetre resolution for any cloud up to ~10 km across.
//! - [`PlaneMap`]: a fine voxel map (VGICP-style) holding, per occupied cell, the least-squares plane
//!   of its 3×3×3 block; the target of fine ICP on large clouds, where per-point k-NN normals cost
//!   minutes and a single noisy target point is a poor anchor. Cells are hashed with
//!   [`cell_hash`]'s multiply-xorshift hasher.
//! - [`NearGrid`]: a hashed voxel grid answering "nearest point within r" for an r known when it is
//!   built (cells of 2 r, at most 8 lookups); ICP's correspondence search on clouds small enough to
//!   hold one grid per schedule distance, where the k-d tree's bounded query dominated the run.
//! - [`ColumnGrid`]: vertical columns of a horizontal grid, each sorted by height; every point within
//!   a radius by a few binary searches and contiguous scans. Behind [`Neighbourhoods`], the nearest
//!   points within a radius of every point of a cloud, searched once for both normals and FPFH.
//! - [`feature_knn`]: exact k-nearest FPFH descriptors by tiled brute force (a GEMM), which
//!   beats a k-d tree in 33 dimensions; [`feature_knn_both`] gives both directions from one pass.
//!   Large sets use the same GEMM only on the blocks a principal-component lower bound cannot rule
//!   out (`feature_prune`), with the same results.

pub mod cell_hash;
mod column_grid;
mod feature_knn;
mod feature_prune;
mod kdtree;
mod near_grid;
mod neighbourhoods;
mod plane_map;
#[cfg(test)]
mod test_clouds;

pub use column_grid::ColumnGrid;
pub use feature_knn::{feature_knn, feature_knn_both, feature_nn_both, Nearest};
pub use kdtree::{KdTree, Neighbour};
pub use near_grid::NearGrid;
pub use neighbourhoods::Neighbourhoods;
pub use plane_map::{Plane, PlaneMap, PlaneMatch, MIN_BLOCK_POINTS};
