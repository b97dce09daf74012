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

pub mod clear;
pub mod hota;
pub mod identity;

use serde::Serialize;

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
    fn finish(&mut self) {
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

/// One frame's boxes, `(id, box)`.
pub(crate) struct Frame {
    pub gt: Vec<(i64, BBox)>,
    pub hyp: Vec<(i64, BBox)>,
}

/// Merges ground truth and hypotheses (both sorted by frame) into frames, dropping ignored gt rows.
pub(crate) fn frames(gt: &[MotRow], res: &[MotRow], cfg: &EvalConfig) -> Vec<Frame> {
    let mut out: Vec<Frame> = Vec::new();
    let (mut i, mut j) = (0, 0);
    while i < gt.len() || j < res.len() {
        let f = match (gt.get(i), res.get(j)) {
            (Some(a), Some(b)) => a.frame.min(b.frame),
            (Some(a), None) => a.frame,
            (None, Some(b)) => b.frame,
            (None, None) => break,
        };
        let mut fr = Frame {
            gt: vec![],
            hyp: vec![],
        };
        while i < gt.len() && gt[i].frame == f {
            if gt[i].conf >= cfg.min_gt_confidence {
                fr.gt.push((gt[i].id, gt[i].bbox));
            }
            i += 1;
        }
        while j < res.len() && res[j].frame == f {
            fr.hyp.push((res[j].id, res[j].bbox));
            j += 1;
        }
        out.push(fr);
    }
    out
}

/// Evaluates one sequence: CLEAR-MOT, identity metrics and HOTA. Both inputs sorted by frame (as
/// [`crate::io::mot::parse`] returns them).
pub fn evaluate(gt: &[MotRow], res: &[MotRow], cfg: &EvalConfig) -> MotSummary {
    let frames = frames(gt, res, cfg);
    let mut s = clear::clear_mot(&frames, cfg.iou_threshold);
    s.idtp = identity::idtp(&frames, cfg.iou_threshold);
    s.hota = Some(hota::hota(&frames));
    s.finish();
    s
}
