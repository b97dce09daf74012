//! How well fused 3D objects follow the truth: trajectory error and 3D identity metrics.
//!
//! Both streams are in the fused-objects format ([`crate::io::objects`]); the evaluation runs on the
//! hypotheses' clock. For each objects line at time `t` the truth is interpolated at `t`
//! (`sync.rs`: linear between the bracketing truth lines, only for ids present in both; lines outside
//! the truth's time span or across a truth gap longer than [`Eval3dConfig::max_gap_steps`] median
//! steps are skipped and counted). Then, per step:
//!
//! - **matching** is py-motmetrics' CLEAR matching ([`crate::mot_metrics`], shared with the 2D
//!   evaluation) on *squared* Euclidean distances gated at `gate²`, exactly what
//!   `mm.distances.norm2squared_matrix(objs, hyps, max_d2=gate²)` gives `MOTAccumulator.update`:
//!   keep last step's pairs still within the gate, then the maximum-cardinality, minimum
//!   Σ d² assignment of the rest. Distances are 3D by default (the position is the ground contact
//!   point, so a height error is an error); [`Eval3dConfig::planar`] uses x, y only. Classes do
//!   not constrain matching; [`Eval3dConfig::class`] restricts both sides to one class instead.
//!   Predicted and degraded hypotheses count like any other;
//! - **identity metrics**: MOTA = 1 − (FN + FP + IDSW) / GT, IDF1 from the global one-to-one id
//!   mapping maximising steps within the gate, ID switches and fragmentations as py-motmetrics
//!   counts them;
//! - **trajectory error (ATE)**, over the pairs matched above: the time-synchronised distance to
//!   the matched truth (mean, RMSE, median, p90, max; also horizontal mean), split into normal /
//!   predicted / degraded hypotheses and by true class; and the paper's variant, the distance to
//!   the nearest point of the matched true id's whole path (a polyline of its truth positions), which
//!   is never larger than the synchronised one.

mod ate;
mod sync;

use std::collections::{BTreeMap, HashMap};

use serde::Serialize;

pub use ate::AteStats;
pub(crate) use ate::percentile;

use crate::assignment::CostMatrix;
use crate::error::{Result, TrackingError};
use crate::io::objects::ObjectsLine;
use crate::mot_metrics::{Frame, MotSummary, clear, identity};
use sync::{Skip, TruthTimeline, distance, distance2};

/// Evaluation settings. `Default`: 1 m gate, 3D distances, every class, truth gaps bridged up to
/// 2 median truth steps, times within 1 µs treated as equal.
#[derive(Debug, Clone, PartialEq)]
pub struct Eval3dConfig {
    /// Largest distance at which a hypothesis can match a true object, metres. Default 1.0.
    pub gate: f64,
    /// Distances in the ground plane (x, y) instead of 3D. Default false.
    pub planar: bool,
    /// Evaluate only this class on both sides. Default `None` (all classes, matched regardless).
    pub class: Option<String>,
    /// Truth lines further apart than this many median truth steps are not interpolated across.
    /// Default 2.0.
    pub max_gap_steps: f64,
    /// Times closer than this are the same tick, seconds. Default 1e-6.
    pub tick_tolerance: f64,
}

impl Default for Eval3dConfig {
    fn default() -> Self {
        Eval3dConfig { gate: 1.0, planar: false, class: None, max_gap_steps: 2.0, tick_tolerance: 1e-6 }
    }
}

impl Eval3dConfig {
    /// With another gate (metres).
    pub fn with_gate(mut self, gate: f64) -> Self {
        self.gate = gate;
        self
    }

    /// With ground-plane distances.
    pub fn with_planar(mut self, planar: bool) -> Self {
        self.planar = planar;
        self
    }

    /// Restricted to one class.
    pub fn with_class(mut self, class: Option<String>) -> Self {
        self.class = class;
        self
    }

    fn validate(&self) -> Result<()> {
        // Squared gates beyond ~1e150 overflow; no site is that large.
        if !(self.gate.is_finite() && self.gate > 0.0 && self.gate < 1e100) {
            return Err(TrackingError::Input(format!("gate {} m must be a positive finite distance", self.gate)));
        }
        if !(self.max_gap_steps.is_finite() && self.max_gap_steps >= 1.0) {
            return Err(TrackingError::Input(format!("max_gap_steps {} must be finite and ≥ 1", self.max_gap_steps)));
        }
        if !(self.tick_tolerance.is_finite() && self.tick_tolerance >= 0.0) {
            return Err(TrackingError::Input(format!("tick_tolerance {} must be finite and ≥ 0", self.tick_tolerance)));
        }
        Ok(())
    }
}

/// How many of what were evaluated.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Counts3d {
    /// Objects lines evaluated (steps).
    pub steps: u64,
    /// Objects lines skipped because they lie outside the truth's time span.
    pub skipped_outside_truth: u64,
    /// Objects lines skipped because they fall in a truth gap longer than the maximum.
    pub skipped_truth_gap: u64,
    /// Truth lines with no objects line near them (the producer wrote nothing at a true tick; its
    /// objects there are not counted as misses).
    pub truth_ticks_without_steps: u64,
    /// True objects over all evaluated steps (GT).
    pub truth_objects: u64,
    /// Distinct true ids seen at evaluated steps.
    pub truth_ids: u64,
    /// Hypotheses over all evaluated steps.
    pub hypotheses: u64,
    /// Distinct hypothesis ids at evaluated steps.
    pub hypothesis_ids: u64,
    /// Matched pairs (identity kept or switched).
    pub matches: u64,
    /// Hypotheses flagged `predicted`.
    pub predicted_hypotheses: u64,
    /// Hypotheses flagged `degraded`.
    pub degraded_hypotheses: u64,
}

/// 3D identity metrics (py-motmetrics' definitions with the distance gate).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Identity3d {
    /// MOTA = 1 − (FN + FP + IDSW) / GT.
    pub mota: f64,
    /// IDF1 = 2 IDTP / (GT + hypotheses).
    pub idf1: f64,
    /// IDP = IDTP / hypotheses.
    pub idp: f64,
    /// IDR = IDTP / GT.
    pub idr: f64,
    /// Identity true positives.
    pub idtp: u64,
    /// ID switches.
    pub num_switches: u64,
    /// Fragmentations.
    pub num_fragmentations: u64,
    /// False positives.
    pub num_false_positives: u64,
    /// Misses.
    pub num_misses: u64,
    /// True ids tracked ≥ 80 % of their steps.
    pub mostly_tracked: u64,
    /// Tracked 20–80 %.
    pub partially_tracked: u64,
    /// Tracked < 20 %.
    pub mostly_lost: u64,
}

impl From<&MotSummary> for Identity3d {
    fn from(s: &MotSummary) -> Self {
        Identity3d {
            mota: s.mota,
            idf1: s.idf1,
            idp: s.idp,
            idr: s.idr,
            idtp: s.idtp,
            num_switches: s.num_switches,
            num_fragmentations: s.num_fragmentations,
            num_false_positives: s.num_false_positives,
            num_misses: s.num_misses,
            mostly_tracked: s.mostly_tracked,
            partially_tracked: s.partially_tracked,
            mostly_lost: s.mostly_lost,
        }
    }
}

/// The paper's error: distance to the nearest point of the matched true id's path, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathError {
    /// Mean (NaN / `null` without pairs).
    pub mean: f64,
    /// RMSE (NaN / `null` without pairs).
    pub rmse: f64,
}

/// Everything `sitetwin eval-3d` reports. Field names are the stable JSON of `--json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Eval3dReport {
    /// Gate used, metres.
    pub gate: f64,
    /// Whether distances were horizontal only.
    pub planar: bool,
    /// The class evaluated, `null` for all.
    pub class: Option<String>,
    /// The longest truth interval bridged by interpolation, seconds.
    pub max_truth_gap: f64,
    /// Counts.
    pub counts: Counts3d,
    /// Time-synchronised ATE over all matched pairs (the primary measure).
    pub ate: AteStats,
    /// The same over hypotheses neither predicted nor degraded.
    pub ate_normal: AteStats,
    /// Over predicted hypotheses.
    pub ate_predicted: AteStats,
    /// Over degraded hypotheses.
    pub ate_degraded: AteStats,
    /// Per true class.
    pub ate_by_class: BTreeMap<String, AteStats>,
    /// Nearest-path variant (the paper's).
    pub path: PathError,
    /// MOTA, IDF1, switches, fragmentations, …
    pub identity: Identity3d,
}

/// Interns string ids as the integers the shared matching uses.
#[derive(Default)]
struct Ids(HashMap<String, i64>);

impl Ids {
    fn get(&mut self, id: &str) -> i64 {
        let n = self.0.len() as i64;
        *self.0.entry(id.to_string()).or_insert(n)
    }
}

/// Scores `objects` against `truth` (both as [`crate::io::objects::parse`] returns them). Errors
/// on invalid settings and on a truth without lines or with two lines at one time.
pub fn evaluate(truth: &[ObjectsLine], objects: &[ObjectsLine], cfg: &Eval3dConfig) -> Result<Eval3dReport> {
    cfg.validate()?;
    let timeline = TruthTimeline::new(truth, cfg.tick_tolerance, cfg.max_gap_steps)?;
    let keep = |class: &str| cfg.class.as_deref().is_none_or(|c| c == class);
    let gate2 = cfg.gate * cfg.gate;
    let mut counts = Counts3d::default();
    let (mut gt_ids, mut hyp_ids) = (Ids::default(), Ids::default());
    let mut frames = Vec::new();
    let mut steps = Vec::new(); // (objects line, truth at its time) of each evaluated step
    for line in objects {
        let gt = match timeline.at(line.t) {
            Ok(gt) => gt,
            Err(Skip::Outside) => {
                counts.skipped_outside_truth += 1;
                continue;
            }
            Err(Skip::Gap) => {
                counts.skipped_truth_gap += 1;
                continue;
            }
        };
        let gt: Vec<_> = gt.into_iter().filter(|g| keep(g.class)).collect();
        let hyp: Vec<_> = line.objects.iter().filter(|h| keep(&h.class)).collect();
        let mut dist = CostMatrix::filled(gt.len(), hyp.len(), f64::NAN);
        dist.map_in_place(|i, j, _| {
            let d2 = distance2(&gt[i].position, &hyp[j].position, cfg.planar);
            if d2 <= gate2 { d2 } else { f64::NAN }
        });
        frames.push(Frame {
            gt: gt.iter().map(|g| gt_ids.get(g.id)).collect(),
            hyp: hyp.iter().map(|h| hyp_ids.get(&h.id)).collect(),
            dist,
        });
        steps.push((hyp, gt));
    }
    let outcome = clear::clear_mot(&frames);
    let mut summary = outcome.summary;
    summary.idtp = identity::idtp(&frames);
    summary.finish();

    let paths = timeline.paths();
    let (mut all, mut normal, mut predicted, mut degraded) = (ate::Samples::default(), ate::Samples::default(), ate::Samples::default(), ate::Samples::default());
    let mut by_class: BTreeMap<String, ate::Samples> = BTreeMap::new();
    let mut path_d = Vec::new();
    for ((hyp, gt), pairs) in steps.iter().zip(&outcome.matches) {
        counts.predicted_hypotheses += hyp.iter().filter(|h| h.predicted).count() as u64;
        counts.degraded_hypotheses += hyp.iter().filter(|h| h.degraded).count() as u64;
        for &(i, j) in pairs {
            let (g, h) = (&gt[i], hyp[j]);
            let d = distance(&g.position, &h.position, cfg.planar);
            let xy = distance(&g.position, &h.position, true);
            all.push(d, xy);
            if h.predicted {
                predicted.push(d, xy);
            }
            if h.degraded {
                degraded.push(d, xy);
            }
            if !h.predicted && !h.degraded {
                normal.push(d, xy);
            }
            by_class.entry(g.class.to_string()).or_default().push(d, xy);
            // The truth at a step lies on its own path, so the nearest point is at most `d` away;
            // `min` keeps that true when an interpolated position is not on a bridged piece.
            path_d.push(paths.get(g.id).map_or(d, |p| p.distance_from(&h.position, cfg.planar, d)));
        }
    }
    counts.steps = frames.len() as u64;
    counts.truth_objects = summary.num_objects;
    counts.truth_ids = summary.num_unique_objects;
    counts.hypotheses = summary.num_predictions;
    counts.hypothesis_ids = frames.iter().flat_map(|f| f.hyp.iter()).collect::<std::collections::HashSet<_>>().len() as u64;
    counts.matches = summary.num_matches + summary.num_switches;
    let step_times: Vec<f64> = objects.iter().map(|l| l.t).collect();
    counts.truth_ticks_without_steps = timeline.ticks_without_steps(&step_times);
    Ok(Eval3dReport {
        gate: cfg.gate,
        planar: cfg.planar,
        class: cfg.class.clone(),
        max_truth_gap: timeline.max_gap(),
        counts,
        ate: all.stats(),
        ate_normal: normal.stats(),
        ate_predicted: predicted.stats(),
        ate_degraded: degraded.stats(),
        ate_by_class: by_class.into_iter().map(|(k, v)| (k, v.stats())).collect(),
        path: PathError { mean: ate::mean(&path_d), rmse: ate::rmse(&path_d) },
        identity: Identity3d::from(&summary),
    })
}
