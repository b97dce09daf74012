//! The ICP stage of the pipeline: what fine registration aligns the source to, and its schedule.
//!
//! The coarse stages move the downsampled source; the fine target's points carry a PCA normal
//! (≤ 20 neighbours within 2 voxels) computed on first use: only the target points near the source
//! ever get one. Two fine targets, both used with **every source point** in the last stage:
//! - [`FineTarget::Points`] — the target's points; the last schedule distance (½ voxel) moves
//!   every source point. The coarse stages (4, 2, 1 voxel) align to the **downsampled target**
//!   ([`Clouds::coarse`], one point per voxel with the normals the global stage computed, when that
//!   thins it at least [`COARSE_TARGET_MIN_THINNING`]×): at those
//!   distances the full target only adds points to search (3DMatch's holds ~400 points within
//!   0.2 m of a query; a Velodyne scan thousands near the car), not accuracy, which the last stage
//!   on every point sets. The full target's searches go through grids built for the schedule's
//!   distances ([`near_grids`]).
//! - [`FineTarget::PlaneMap`] — a fine voxel map of local planes ([`PlaneMap`], cells ≤ 0.1 m,
//!   VGICP-style), backed by the target's points where a cell has no plane; the coarse stages align
//!   to the full target's points (k-d tree) as before
//!   ([`MapWithPoints`]: a photogrammetric wall is too sparse for 0.3 m blocks, and without
//!   walls nothing holds the heading). The schedule down to 1 voxel runs on the downsampled source,
//!   ½ voxel, 3 cells and 1.5 cells on every k-th source point (at most [`MID_SAMPLE_POINTS`]),
//!   and the last stage, 1.5 cells again (0.15 m at 0.1 m cells), on every source point. The last distance is what
//!   sets the accuracy: at ½ voxel (0.6 m on a 1.25 m voxel) a TLS point on a surface the UAV did
//!   not see still pulls towards whatever lies within 0.6 m, which left the paper-scale site
//!   5.9 cm off; at 0.15 m only the surface itself does, and the map's planes average the UAV's
//!   3 cm noise over each block.
//!
//! [`FineTarget::Auto`] (the default) uses the map for targets of at least
//! [`PLANE_MAP_MIN_POINTS`] points, where per-point normals of the whole cloud cost minutes and
//! the points are dense enough for 0.1 m cells to hold planes, and the target's points below that.

use nalgebra::{Matrix4, Point3};

use crate::error::{RegistrationError, Result};
use crate::icp::{icp_to, IcpMethod, IcpParams, IcpResult, IcpStage, MapWithPoints, PointTarget, TargetNormals};
use crate::normals::{LazyNormals, NormalParams, Orientation};
use crate::search::{KdTree, NearGrid, PlaneMap};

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
    /// Grids over them for the schedule's distances ([`near_grids`]; may be empty).
    pub dst_grids: &'a [NearGrid],
    /// What the coarse stages align to when fine registration uses the target's points: the
    /// downsampled target with its normals (see the module docs); `None`: the target's points.
    pub coarse: Option<&'a PointTarget<'a>>,
}

/// How many times fewer points the downsampled target must hold than the full one for the coarse
/// stages to use it ([`Clouds::coarse`]). Where the voxel is near the point spacing (the bunny: 361
/// points, 0.5 cm voxel) downsampling leaves the cloud almost as it was and only moves points to
/// voxel centroids: ICP's first stage there ran 30 unsettled iterations instead of 4, and ended
/// 0.03° further from the truth.
pub const COARSE_TARGET_MIN_THINNING: usize = 2;

/// Grids over the target's points, one per distinct schedule distance (metres), for targets
/// under [`PLANE_MAP_MIN_POINTS`] points: there each iteration's correspondence search costs a few
/// hash lookups instead of a k-d tree descent, and the grids (28 bytes a point each) stay small.
/// Larger targets get none and keep the k-d tree, which they need anyway for their normals.
pub fn near_grids(dst: &[Point3<f64>], distances: &[f64]) -> Result<Vec<NearGrid>> {
    if dst.len() >= PLANE_MAP_MIN_POINTS {
        return Ok(Vec::new());
    }
    let mut distinct: Vec<f64> = distances.to_vec();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    distinct.iter().map(|&d| NearGrid::new(dst, d)).collect()
}

/// Normals of the target's points for [`PointTarget`]: within `normal_radius`, at most 20
/// neighbours (the full cloud is denser than the downsampled one, where 30 are used), computed on
/// first use, their sign as PCA gives it (point-to-plane ICP does not care).
pub fn lazy_normals<'a>(clouds: &Clouds<'a>, normal_radius: f64) -> LazyNormals<'a> {
    LazyNormals::new(clouds.dst, clouds.dst_tree, NormalParams { radius: normal_radius, max_nn: 20, orientation: Orientation::None })
}

/// Map-stage distances in cells (see the module docs).
pub const MAP_DISTANCES_CELLS: [f64; 2] = [3.0, 1.5];

/// Most source points the intermediate stages of the plane-map schedule move (every k-th point).
pub const MID_SAMPLE_POINTS: usize = 1_000_000;

/// Every k-th point, k chosen so that at most `most` remain: for a scan stored in scan order, a
/// uniform thinning of its raster.
fn stride_sample(points: &[Point3<f64>], most: usize) -> Vec<Point3<f64>> {
    let k = points.len().div_ceil(most.max(1)).max(1);
    points.iter().step_by(k).copied().collect()
}

/// Runs the schedule from `init`: `params.distances` coarse to fine (metres), as the module docs
/// describe for each target. `normals` are those of the target's points ([`lazy_normals`]; unused
/// by point-to-point), `map` the plane map when the fine target is one.
pub fn run(clouds: &Clouds<'_>, normals: &LazyNormals<'_>, map: Option<&PlaneMap>, init: &Matrix4<f64>, params: &IcpParams) -> Result<IcpResult> {
    let coarse = run_coarse(clouds, normals, init, params)?;
    run_fine(clouds, normals, map, init, coarse, params)
}

/// The coarse stages alone (every distance but the last, on the downsampled source), from `init`;
/// `None` when the schedule has only one distance. [`run_fine`] continues from their result.
pub fn run_coarse(clouds: &Clouds<'_>, normals: &LazyNormals<'_>, init: &Matrix4<f64>, params: &IcpParams) -> Result<Option<IcpResult>> {
    match run_coarse_while(clouds, normals, init, params, |_, _| true)? {
        Coarse::Ran(r) => Ok(Some(r)),
        Coarse::NoStages | Coarse::Abandoned => Ok(None),
    }
}

/// What [`run_coarse_while`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Coarse {
    /// The schedule has a single distance: there are no coarse stages.
    NoStages,
    /// Every coarse stage ran.
    Ran(IcpResult),
    /// A stage ended without `keep` holding; the rest did not run.
    Abandoned,
}

/// As [`run_coarse`], one stage at a time (the same result: each stage starts where the last
/// ended), giving up after the first stage `i` whose end `keep(i, stage)` rejects.
pub fn run_coarse_while(
    clouds: &Clouds<'_>,
    normals: &LazyNormals<'_>,
    init: &Matrix4<f64>,
    params: &IcpParams,
    keep: impl Fn(usize, &IcpStage) -> bool,
) -> Result<Coarse> {
    if params.distances.is_empty() {
        return Err(RegistrationError::InvalidParameter("ICP distances must be positive numbers".into()));
    }
    let points = point_target(clouds, normals, params.method);
    let target = clouds.coarse.unwrap_or(&points);
    let mut done: Option<IcpResult> = None;
    for (i, &d) in params.distances[..params.distances.len() - 1].iter().enumerate() {
        let (t, kernel_start) = done.as_ref().map_or((*init, params.kernel_start), |r| (r.transform, Some(r.kernel_scale)));
        let r = icp_to(clouds.src_down, target, &t, &IcpParams { distances: vec![d], kernel_start, ..params.clone() })?;
        if !r.stages.last().is_some_and(|s| keep(i, s)) {
            return Ok(Coarse::Abandoned);
        }
        done = Some(match done {
            Some(prev) => IcpResult { stages: prev.stages.into_iter().chain(r.stages).collect(), ..r },
            None => r,
        });
    }
    Ok(done.map_or(Coarse::NoStages, Coarse::Ran))
}

/// The target's points as ICP sees them: with their lazy normals for point-to-plane.
fn point_target<'a>(clouds: &Clouds<'a>, normals: &'a LazyNormals<'a>, method: IcpMethod) -> PointTarget<'a> {
    let normals = match method {
        IcpMethod::PointToPlane => TargetNormals::Lazy(normals),
        IcpMethod::PointToPoint => TargetNormals::None,
    };
    PointTarget { points: clouds.dst, tree: clouds.dst_tree, grids: clouds.dst_grids, normals }
}

/// The rest of the schedule after [`run_coarse`] (its result `coarse`, started from `init`).
pub fn run_fine(
    clouds: &Clouds<'_>,
    normals: &LazyNormals<'_>,
    map: Option<&PlaneMap>,
    init: &Matrix4<f64>,
    coarse: Option<IcpResult>,
    params: &IcpParams,
) -> Result<IcpResult> {
    if params.distances.is_empty() {
        return Err(RegistrationError::InvalidParameter("ICP distances must be positive numbers".into()));
    }
    // Each piece continues from the last one's transform and kernel scale.
    let with = |d: &[f64], kernel_start: Option<f64>| IcpParams { distances: d.to_vec(), kernel_start, ..params.clone() };
    let points = point_target(clouds, normals, params.method);
    let (t, start) = coarse.as_ref().map_or((*init, params.kernel_start), |r| (r.transform, Some(r.kernel_scale)));
    let (coarse, last) = match map {
        None => (coarse, icp_to(clouds.src, &points, &t, &with(&params.distances[params.distances.len() - 1..], start))?),
        Some(map) => {
            let mid = &params.distances[params.distances.len() - 1..];
            let sample = stride_sample(clouds.src, MID_SAMPLE_POINTS);
            let mut stages: Vec<_> = coarse.into_iter().flat_map(|r| r.stages).collect();
            let r = icp_to(&sample, &points, &t, &with(mid, start))?;
            stages.extend(r.stages);
            // The map stages converge on the sample first, so the last stage, on every source
            // point, starts settled and takes a few iterations instead of tens.
            let fine: Vec<f64> = MAP_DISTANCES_CELLS.iter().map(|c| c * map.cell()).collect();
            let target = MapWithPoints { map, points: &points };
            let r = icp_to(&sample, &target, &r.transform, &with(&fine, Some(r.kernel_scale)))?;
            stages.extend(r.stages);
            let last = icp_to(clouds.src, &target, &r.transform, &with(&fine[fine.len() - 1..], Some(r.kernel_scale)))?;
            (Some(IcpResult { stages, ..r }), last)
        }
    };
    let stages = coarse.into_iter().flat_map(|r| r.stages).chain(last.stages.iter().copied()).collect();
    Ok(IcpResult { stages, ..last })
}
