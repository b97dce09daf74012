//! Tracking accuracy against ground truth, with py-motmetrics' (1.4) conventions so our figures can
//! be compared to published ones:
//!
//! - a ground-truth box and a hypothesis box may pair only with IoU ≥ 0.5 (distance `1 − IoU ≤ 0.5`);
//! - ground-truth rows with confidence < 1 (MOTChallenge's "ignore" flag 0) are dropped, as
//!   `loadtxt(..., min_confidence=1)` does; MOT15 has no class column, so there are no distractor
//!   classes to handle (py-motmetrics' own MOTChallenge evaluation does not remove distractors either);
//! - [`clear`]: per-frame matching as `MOTAccumulator.update`: keep last frame's pairs when still
//!   valid, then a maximum-cardinality minimum-distance assignment of the rest; a switch is a ground
//!   truth object matched to a different hypothesis than its previous match (at any time before);
//! - [`identity`]: IDF1/IDP/IDR from the global one-to-one ground-truth↔hypothesis assignment that
//!   maximises the number of frames they overlap at IoU ≥ 0.5 (`id_global_assignment`);
//! - [`hota`]: HOTA/DetA/AssA as TrackEval defines them (averaged over α = 0.05 … 0.95).
//!
//! MOTP is reported as py-motmetrics does: the mean `1 − IoU` of matched pairs (lower is better).
//!
//! The matching itself only sees a `Frame`: ids and a gated distance matrix. 2D boxes become one
//! here (`1 − IoU`), 3D positions in [`crate::metrics3d`] (squared Euclidean distance), so both
//! share one CLEAR and one identity implementation.

pub mod clear;
pub mod hota;
pub mod identity;

use serde::Serialize;

use crate::assignment::CostMatrix;
use crate::detection::BBox;
use crate::io::mot::MotRow;

/// Evaluation settings. `Default`: IoU ≥ 0.5, ground truth kept when confidence ≥ 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalConfig {
    /// Minimum IoU for a ground-truth/hypothesis pair. Default 0.5.
    pub iou_threshold: f64,
    /// Ground-truth rows with confidence below this are ignored. Default 1.
    pub min_gt_confidence: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            iou_threshold: 0.5,
            min_gt_confidence: 1.0,
        }
    }
}

/// All metrics of one sequence (or, via [`MotSummary::combine`], of several).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct MotSummary {
    /// Frames seen (union of ground-truth and hypothesis frames).
    pub num_frames: u64,
    /// Ground-truth boxes (after the confidence filter).
    pub num_objects: u64,
    /// Hypothesis boxes.
    pub num_predictions: u64,
    /// Distinct ground-truth ids.
    pub num_unique_objects: u64,
    /// Matched pairs that kept their identity.
    pub num_matches: u64,
    /// ID switches.
    pub num_switches: u64,
    /// False positives.
    pub num_false_positives: u64,
    /// Misses (false negatives).
    pub num_misses: u64,
    /// Fragmentations: per ground-truth id, the runs of misses between its first and last
    /// matched frame (py-motmetrics' `num_fragmentations`).
    pub num_fragmentations: u64,
    /// Sum of `1 − IoU` over matched pairs (for combining MOTP).
    pub sum_distance: f64,
    /// Ground-truth ids tracked ≥ 80 % of their frames.
    pub mostly_tracked: u64,
    /// Tracked 20–80 %.
    pub partially_tracked: u64,
    /// Tracked < 20 %.
    pub mostly_lost: u64,
    /// Identity true positives.
    pub idtp: u64,
    /// MOTA = 1 − (FN + FP + IDSW) / num_objects.
    pub mota: f64,
    /// Mean `1 − IoU` of matched pairs.
    pub motp: f64,
    /// IDF1 = 2 IDTP / (num_objects + num_predictions).
    pub idf1: f64,
    /// IDP = IDTP / num_predictions.
    pub idp: f64,
    /// IDR = IDTP / num_objects.
    pub idr: f64,
    /// HOTA (α-averaged), when computed.
    pub hota: Option<hota::HotaSummary>,
}

impl MotSummary {
    /// Derives the ratios (MOTA, MOTP, IDF1, IDP, IDR) from the counts.
    pub(crate) fn finish(&mut self) {
        let n = self.num_objects as f64;
        let det = (self.num_matches + self.num_switches) as f64;
        self.mota = if n > 0.0 {
            1.0 - (self.num_misses + self.num_false_positives + self.num_switches) as f64 / n
        } else {
            f64::NAN
        };
        self.motp = if det > 0.0 {
            self.sum_distance / det
        } else {
            f64::NAN
        };
        let p = self.num_predictions as f64;
        let t = self.idtp as f64;
        self.idf1 = if n + p > 0.0 {
            2.0 * t / (n + p)
        } else {
            f64::NAN
        };
        self.idp = if p > 0.0 { t / p } else { f64::NAN };
        self.idr = if n > 0.0 { t / n } else { f64::NAN };
    }

    /// Pools counts over sequences (as py-motmetrics' "OVERALL" row: sums of counts, ratios of
    /// sums). HOTA is combined as TrackEval does (summing its integer counts and association
    /// scores).
    pub fn combine(parts: &[MotSummary]) -> MotSummary {
        let mut s = MotSummary::default();
        for p in parts {
            s.num_frames += p.num_frames;
            s.num_objects += p.num_objects;
            s.num_predictions += p.num_predictions;
            s.num_unique_objects += p.num_unique_objects;
            s.num_matches += p.num_matches;
            s.num_switches += p.num_switches;
            s.num_false_positives += p.num_false_positives;
            s.num_misses += p.num_misses;
            s.num_fragmentations += p.num_fragmentations;
            s.sum_distance += p.sum_distance;
            s.mostly_tracked += p.mostly_tracked;
            s.partially_tracked += p.partially_tracked;
            s.mostly_lost += p.mostly_lost;
            s.idtp += p.idtp;
        }
        let hs: Vec<&hota::HotaSummary> = parts.iter().filter_map(|p| p.hota.as_ref()).collect();
        if hs.len() == parts.len() && !hs.is_empty() {
            s.hota = Some(hota::HotaSummary::combine(&hs));
        }
        s.finish();
        s
    }
}

/// One frame as the matching sees it: ground-truth and hypothesis ids and their distances, NaN
/// where a pair may not match (beyond the gate). Rows are ground truth, columns hypotheses.
pub(crate) struct Frame {
    pub gt: Vec<i64>,
    pub hyp: Vec<i64>,
    pub dist: CostMatrix,
}

/// Merges ground truth and hypotheses (both sorted by frame) into frames, dropping ignored gt rows;
/// returns each frame with its gated `1 − IoU` distances, and the raw IoU matrices HOTA needs.
fn frames(gt: &[MotRow], res: &[MotRow], cfg: &EvalConfig) -> (Vec<Frame>, Vec<CostMatrix>) {
    let mut out: Vec<Frame> = Vec::new();
    let mut ious: Vec<CostMatrix> = Vec::new();
    let max_d = 1.0 - cfg.iou_threshold;
    let (mut i, mut j) = (0, 0);
    while i < gt.len() || j < res.len() {
        let f = match (gt.get(i), res.get(j)) {
            (Some(a), Some(b)) => a.frame.min(b.frame),
            (Some(a), None) => a.frame,
            (None, Some(b)) => b.frame,
            (None, None) => break,
        };
        let mut g: Vec<(i64, BBox)> = Vec::new();
        let mut h: Vec<(i64, BBox)> = Vec::new();
        while i < gt.len() && gt[i].frame == f {
            if gt[i].conf >= cfg.min_gt_confidence {
                g.push((gt[i].id, gt[i].bbox));
            }
            i += 1;
        }
        while j < res.len() && res[j].frame == f {
            h.push((res[j].id, res[j].bbox));
            j += 1;
        }
        let mut iou = CostMatrix::filled(g.len(), h.len(), 0.0);
        iou.map_in_place(|r, c, _| g[r].1.iou(&h[c].1));
        let mut dist = iou.clone();
        // py-motmetrics' `iou_matrix`: distance 1 − IoU, NaN beyond the threshold.
        dist.map_in_place(|_, _, v| if 1.0 - v <= max_d { 1.0 - v } else { f64::NAN });
        out.push(Frame {
            gt: g.iter().map(|x| x.0).collect(),
            hyp: h.iter().map(|x| x.0).collect(),
            dist,
        });
        ious.push(iou);
    }
    (out, ious)
}

/// Evaluates one sequence: CLEAR-MOT, identity metrics and HOTA. Both inputs sorted by frame (as
/// [`crate::io::mot::parse`] returns them).
pub fn evaluate(gt: &[MotRow], res: &[MotRow], cfg: &EvalConfig) -> MotSummary {
    let (frames, ious) = frames(gt, res, cfg);
    let mut s = clear::clear_mot(&frames).summary;
    s.idtp = identity::idtp(&frames);
    s.hota = Some(hota::hota(&frames, &ious));
    s.finish();
    s
}
