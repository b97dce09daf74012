//! The ICP stage of the pipeline: what fine registration aligns the source to, and its schedule.
//!
//! Two targets, both used with **every source point** in the final stage:
//! - [`FineTarget::Points`] — the target's own points through a k-d tree, each with a PCA normal
//!   (≤ 20 neighbours within 2 voxels). The coarse stages move the downsampled source against the
//!   same full target; the last schedule distance (½ voxel) moves every source point.
//! - [`FineTarget::PlaneMap`] — a fine voxel map of local planes ([`PlaneMap`], cells ≤ 0.1 m,
//!   VGICP-style). The coarse schedule (4 → ½ voxel) runs on the two downsampled clouds (the
//!   target's voxel normals, no full-cloud normals at all), then the map stages at 3 and 1.5 cells
//!   (0.3 and 0.15 m at 0.1 m cells) move every source point against the map's planes. The last
//!   distance is what sets the accuracy: at ½ voxel (0.6 m on a 1.25 m voxel) a TLS point on a
//!   surface the UAV did not see still pulls towards whatever surface lies within 0.6 m, which left
//!   the paper-scale site 5.9 cm off; at 0.15 m only the surface itself does.
//!
//! [`FineTarget::Auto`] (the default) uses the map for targets of at least
//! [`PLANE_MAP_MIN_POINTS`] points, where per-point normals cost minutes and the points are dense
//! enough for 0.1 m cells to hold planes, and the target's points below that.

use nalgebra::{Matrix4, Point3, Vector3};

use crate::error::Result;
use crate::icp::{icp, icp_to, IcpMethod, IcpParams, IcpResult};
use crate::normals::{estimate_normals, NormalParams, Orientation};
use crate::search::{KdTree, PlaneMap};

/// What fine registration aligns the source to (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FineTarget {
    /// The target's points with per-point normals.
    Points,
    /// A plane map of the target with cells of this edge, metres.
    PlaneMap(f64),
    /// The plane map (cells of [`auto_cell`]) for targets of at least [`PLANE_MAP_MIN_POINTS`]
    /// points with point-to-plane ICP, the target's points otherwise (the default).
    Auto,
}

/// Smallest target for which [`FineTarget::Auto`] chooses the plane map.
pub const PLANE_MAP_MIN_POINTS: usize = 2_000_000;

/// The cell of [`FineTarget::Auto`]: a quarter voxel, at most 0.1 m.
pub fn auto_cell(voxel: f64) -> f64 {
    (voxel / 4.0).min(0.1)
}

impl FineTarget {
    /// The plane-map cell this choice resolves to for a target of `target_points` points at
    /// `voxel`, or `None` for the target's points.
    pub fn map_cell(&self, target_points: usize, voxel: f64, method: IcpMethod) -> Option<f64> {
        match (self, method) {
            (_, IcpMethod::PointToPoint) | (FineTarget::Points, _) => None,
            (FineTarget::PlaneMap(cell), _) => Some(*cell),
            (FineTarget::Auto, _) => (target_points >= PLANE_MAP_MIN_POINTS).then(|| auto_cell(voxel)),
        }
    }
}

/// The clouds ICP runs on, in the pipeline's local frame.
pub struct Clouds<'a> {
    /// Every source point (with the initial transform applied).
    pub src: &'a [Point3<f64>],
    /// The downsampled source.
    pub src_down: &'a [Point3<f64>],
    /// Every target point.
    pub dst: &'a [Point3<f64>],
    /// Their k-d tree.
    pub dst_tree: &'a KdTree,
    /// The downsampled target.
    pub dst_down: &'a [Point3<f64>],
    /// Its k-d tree.
    pub dst_down_tree: &'a KdTree,
}

/// A fine target built and ready for [`Prepared::run`].
pub enum Prepared {
    /// Normals of every target point (point-to-plane), or none (point-to-point).
    Points(Option<Vec<Vector3<f64>>>),
    /// The plane map, with the normals of the downsampled target for the coarse stages.
    Map {
        /// The map.
        map: PlaneMap,
        /// Normals of the downsampled target.
        down_normals: Vec<Vector3<f64>>,
    },
}

/// Builds the fine target: per-point normals within `normal_radius` (≤ 20 neighbours) or the
/// plane map with cells of `cell`.
pub fn prepare(clouds: &Clouds<'_>, cell: Option<f64>, method: IcpMethod, normal_radius: f64) -> Result<Prepared> {
    // The sign of a normal does not matter to point-to-plane ICP: leave it as PCA gives it.
    let params = |max_nn| NormalParams { radius: normal_radius, max_nn, orientation: Orientation::None };
    Ok(match (cell, method) {
        (_, IcpMethod::PointToPoint) => Prepared::Points(None),
        // 20 neighbours (not 30) on the full target: the cloud is denser than the downsampled one.
        (None, IcpMethod::PointToPlane) => Prepared::Points(Some(estimate_normals(clouds.dst, clouds.dst_tree, &params(20)))),
        (Some(cell), IcpMethod::PointToPlane) => Prepared::Map {
            map: PlaneMap::new(clouds.dst, cell)?,
            down_normals: estimate_normals(clouds.dst_down, clouds.dst_down_tree, &params(30)),
        },
    })
}

/// Map-stage distances in cells (see the module docs).
pub const MAP_DISTANCES_CELLS: [f64; 2] = [3.0, 1.5];

impl Prepared {
    /// Runs the schedule from `init`: `params.distances` coarse to fine (metres), as the module
    /// docs describe for each target.
    pub fn run(&self, clouds: &Clouds<'_>, init: &Matrix4<f64>, params: &IcpParams) -> Result<IcpResult> {
        let with = |d: &[f64]| IcpParams { distances: d.to_vec(), ..params.clone() };
        let (first, last) = match self {
            Prepared::Points(normals) => {
                let (coarse, fine) = params.distances.split_at(params.distances.len() - 1);
                let first = match coarse.is_empty() {
                    true => None,
                    false => Some(icp(clouds.src_down, clouds.dst, clouds.dst_tree, normals.as_deref(), init, &with(coarse))?),
                };
                let t = first.as_ref().map_or(*init, |r| r.transform);
                (first, icp(clouds.src, clouds.dst, clouds.dst_tree, normals.as_deref(), &t, &with(fine))?)
            }
            Prepared::Map { map, down_normals } => {
                let coarse = icp(clouds.src_down, clouds.dst_down, clouds.dst_down_tree, Some(down_normals), init, params)?;
                let fine: Vec<f64> = MAP_DISTANCES_CELLS.iter().map(|c| c * map.cell()).collect();
                let last = icp_to(clouds.src, map, &coarse.transform, &with(&fine))?;
                (Some(coarse), last)
            }
        };
        let stages = first.into_iter().flat_map(|r| r.stages).chain(last.stages.iter().copied()).collect();
        Ok(IcpResult { stages, ..last })
    }
}
