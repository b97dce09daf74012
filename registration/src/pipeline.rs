//! The whole registration in one call: [`align`] with [`Settings`].
//!
//! Stages (each also usable on its own from its module):
//! 1. **prepare** — validate both clouds (non-empty, finite, not all identical), apply the initial
//!    transform to the source, and move both to a local origin (the target's centroid) so every
//!    later computation works on small numbers; UTM and ECEF inputs lose nothing.
//! 2. **voxel** — centroid per voxel ([`crate::voxel`]); the voxel is fixed or chosen by
//!    [`auto_voxel`].
//! 3. **neighbours** — one search per downsampled cloud, ≤100 neighbours within 5 voxels (the
//!    larger of the next two stages' neighbourhoods), from which both take theirs exactly
//!    ([`crate::search::Neighbourhoods`]).
//! 4. **normals** — PCA over ≤30 neighbours within 2 voxels ([`crate::normals`]).
//! 5. **fpfh** — 33-bin FPFH within 5 voxels, ≤100 neighbours ([`crate::features`]).
//! 6. **match** — mutual nearest descriptors, gated by the prior ([`crate::correspondence`]).
//! 7. **ransac** — 3-point RANSAC, inlier distance 1.5 voxels, prior-checked ([`crate::ransac`]).
//! 8. **icp** — point-to-plane ICP, distances 4 → 2 → 1 → ½ voxel, a Tukey kernel scaled from the
//!    residuals ([`crate::residual_scale`]) ([`crate::icp`],
//!    schedule and targets in [`crate::fine`]): the coarse stages move the downsampled source against
//!    the downsampled target (the full target's points when fine registration uses a plane map);
//!    fine registration then moves **every source point**, against the target's points at ½ voxel
//!    ([`FineTarget::Points`]) or, for large targets, against a fine voxel map of local planes at
//!    0.3 and 0.15 m ([`FineTarget::PlaneMap`], cells ≤ 0.1 m). If global registration found
//!    nothing, or its ICP ends worse than ICP from the initial transform, the better of the two is
//!    kept.
//! 9. **evaluate** — fitness and inlier RMSE of the full source at each threshold
//!    ([`crate::metrics`]), then the verdict ([`Convergence`]).
//!
//! The settings follow Open3D's tutorial pipeline (voxel multiples 2, 5, 1.5), so the comparison
//! with it is like for like; what differs is the prior, the scoring inside RANSAC and the ICP
//! schedule.

use std::time::Instant;

use nalgebra::{Matrix4, Point3, Translation3, Vector3};

use crate::correspondence::matching::Gate;
use crate::correspondence::{match_features, MatchParams};
use crate::error::{RegistrationError, Result};
use crate::features::{compute_fpfh, FpfhParams};
use crate::fine::{lazy_normals, near_grids, run as run_icp, run_coarse_while, run_fine, Clouds, Coarse, FineTarget, COARSE_TARGET_MIN_THINNING};
use crate::icp::{ConvergenceCriteria, IcpMethod, IcpParams, IcpResult, IcpStage, PointTarget, TargetNormals};
use crate::metrics::{evaluate_thresholds, Evaluation};
use crate::normals::{estimate_normals, estimate_normals_with, NormalParams, Orientation};
use crate::pose::{transform_point, Prior};
use crate::ransac::{ransac, PriorCheck, RansacParams};
use crate::residual_scale::KernelScale;
use crate::robust_kernel::RobustKernel;
use crate::search::{KdTree, Neighbourhoods, PlaneMap};
use crate::voxel::voxel_downsample;

/// The voxel size: fixed, or chosen from the clouds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VoxelSize {
    /// Metres.
    Fixed(f64),
    /// Chosen by [`auto_voxel`] (the default).
    Auto,
}

/// Everything [`align`] can be told; `Default` is Open3D's tutorial pipeline plus our ICP schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Voxel size (default auto).
    pub voxel: VoxelSize,
    /// Initial transform, source → target (default identity). The result includes it.
    pub init: Matrix4<f64>,
    /// Bounds on the correction to `init` (default unbounded).
    pub prior: Prior,
    /// Thresholds for the reported fitness and RMSE (default 1, 2, 3 × voxel).
    pub thresholds: Option<Vec<f64>>,
    /// Normal radius in voxels (default 2, Open3D's tutorial), most neighbours 30.
    pub normal_radius_voxels: f64,
    /// FPFH radius in voxels (default 5, Open3D's tutorial), most neighbours 100.
    pub fpfh_radius_voxels: f64,
    /// RANSAC inlier distance in voxels (default 1.5, Open3D's tutorial).
    pub ransac_distance_voxels: f64,
    /// RANSAC iteration cap (default 100 000) and confidence (default 0.999).
    pub ransac_max_iterations: usize,
    /// RANSAC confidence (default 0.999).
    pub ransac_confidence: f64,
    /// Run the global stages (FPFH + RANSAC); false starts ICP from `init` (default true).
    pub global: bool,
    /// ICP metric (default point-to-plane).
    pub icp_method: IcpMethod,
    /// ICP distance schedule in voxels, coarse to fine (default 4, 2, 1, 0.5).
    pub icp_distances_voxels: Vec<f64>,
    /// ICP per-stage criteria (default 1e-6, 1e-6, 30).
    pub icp_criteria: ConvergenceCriteria,
    /// How ICP's Tukey kernel is scaled (default adaptive: 4.685 robust σ of the residuals, at most
    /// the stage's distance; [`crate::residual_scale`]).
    pub icp_kernel_scale: KernelScale,
    /// What fine registration aligns the source to (default [`FineTarget::Auto`]).
    pub fine: FineTarget,
    /// Fitness at one voxel below which the result is not trusted (default 0.2).
    pub min_fitness: f64,
    /// Point-to-plane conditioning below which the geometry is called degenerate (default 1e-3).
    pub min_conditioning: f64,
    /// Random seed of RANSAC (default 0).
    pub seed: u64,
    /// Descriptor pairs (source × target points after downsampling) from which the global stage
    /// runs at the coarse voxel first, and at the requested one only if that fails (default
    /// [`COARSE_FIRST_PAIRS`]; `None`: always at the requested voxel first). See [`align`].
    pub coarse_first_pairs: Option<usize>,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            voxel: VoxelSize::Auto,
            init: Matrix4::identity(),
            prior: Prior::default(),
            thresholds: None,
            normal_radius_voxels: 2.0,
            fpfh_radius_voxels: 5.0,
            ransac_distance_voxels: 1.5,
            ransac_max_iterations: 100_000,
            ransac_confidence: 0.999,
            global: true,
            icp_method: IcpMethod::PointToPlane,
            icp_distances_voxels: vec![4.0, 2.0, 1.0, 0.5],
            icp_criteria: ConvergenceCriteria::default(),
            icp_kernel_scale: KernelScale::default(),
            fine: FineTarget::Auto,
            min_fitness: 0.2,
            min_conditioning: 1e-3,
            seed: 0,
            coarse_first_pairs: Some(COARSE_FIRST_PAIRS),
        }
    }
}

impl Settings {
    /// Sets the voxel size.
    pub fn with_voxel(mut self, voxel: VoxelSize) -> Self {
        self.voxel = voxel;
        self
    }
    /// Sets the initial transform.
    pub fn with_init(mut self, init: Matrix4<f64>) -> Self {
        self.init = init;
        self
    }
    /// Sets the prior.
    pub fn with_prior(mut self, prior: Prior) -> Self {
        self.prior = prior;
        self
    }
    /// Sets the fine registration's target.
    pub fn with_fine(mut self, fine: FineTarget) -> Self {
        self.fine = fine;
        self
    }
    /// Sets the reported thresholds.
    pub fn with_thresholds(mut self, thresholds: Vec<f64>) -> Self {
        self.thresholds = Some(thresholds);
        self
    }

    fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(RegistrationError::InvalidParameter(m.into()));
        if let VoxelSize::Fixed(v) = self.voxel
            && !(v.is_finite() && v > 0.0)
        {
            return bad("voxel size must be a positive number");
        }
        if !self.init.iter().all(|v| v.is_finite()) {
            return bad("initial transform has a non-finite entry");
        }
        self.prior.validate()?;
        if let Some(t) = &self.thresholds
            && (t.is_empty() || t.iter().any(|d| !(d.is_finite() && *d > 0.0)))
        {
            return bad("thresholds must be positive numbers");
        }
        if self.icp_distances_voxels.is_empty() || self.icp_distances_voxels.iter().any(|d| !(d.is_finite() && *d > 0.0)) {
            return bad("ICP distances must be positive numbers");
        }
        if let FineTarget::PlaneMap(cell) = self.fine
            && !(cell.is_finite() && cell > 0.0)
        {
            return bad("plane-map cell must be a positive number");
        }
        if !(self.ransac_confidence > 0.0 && self.ransac_confidence < 1.0) {
            return bad("RANSAC confidence must lie in (0, 1)");
        }
        Ok(())
    }
}

/// How a registration ended. Only [`Convergence::Converged`] is a result to trust.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Convergence {
    /// ICP settled, enough of the source lies on the target, the geometry constrains all six degrees
    /// of freedom, and the answer respects the prior.
    Converged,
    /// ICP hit its iteration cap on the last stage.
    MaxIterations,
    /// Too little of the source lies on the target at one voxel (wrong answer or too little overlap).
    LowFitness,
    /// Some motion is unconstrained (a plane, a line, a featureless cloud): the answer is arbitrary
    /// along it.
    Degenerate,
    /// The best answer lies outside the prior.
    OutsidePrior,
}

impl Convergence {
    /// True only for [`Convergence::Converged`].
    pub fn is_converged(&self) -> bool {
        matches!(self, Convergence::Converged)
    }
}

/// Time and size of one stage.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StageReport {
    /// Stage name (`prepare`, `voxel`, `neighbours` (the one search of the downsampled clouds that
    /// normals and FPFH share), `normals`, `fpfh`, `match`, `ransac`, `icp_normals` (the fine
    /// target: the full target's k-d tree, and its plane map when fine registration uses one; the
    /// normals of target points are computed inside `icp`, as ICP first needs them), `icp`,
    /// `evaluate`).
    pub name: &'static str,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// Points (source, target) the stage worked on; for `match`, correspondences in both slots.
    pub points: [usize; 2],
}

/// What the global stage found.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GlobalReport {
    /// Feature correspondences after the mutual filter and the prior gate.
    pub correspondences: usize,
    /// RANSAC iterations run.
    pub iterations: usize,
    /// Correspondences within the inlier distance of the accepted hypothesis.
    pub inlier_correspondences: usize,
    /// Fitness of the hypothesis on the downsampled clouds.
    pub fitness: f64,
}

/// The answer of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationResult {
    /// T_target_source: maps source-file coordinates into target-file coordinates (`init` included).
    pub transform: Matrix4<f64>,
    /// Voxel size used, metres.
    pub voxel: f64,
    /// The verdict.
    pub convergence: Convergence,
    /// Fitness and inlier RMSE of the full source at each threshold.
    pub evaluations: Vec<Evaluation>,
    /// Per-stage timings and sizes, in order.
    pub stages: Vec<StageReport>,
    /// The global stage, when it ran and found a hypothesis.
    pub global: Option<GlobalReport>,
    /// ICP stages of the kept answer.
    pub icp: Vec<IcpStage>,
    /// Point-to-plane conditioning at the end (see [`crate::icp::IcpResult::conditioning`]).
    pub conditioning: f64,
    /// Which start the kept ICP came from: `"global"`, `"init"`, or `"coarse"` (the coarse-to-fine
    /// fallback: global registration at a coarser voxel, then ICP at the requested one).
    pub icp_start: &'static str,
}

/// Progress callback: stage name and overall fraction done in [0, 1].
pub type Progress<'a> = &'a mut dyn FnMut(&str, f64);

/// The voxel of `--voxel auto`: the larger of (a) the bounding-box diagonal of the smaller cloud
/// over 200, and (b) 1.5 × the median nearest-neighbour spacing of the sparser cloud (measured on
/// up to 2 000 points). (a) keeps FPFH neighbourhoods (5 voxels) at a few percent of the scene, the
/// scale at which they are distinctive; (b) keeps a voxel from being finer than the data, where
/// downsampling would do nothing and normals would be noise. On the test pairs it gives 0.55 m
/// (KITTI), 0.028 m (3DMatch), 0.41 m (SERC) and 0.0065 m (bunny).
pub fn auto_voxel(source: &[Point3<f64>], target: &[Point3<f64>]) -> Result<f64> {
    let diag = |pts: &[Point3<f64>]| {
        let mut min = Vector3::repeat(f64::INFINITY);
        let mut max = Vector3::repeat(f64::NEG_INFINITY);
        for p in pts {
            min = min.inf(&p.coords);
            max = max.sup(&p.coords);
        }
        (max - min).norm()
    };
    let spacing = |pts: &[Point3<f64>]| -> f64 {
        let tree = KdTree::new(pts);
        let step = (pts.len() / 2000).max(1);
        let mut d: Vec<f64> = pts
            .iter()
            .step_by(step)
            .filter_map(|p| tree.knn(p, 2).get(1).map(|n| n.dist_sq.sqrt()))
            .filter(|d| *d > 0.0)
            .collect();
        if d.is_empty() {
            return 0.0;
        }
        let mid = d.len() / 2;
        *d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1
    };
    let extent = diag(source).min(diag(target));
    let sp = spacing(source).max(spacing(target));
    let v = (extent / 200.0).max(1.5 * sp);
    if !(v.is_finite() && v > 0.0) {
        return Err(RegistrationError::InvalidInput("cannot choose a voxel: the clouds have no extent".into()));
    }
    Ok(v)
}

/// Fewest points a downsampled cloud may keep for the pipeline to run.
pub const MIN_DOWNSAMPLED: usize = 10;

/// Registers `source` onto `target`. See the module docs for the stages.
///
/// Errors when an input cannot be registered at all (empty, non-finite, all points identical, a
/// voxel that leaves fewer than [`MIN_DOWNSAMPLED`] points); a run that completes returns a result
/// whose [`Convergence`] says whether to trust it.
///
/// **Coarse-to-fine fallback.** When the run at the requested voxel ends without converging, and a
/// voxel [`COARSE_FACTOR`] times larger still leaves enough points, the global stage is run again at
/// that coarser voxel (FPFH is more distinctive at a larger scale, where a fine voxel sees only bark
/// and leaves), and its answer refined by ICP at the requested voxel; if that refinement does not
/// converge, the coarse answer is returned (its `voxel` says which). The fallback's answer is kept
/// only if it converges and respects the prior; its stages are appended to the stage list.
///
/// **Coarse first for very large clouds.** When the downsampled clouds give at least
/// [`Settings::coarse_first_pairs`] descriptor pairs, the order is reversed: the coarse global stage,
/// which costs a fraction of the fine one, runs first and its answer is refined at the requested
/// voxel as above; only if it does not converge does the global stage run at the requested voxel.
/// The fine stage's matching grows with the product of the clouds' sizes (10 s of the 13 s of a
/// TLS station at 0.1 m), and at those sizes its features are the least distinctive: on the
/// synthetic station none of its 6 513 mutual matches is true, and the answer came from the
/// fallback anyway.
pub fn align(source: &[Point3<f64>], target: &[Point3<f64>], settings: &Settings, progress: Progress<'_>) -> Result<RegistrationResult> {
    let first = match align_once(source, target, settings, settings.coarse_first_pairs, progress)? {
        Once::Done(first) => first,
        Once::Large { voxel, stages } => {
            if let Some(kept) = coarse_to_fine(source, target, settings, voxel, stages.clone(), progress)? {
                return Ok(kept);
            }
            // The coarse stage found nothing it could trust: the fine global stage after all.
            let Once::Done(mut fine) = align_once(source, target, settings, None, progress)? else {
                unreachable!("align_once defers the global stage only when asked to")
            };
            fine.stages = stages.into_iter().chain(fine.stages).collect();
            return Ok(fine);
        }
    };
    if first.convergence.is_converged() || !settings.global {
        return Ok(first);
    }
    let stages = first.stages.clone();
    Ok(coarse_to_fine(source, target, settings, first.voxel, stages, &mut |_, _| {})?.unwrap_or(first))
}

/// The global stage at [`COARSE_FACTOR`] × `voxel`, refined by ICP at `voxel`, with the stages run
/// so far (`stages`) first in its stage list; `None` when it does not converge within the prior.
/// `progress` sees the coarse pass from 5 to 60 % and the refinement from 60 to 100 %.
fn coarse_to_fine(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    settings: &Settings,
    voxel: f64,
    mut stages: Vec<StageReport>,
    progress: Progress<'_>,
) -> Result<Option<RegistrationResult>> {
    let coarse_settings = Settings { voxel: VoxelSize::Fixed(voxel * COARSE_FACTOR), coarse_first_pairs: None, ..settings.clone() };
    let coarse = match align_once(source, target, &coarse_settings, None, &mut |stage, f| progress(stage, (0.05 + 0.55 * f).min(0.6))) {
        Ok(Once::Done(coarse)) if coarse.convergence.is_converged() => coarse,
        _ => return Ok(None),
    };
    let fine_settings = Settings {
        voxel: VoxelSize::Fixed(voxel),
        init: coarse.transform,
        prior: Prior::default(),
        global: false,
        ..settings.clone()
    };
    // The user's prior, checked in target coordinates: correction = T · init⁻¹ about init·centroid.
    let Some(init_inv) = settings.init.try_inverse() else { return Ok(None) };
    let c = transform_point(&settings.init, &centroid(source));
    let admitted = |t: &Matrix4<f64>| settings.prior.admits(&(t * init_inv), &c);
    if !admitted(&coarse.transform) {
        return Ok(None);
    }
    stages.extend(coarse.stages.iter().map(|s| StageReport { name: coarse_name(s.name), ..s.clone() }));
    // Refine at the requested voxel; if that does not converge (data noisier than the fine voxel:
    // SERC's airborne-vs-drone pair fits only 15 % of points within 0.1 m even at the ground truth),
    // the coarse answer stands, reported at its own voxel.
    let mut kept = match align_once(source, target, &fine_settings, None, &mut |stage, f| progress(stage, 0.6 + 0.4 * f)) {
        Ok(Once::Done(fine)) if fine.convergence.is_converged() && admitted(&fine.transform) => {
            stages.extend(fine.stages.iter().cloned());
            RegistrationResult { global: coarse.global.clone(), ..fine }
        }
        _ => coarse,
    };
    kept.stages = stages;
    kept.icp_start = "coarse";
    progress("done", 1.0);
    Ok(Some(kept))
}

/// Default of [`Settings::coarse_first_pairs`]: 2³³ (8.6·10⁹) descriptor pairs, several seconds of
/// exact matching on two cores (the synthetic TLS station at 0.1 m: 2.2·10¹⁰ pairs, 10 s). Below
/// it (SERC at 0.1 m: 1.8·10⁹ pairs, 1.5 s) trying the requested voxel first costs little.
pub const COARSE_FIRST_PAIRS: usize = 1 << 33;

/// What one pass of the pipeline ended with.
enum Once {
    Done(RegistrationResult),
    /// The global stage was not run: the downsampled clouds at `voxel` reached the pair count it
    /// was told to defer at. `stages` are those run (prepare, voxel).
    Large { voxel: f64, stages: Vec<StageReport> },
}

/// How much coarser the fallback's voxel is.
pub const COARSE_FACTOR: f64 = 5.0;

fn coarse_name(name: &'static str) -> &'static str {
    match name {
        "prepare" => "coarse_prepare",
        "voxel" => "coarse_voxel",
        "neighbours" => "coarse_neighbours",
        "normals" => "coarse_normals",
        "fpfh" => "coarse_fpfh",
        "match" => "coarse_match",
        "ransac" => "coarse_ransac",
        "icp_normals" => "coarse_icp_normals",
        "icp" => "coarse_icp",
        "evaluate" => "coarse_evaluate",
        other => other,
    }
}

/// One pass of the stages; with `defer_from`, stops after downsampling when the global stage would
/// match at least that many descriptor pairs ([`Once::Large`]).
fn align_once(source: &[Point3<f64>], target: &[Point3<f64>], settings: &Settings, defer_from: Option<usize>, progress: Progress<'_>) -> Result<Once> {
    settings.validate()?;
    let mut stages = Vec::new();
    let mut clock = Instant::now();
    let mut lap = |name: &'static str, points: [usize; 2], stages: &mut Vec<StageReport>| {
        let now = Instant::now();
        stages.push(StageReport { name, seconds: (now - clock).as_secs_f64(), points });
        clock = now;
    };
    progress("prepare", 0.0);
    check_cloud("source", source)?;
    check_cloud("target", target)?;
    // Local frame: origin at the target centroid.
    let origin = centroid(target);
    let src: Vec<Point3<f64>> = source.iter().map(|p| Point3::from(transform_point(&settings.init, p) - origin)).collect();
    let dst: Vec<Point3<f64>> = target.iter().map(|p| Point3::from(p - origin)).collect();
    let src_centroid = centroid(&src);
    lap("prepare", [src.len(), dst.len()], &mut stages);

    let voxel = match settings.voxel {
        VoxelSize::Fixed(v) => v,
        VoxelSize::Auto => auto_voxel(&src, &dst)?,
    };
    progress("voxel", 0.05);
    let src_down = voxel_downsample(&src, voxel)?;
    let dst_down = voxel_downsample(&dst, voxel)?;
    for (name, n, full) in [("source", src_down.len(), &src), ("target", dst_down.len(), &dst)] {
        if n < MIN_DOWNSAMPLED {
            let b = bounds_extent(full);
            return Err(RegistrationError::InvalidParameter(format!(
                "voxel {voxel} m leaves only {n} point(s) of the {name} (extent {:.3} x {:.3} x {:.3} m); use a smaller voxel",
                b.x, b.y, b.z
            )));
        }
    }
    lap("voxel", [src_down.len(), dst_down.len()], &mut stages);
    if settings.global && defer_from.is_some_and(|pairs| src_down.len().saturating_mul(dst_down.len()) >= pairs) {
        return Ok(Once::Large { voxel, stages });
    }

    let dst_down_tree = KdTree::new(&dst_down);
    let np = NormalParams { radius: settings.normal_radius_voxels * voxel, max_nn: 30, orientation: Orientation::AboveCentroid };
    let mut dst_down_normals = None;
    let mut global = None;
    let mut global_t = None;
    if settings.global {
        // One neighbour search per cloud serves both normals and FPFH (see `search::Neighbourhoods`).
        progress("neighbours", 0.1);
        let fp = FpfhParams { radius: settings.fpfh_radius_voxels * voxel, max_nn: 100 };
        let (radius, max_nn) = (np.radius.max(fp.radius), np.max_nn.max(3).max(fp.max_nn));
        let src_nb = Neighbourhoods::new(&src_down, radius, max_nn)?;
        let dst_nb = Neighbourhoods::new(&dst_down, radius, max_nn)?;
        lap("neighbours", [src_down.len(), dst_down.len()], &mut stages);

        progress("normals", 0.15);
        let src_n = estimate_normals_with(&src_down, &src_nb, &np)?;
        let dst_n = estimate_normals_with(&dst_down, &dst_nb, &np)?;
        lap("normals", [src_down.len(), dst_down.len()], &mut stages);

        progress("fpfh", 0.2);
        let src_f = compute_fpfh(&src_down, &src_n, &src_nb, &fp)?;
        let dst_f = compute_fpfh(&dst_down, &dst_n, &dst_nb, &fp)?;
        lap("fpfh", [src_down.len(), dst_down.len()], &mut stages);

        progress("match", 0.35);
        let gate = (!settings.prior.is_unbounded()).then(|| Gate {
            prior: &settings.prior,
            source: &src_down,
            target: &dst_down,
            centroid: src_centroid,
        });
        let mp = MatchParams { gate_margin: 2.0 * voxel, ..MatchParams::default() };
        let corr = match_features(&src_f, &dst_f, &mp, gate.as_ref());
        lap("match", [corr.len(), corr.len()], &mut stages);

        progress("ransac", 0.45);
        let rp = RansacParams {
            max_correspondence_distance: settings.ransac_distance_voxels * voxel,
            max_iterations: settings.ransac_max_iterations,
            confidence: settings.ransac_confidence,
            seed: settings.seed,
            ..RansacParams::default()
        };
        let pc = PriorCheck { prior: settings.prior, centroid: src_centroid };
        let prior_check = (!settings.prior.is_unbounded()).then_some(&pc);
        if let Some(r) = ransac(&src_down, &dst_down, &dst_down_tree, &corr, &rp, prior_check) {
            global = Some(GlobalReport {
                correspondences: corr.len(),
                iterations: r.iterations,
                inlier_correspondences: r.inlier_correspondences,
                fitness: r.fitness,
            });
            global_t = Some(r.transform);
        }
        lap("ransac", [src_down.len(), dst_down.len()], &mut stages);
        dst_down_normals = Some(dst_n);
    }

    progress("icp", 0.6);
    let dst_tree = KdTree::new(&dst);
    let map = match settings.fine.map_cell(dst.len(), voxel, settings.icp_method) {
        Some(cell) => Some(PlaneMap::new(&dst, cell)?),
        None => None,
    };
    let icp_distances: Vec<f64> = settings.icp_distances_voxels.iter().map(|d| d * voxel).collect();
    let (coarse_distances, fine_distance) = icp_distances.split_at(icp_distances.len() - 1);
    // Fine registration against the target's points: the coarse stages run against the downsampled
    // target (see `fine`), with the normals the global stage computed for it, when downsampling
    // thinned the target enough to matter.
    let (down_normals, down_grids);
    let thinned = dst_down.len() * COARSE_TARGET_MIN_THINNING <= dst.len();
    let coarse = match map.is_none() && !coarse_distances.is_empty() && thinned {
        true => {
            down_normals = dst_down_normals.take().unwrap_or_else(|| estimate_normals(&dst_down, &dst_down_tree, &np));
            down_grids = near_grids(&dst_down, coarse_distances)?;
            let normals = match settings.icp_method {
                IcpMethod::PointToPlane => TargetNormals::Given(&down_normals),
                IcpMethod::PointToPoint => TargetNormals::None,
            };
            Some(PointTarget { points: &dst_down, tree: &dst_down_tree, grids: &down_grids, normals })
        }
        false => None,
    };
    let dst_grids = near_grids(&dst, if coarse.is_some() { fine_distance } else { &icp_distances })?;
    let clouds = Clouds { src: &src, src_down: &src_down, dst: &dst, dst_tree: &dst_tree, dst_grids: &dst_grids, coarse: coarse.as_ref() };
    let normals = lazy_normals(&clouds, settings.normal_radius_voxels * voxel);
    lap("icp_normals", [0, dst.len()], &mut stages);
    let params = IcpParams {
        method: settings.icp_method,
        distances: icp_distances,
        kernel: RobustKernel::Tukey(1.0),
        kernel_ratio: 1.0,
        kernel_scale: settings.icp_kernel_scale,
        kernel_start: None,
        criteria: settings.icp_criteria,
    };
    let score = |r: &IcpResult| r.stages.last().map_or(0.0, |s| s.fitness);
    let run = |t: &Matrix4<f64>| run_icp(&clouds, &normals, map.as_ref(), t, &params);
    let mut kept: (IcpResult, &'static str) = match global_t {
        Some(t) => (run(&t)?, "global"),
        None => (run(&Matrix4::identity())?, "init"),
    };
    // A global answer whose ICP ends poorly is checked against plain ICP from the initial transform.
    // Its coarse stages (on the downsampled source) run one at a time, and it is given up as soon as
    // one hits its iteration cap unsettled (a start still sliding towards some basin: 3DMatch's
    // identity, ~20° and 0.5 m off, runs 30 + 30 + 30 iterations without settling) or ends with no
    // more of the source on the target than the global start's did at that stage. On a partial
    // overlap (3DMatch keeps 38 % at ½ voxel) the check always runs; a start near the answer
    // settles within a few iterations per stage.
    if kept.1 == "global" && (score(&kept.0) < 0.5 || !kept.0.converged()) {
        let identity = Matrix4::identity();
        let ahead = |i: usize, s: &IcpStage| s.converged && kept.0.stages.get(i).is_none_or(|g| s.fitness > g.fitness);
        let alt_coarse = match run_coarse_while(&clouds, &normals, &identity, &params, ahead)? {
            Coarse::Ran(r) => Some(Some(r)),
            Coarse::NoStages => Some(None),
            Coarse::Abandoned => None,
        };
        if let Some(alt_coarse) = alt_coarse {
            let alt = run_fine(&clouds, &normals, map.as_ref(), &identity, alt_coarse, &params)?;
            if score(&alt) > score(&kept.0) && settings.prior.admits(&alt.transform, &src_centroid) {
                kept = (alt, "init");
            }
        }
    }
    let (icp_result, icp_start) = kept;
    lap("icp", [src.len(), dst.len()], &mut stages);

    progress("evaluate", 0.95);
    let thresholds = settings.thresholds.clone().unwrap_or_else(|| vec![voxel, 2.0 * voxel, 3.0 * voxel]);
    let local = icp_result.transform;
    let mut all = thresholds.clone();
    all.push(voxel);
    let mut evals = evaluate_thresholds(&src, &dst_tree, &local, &all);
    let at_voxel = evals.pop().map_or(0.0, |e| e.fitness);
    let convergence = if !settings.prior.admits(&local, &src_centroid) {
        Convergence::OutsidePrior
    } else if settings.icp_method == IcpMethod::PointToPlane && icp_result.conditioning < settings.min_conditioning {
        Convergence::Degenerate
    } else if at_voxel < settings.min_fitness {
        Convergence::LowFitness
    } else if !icp_result.converged() {
        Convergence::MaxIterations
    } else {
        Convergence::Converged
    };
    lap("evaluate", [src.len(), dst.len()], &mut stages);
    progress("done", 1.0);

    // Back to file coordinates: T = Tr(origin) · local · Tr(−origin) · init.
    let to = Translation3::from(origin.coords).to_homogeneous();
    let from = Translation3::from(-origin.coords).to_homogeneous();
    let transform = to * local * from * settings.init;
    Ok(Once::Done(RegistrationResult {
        transform,
        voxel,
        convergence,
        evaluations: evals,
        stages,
        global,
        icp: icp_result.stages,
        conditioning: icp_result.conditioning,
        icp_start,
    }))
}

fn check_cloud(name: &str, pts: &[Point3<f64>]) -> Result<()> {
    if pts.is_empty() {
        return Err(RegistrationError::InvalidInput(format!("the {name} cloud is empty")));
    }
    if let Some(i) = pts.iter().position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite())) {
        return Err(RegistrationError::InvalidInput(format!("the {name} cloud has a non-finite coordinate (point {i})")));
    }
    if pts.len() < MIN_DOWNSAMPLED {
        return Err(RegistrationError::InvalidInput(format!("the {name} cloud has {} points; at least {MIN_DOWNSAMPLED} are needed", pts.len())));
    }
    let e = bounds_extent(pts);
    if e.max() == 0.0 {
        return Err(RegistrationError::InvalidInput(format!("all points of the {name} cloud are identical")));
    }
    Ok(())
}

fn bounds_extent(pts: &[Point3<f64>]) -> Vector3<f64> {
    let mut min = Vector3::repeat(f64::INFINITY);
    let mut max = Vector3::repeat(f64::NEG_INFINITY);
    for p in pts {
        min = min.inf(&p.coords);
        max = max.sup(&p.coords);
    }
    max - min
}

/// Centroid, summed relative to the first point (exact for UTM-sized coordinates).
pub fn centroid(pts: &[Point3<f64>]) -> Point3<f64> {
    let Some(first) = pts.first() else { return Point3::origin() };
    let mut s = Vector3::zeros();
    for p in pts {
        s += p - first;
    }
    first + s / pts.len() as f64
}
