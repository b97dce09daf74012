//! Iterative closest point, fine registration on the full clouds.
//!
//! Each iteration: every source point (moved by the current estimate) looks up its nearest target
//! point in parallel (rayon over the k-d tree); pairs farther than the current maximum correspondence
//! distance are dropped; the rest are weighted by the robust kernel and one step is solved —
//! point-to-plane (Gauss–Newton on the target normals) or point-to-point (weighted Umeyama). The
//! distance follows a **coarse-to-fine schedule**: each entry of `distances` runs until the
//! convergence criteria hold, then the next, smaller one starts from there. A start a metre off
//! converges because the first distance sees a metre; the last one sets the accuracy, because far
//! pairs no longer pull.
//!
//! The kernel's scale is by default measured from the residuals ([`KernelScale::Adaptive`],
//! [`crate::residual_scale`]): a few robust σ of the previous iteration's residuals, never more
//! than `kernel_ratio` × the stage's distance, carried from stage to stage. A fixed scale of the
//! distance ([`KernelScale::Distance`]) lets pairs on the wrong surface pull with nearly full
//! weight until the last stage, which tilted sparse-target registrations by tenths of a degree.
//!
//! Stopping (as Open3D's `ICPConvergenceCriteria`, whose "relative" tolerances are absolute changes):
//! a stage ends when fitness and inlier RMSE of the correspondence set both change by less than their
//! tolerance, or the step is below [`STEP_ROTATION`] and [`STEP_TRANSLATION`] × distance (the
//! fitness test alone rarely fires on large clouds, where one point crossing the threshold changes
//! fitness by more than 1e-6), or after `max_iterations`.

use nalgebra::{Matrix4, Point3, Vector3};
use rayon::prelude::*;

use crate::error::{RegistrationError, Result};
use crate::estimation::{weighted_rigid, PlaneSystem};
use crate::pose::{rotation_angle, transform_point};
use crate::normals::LazyNormals;
use crate::residual_scale::{KernelScale, ResidualHistogram};
use crate::robust_kernel::RobustKernel;
use crate::search::{KdTree, NearGrid, PlaneMap};

/// The error metric minimised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IcpMethod {
    /// Point-to-plane (needs target normals); the default.
    PointToPlane,
    /// Point-to-point.
    PointToPoint,
}

/// When a stage stops (defaults as Open3D: 1e-6, 1e-6, 30).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConvergenceCriteria {
    /// Stop when fitness changes by less than this.
    pub relative_fitness: f64,
    /// Stop when inlier RMSE changes by less than this (metres).
    pub relative_rmse: f64,
    /// Most iterations per stage.
    pub max_iterations: usize,
}

impl Default for ConvergenceCriteria {
    fn default() -> Self {
        ConvergenceCriteria { relative_fitness: 1e-6, relative_rmse: 1e-6, max_iterations: 30 }
    }
}

/// ICP options.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpParams {
    /// Error metric (default point-to-plane).
    pub method: IcpMethod,
    /// Maximum correspondence distances, coarse to fine, metres (default `[2.0, 1.0, 0.5, 0.25]`; the
    /// pipeline uses 4, 2, 1 and 0.5 voxels).
    pub distances: Vec<f64>,
    /// Robust kernel; its scale is replaced as `kernel_scale` says (default Tukey).
    pub kernel: RobustKernel,
    /// Kernel scale relative to the stage's distance: the scale itself with
    /// [`KernelScale::Distance`], its upper bound with [`KernelScale::Adaptive`] (default 1.0).
    pub kernel_ratio: f64,
    /// How the kernel's scale is set (default adaptive, Tukey's 4.685 σ).
    pub kernel_scale: KernelScale,
    /// The adaptive scale the first iteration starts from (metres; capped by the first stage's
    /// bound): [`IcpResult::kernel_scale`] of the run this one continues, when a schedule runs in
    /// pieces. `None`: the bound.
    pub kernel_start: Option<f64>,
    /// Per-stage stopping rule.
    pub criteria: ConvergenceCriteria,
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            method: IcpMethod::PointToPlane,
            distances: vec![2.0, 1.0, 0.5, 0.25],
            kernel: RobustKernel::Tukey(1.0),
            kernel_ratio: 1.0,
            kernel_scale: KernelScale::default(),
            kernel_start: None,
            criteria: ConvergenceCriteria::default(),
        }
    }
}

/// A stage also ends when a step rotates by less than this (radians, 0.0057°)...
pub const STEP_ROTATION: f64 = 1e-4;
/// ...and translates by less than this fraction of the stage's distance (1e-3 × 0.25 m = 0.25 mm):
/// far below the accuracy any of our data support, and each further iteration is a full pass of
/// nearest-neighbour searches over the source.
pub const STEP_TRANSLATION: f64 = 1e-3;

/// Fewest source points one parallel job of an iteration gets; below it an iteration runs on the
/// calling thread without touching the thread pool. A few thousand correspondence searches take
/// ~0.1-1 ms, against tens of microseconds to wake a pool thread and hand it the job (far more when
/// it has been descheduled on a loaded machine), once per iteration: the bunny's 400 points ran 40
/// iterations in 12-20 ms.
pub const PARALLEL_CHUNK: usize = 2048;

/// What one stage of the schedule did.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct IcpStage {
    /// Maximum correspondence distance, metres.
    pub distance: f64,
    /// Iterations run.
    pub iterations: usize,
    /// True when the criteria stopped it, or it reached the cap with a last step within 3× the step
    /// tolerances (settled).
    pub converged: bool,
    /// Share of source points with a correspondence at the end.
    pub fitness: f64,
    /// RMS correspondence distance at the end, metres.
    pub inlier_rmse: f64,
}

/// ICP outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// Final transform taking source points onto the target.
    pub transform: Matrix4<f64>,
    /// One entry per schedule stage.
    pub stages: Vec<IcpStage>,
    /// Conditioning of the last point-to-plane system (smallest/largest scaled eigenvalue; 1 for
    /// point-to-point, where it is not computed). Near 0: some motion is unconstrained.
    pub conditioning: f64,
    /// The kernel scale the next iteration would have used, metres (see [`IcpParams::kernel_start`]).
    pub kernel_scale: f64,
}

impl IcpResult {
    /// True when the last stage ended by the criteria.
    pub fn converged(&self) -> bool {
        self.stages.last().is_some_and(|s| s.converged)
    }
}

/// What ICP aligns a source to: for a moved source point, the target point and normal it
/// corresponds to within a distance. [`PointTarget`] (the target's own points through a k-d tree)
/// and [`MapWithPoints`] (a fine voxel map of local planes, the points where it has none)
/// implement it.
pub trait IcpTarget: Sync {
    /// The correspondence of `q`, if one lies within `max_distance`.
    fn correspond(&self, q: &Point3<f64>, max_distance: f64) -> Option<Correspondence>;
    /// True when every correspondence carries a normal (point-to-plane can run).
    fn has_normals(&self) -> bool;
}

/// A target point (or plane point) and its normal (zero when it has none: skipped by
/// point-to-plane), with the squared distance that fitness and RMSE are counted on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// The target point, or the point of the target plane.
    pub point: Point3<f64>,
    /// Its unit normal, or zero.
    pub normal: Vector3<f64>,
    /// Squared distance from the query: to the point for [`PointTarget`], to the plane for a
    /// [`PlaneMap`] plane.
    pub dist_sq: f64,
}

/// The target's own points: nearest neighbour by a grid built for the query's distance where one is
/// given, by k-d tree otherwise, with their normals.
pub struct PointTarget<'a> {
    /// The target points the tree was built over.
    pub points: &'a [Point3<f64>],
    /// Their k-d tree.
    pub tree: &'a KdTree,
    /// Grids over the same points (any number, any order): a query at distance d uses one built for a
    /// radius in [d, 2 d] (see [`NearGrid`]), the tree when none is.
    pub grids: &'a [NearGrid],
    /// Their normals.
    pub normals: TargetNormals<'a>,
}

/// Where a [`PointTarget`]'s normals come from.
#[derive(Clone, Copy)]
pub enum TargetNormals<'a> {
    /// None: point-to-point only.
    None,
    /// One per point, computed beforehand.
    Given(&'a [Vector3<f64>]),
    /// Computed on first use ([`LazyNormals`]).
    Lazy(&'a LazyNormals<'a>),
}

impl IcpTarget for PointTarget<'_> {
    #[inline]
    fn correspond(&self, q: &Point3<f64>, max_distance: f64) -> Option<Correspondence> {
        let grid = self.grids.iter().find(|g| (max_distance..=2.0 * max_distance).contains(&g.radius()));
        let n = match grid {
            Some(g) => g.nearest_within(q, max_distance)?,
            None => self.tree.nearest_within(q, max_distance)?,
        };
        let normal = match self.normals {
            TargetNormals::None => Vector3::zeros(),
            TargetNormals::Given(nrm) => nrm[n.index],
            TargetNormals::Lazy(lazy) => lazy.get(n.index),
        };
        Some(Correspondence { point: self.points[n.index], normal, dist_sq: n.dist_sq })
    }

    fn has_normals(&self) -> bool {
        match self.normals {
            TargetNormals::None => false,
            TargetNormals::Given(n) => n.len() == self.points.len(),
            TargetNormals::Lazy(n) => n.len() == self.points.len(),
        }
    }
}

/// A plane map backed by the target's points: the plane of the query's cell where it has one
/// (noise averaged over its block), the nearest target point with its normal elsewhere (sparse
/// surfaces, cells without a plane).
pub struct MapWithPoints<'a> {
    /// The map.
    pub map: &'a PlaneMap,
    /// The target's points, asked where the map has no plane.
    pub points: &'a PointTarget<'a>,
}

impl IcpTarget for MapWithPoints<'_> {
    #[inline]
    fn correspond(&self, q: &Point3<f64>, max_distance: f64) -> Option<Correspondence> {
        match self.map.plane_of(q) {
            Some(m) if m.dist_sq <= max_distance * max_distance => {
                Some(Correspondence { point: m.plane.point, normal: m.plane.normal, dist_sq: m.dist_sq })
            }
            Some(_) => None,
            None => self.points.correspond(q, max_distance),
        }
    }

    fn has_normals(&self) -> bool {
        self.points.has_normals()
    }
}

/// Runs ICP from `init` against the target's points. `dst_normals` is required for point-to-plane
/// (same length as the tree's points; zero normals are skipped).
pub fn icp(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    dst_tree: &KdTree,
    dst_normals: Option<&[Vector3<f64>]>,
    init: &Matrix4<f64>,
    params: &IcpParams,
) -> Result<IcpResult> {
    if src.len() < 6 || dst.len() < 6 {
        return Err(RegistrationError::InvalidInput(format!("ICP needs at least 6 points per cloud, got {} and {}", src.len(), dst.len())));
    }
    if params.method == IcpMethod::PointToPlane && !dst_normals.is_some_and(|n| n.len() == dst.len()) {
        return Err(RegistrationError::InvalidParameter("point-to-plane ICP needs one normal per target point".into()));
    }
    let normals = dst_normals.map_or(TargetNormals::None, TargetNormals::Given);
    icp_to(src, &PointTarget { points: dst, tree: dst_tree, grids: &[], normals }, init, params)
}

/// Runs ICP from `init` against any [`IcpTarget`]. Point-to-point uses the correspondences'
/// points only; against a [`PlaneMap`] those are plane centres, so point-to-plane is the metric to
/// use there.
pub fn icp_to(src: &[Point3<f64>], target: &impl IcpTarget, init: &Matrix4<f64>, params: &IcpParams) -> Result<IcpResult> {
    if src.len() < 6 {
        return Err(RegistrationError::InvalidInput(format!("ICP needs at least 6 source points, got {}", src.len())));
    }
    if params.distances.is_empty() || params.distances.iter().any(|d| !(d.is_finite() && *d > 0.0)) {
        return Err(RegistrationError::InvalidParameter("ICP distances must be positive numbers".into()));
    }
    if params.criteria.max_iterations == 0 {
        return Err(RegistrationError::InvalidParameter("ICP max_iterations must be at least 1".into()));
    }
    if let KernelScale::Adaptive { sigmas } = params.kernel_scale {
        if !(sigmas.is_finite() && sigmas > 0.0) {
            return Err(RegistrationError::InvalidParameter(format!("ICP's adaptive kernel needs a positive number of sigmas, got {sigmas}")));
        }
    }
    if params.kernel_start.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
        return Err(RegistrationError::InvalidParameter("ICP's starting kernel scale must be a positive number of metres".into()));
    }
    if params.method == IcpMethod::PointToPlane && !target.has_normals() {
        return Err(RegistrationError::InvalidParameter("point-to-plane ICP needs one normal per target point".into()));
    }
    let mut t = *init;
    let mut stages = Vec::new();
    let mut conditioning = 1.0;
    let mut scale = params.kernel_start;
    for &dist in &params.distances {
        let bound = params.kernel_ratio * dist;
        let mut kernel_scale = scale.map_or(bound, |s| s.min(bound));
        let (mut prev_fit, mut prev_rmse) = (-1.0, -1.0);
        let mut stage = IcpStage { distance: dist, iterations: 0, converged: false, fitness: 0.0, inlier_rmse: 0.0 };
        let mut last_step = (f64::INFINITY, f64::INFINITY);
        for _ in 0..params.criteria.max_iterations {
            let kernel = params.kernel.with_scale(kernel_scale);
            let (pairs, system) = match params.method {
                IcpMethod::PointToPlane => (Vec::new(), Some(plane_system(src, target, &t, dist, &kernel))),
                IcpMethod::PointToPoint => (correspondences(src, target, &t, dist), None),
            };
            let (count, sum_sq) = match &system {
                Some(s) => (s.count, s.sum_sq),
                None => (pairs.len(), pairs.iter().map(|x| x.1.dist_sq).sum::<f64>()),
            };
            if let KernelScale::Adaptive { sigmas } = params.kernel_scale {
                kernel_scale = match &system {
                    Some(s) => s.residuals.kernel_scale(sigmas, bound),
                    None => {
                        let mut h = ResidualHistogram::new(dist);
                        pairs.iter().for_each(|x| h.add(x.1.dist_sq.sqrt()));
                        h.kernel_scale(sigmas, bound)
                    }
                };
            }
            let fit = count as f64 / src.len() as f64;
            let rmse = if count == 0 { 0.0 } else { (sum_sq / count as f64).sqrt() };
            stage.fitness = fit;
            stage.inlier_rmse = rmse;
            if (fit - prev_fit).abs() < params.criteria.relative_fitness && (rmse - prev_rmse).abs() < params.criteria.relative_rmse {
                stage.converged = true;
                break;
            }
            prev_fit = fit;
            prev_rmse = rmse;
            stage.iterations += 1;
            let delta = match system {
                Some(IterationSums { system, .. }) => match system.solve() {
                    Some(s) => {
                        conditioning = s.conditioning;
                        s.delta.to_homogeneous()
                    }
                    None => {
                        // Singular normal equations: some motion is unconstrained.
                        conditioning = 0.0;
                        break;
                    }
                },
                None => {
                    let terms = pairs.iter().map(|&(q, c)| (q, c.point, kernel.weight(c.dist_sq.sqrt())));
                    match weighted_rigid(terms) {
                        Some(s) => s.to_matrix(),
                        None => break,
                    }
                }
            };
            t = delta * t;
            let ang = rotation_angle(&delta.fixed_view::<3, 3>(0, 0).into_owned());
            let tr = delta.fixed_view::<3, 1>(0, 3).norm();
            last_step = (ang, tr);
            if ang < STEP_ROTATION && tr < STEP_TRANSLATION * dist {
                stage.converged = true;
                break;
            }
        }
        // At the cap, a stage whose last step was within 3× the step tolerances has settled (it is
        // trading a few boundary points back and forth), which we count as converged.
        if !stage.converged && last_step.0 < 3.0 * STEP_ROTATION && last_step.1 < 3.0 * STEP_TRANSLATION * dist {
            stage.converged = true;
        }
        stages.push(stage);
        scale = Some(kernel_scale);
    }
    let kernel_scale = scale.unwrap_or(params.kernel_ratio * params.distances[params.distances.len() - 1]);
    Ok(IcpResult { transform: t, stages, conditioning, kernel_scale })
}

/// Every source point moved by `t` with its correspondence within `dist` (point-to-point needs them
/// all at once for its closed form).
fn correspondences(src: &[Point3<f64>], target: &impl IcpTarget, t: &Matrix4<f64>, dist: f64) -> Vec<(Point3<f64>, Correspondence)> {
    let pair = |p: &Point3<f64>| {
        let q = transform_point(t, p);
        Some((q, target.correspond(&q, dist)?))
    };
    match src.len() < PARALLEL_CHUNK {
        true => src.iter().filter_map(pair).collect(),
        false => src.par_iter().with_min_len(PARALLEL_CHUNK).filter_map(pair).collect(),
    }
}

/// What one point-to-plane iteration sums over its correspondences.
struct IterationSums {
    /// The weighted normal equations.
    system: PlaneSystem,
    /// Correspondences within the distance.
    count: usize,
    /// Sum of their squared distances.
    sum_sq: f64,
    /// Their point-to-plane residuals, for the next iteration's kernel scale.
    residuals: ResidualHistogram,
}

impl IterationSums {
    fn merge(self, other: IterationSums) -> IterationSums {
        IterationSums {
            system: self.system.merge(&other.system),
            count: self.count + other.count,
            sum_sq: self.sum_sq + other.sum_sq,
            residuals: self.residuals.merge(&other.residuals),
        }
    }
}

/// The point-to-plane system of one iteration with its counts and residuals, summed per chunk of
/// [`PARALLEL_CHUNK`] source points and merged in chunk order: no correspondence list is held (at
/// 18 M source points it would take 1.5 GB per iteration), and the sums do not depend on the
/// thread count or on how the pool shared out the work. Each chunk sums into one set of sums in
/// place: a fold that hands them from point to point copied the 400-byte system at every
/// correspondence.
fn plane_system(src: &[Point3<f64>], target: &impl IcpTarget, t: &Matrix4<f64>, dist: f64, kernel: &RobustKernel) -> IterationSums {
    let reference = transform_point(t, &src[0]);
    let empty = || IterationSums { system: PlaneSystem::new(reference), count: 0, sum_sq: 0.0, residuals: ResidualHistogram::new(dist) };
    let sum_chunk = |chunk: &[Point3<f64>]| {
        let mut sums = empty();
        for p in chunk {
            let q = transform_point(t, p);
            let Some(c) = target.correspond(&q, dist) else { continue };
            // A correspondence without a normal counts for fitness but cannot pull.
            if c.normal != Vector3::zeros() {
                let r = c.normal.dot(&(q - c.point));
                sums.system.add(&q, &c.point, &c.normal, kernel.weight(r));
                sums.residuals.add(r);
            }
            sums.count += 1;
            sums.sum_sq += c.dist_sq;
        }
        sums
    };
    if src.len() < PARALLEL_CHUNK {
        return sum_chunk(src);
    }
    let chunks: Vec<IterationSums> = src.par_chunks(PARALLEL_CHUNK).map(sum_chunk).collect();
    chunks.into_iter().fold(empty(), IterationSums::merge)
}
