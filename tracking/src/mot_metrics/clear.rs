//! CLEAR-MOT counts by replaying py-motmetrics' `MOTAccumulator.update` frame by frame, on any
//! gated distance matrix (2D `1 − IoU`, 3D squared distance).

use std::collections::HashMap;

use super::{Frame, MotSummary};
use crate::assignment::{CostMatrix, solve};

/// The smallest limit we hand the solver: far above any total of `1 − IoU` distances. Turns the
/// cost-limited solver into a maximum-cardinality, then minimum-distance assignment
/// (py-motmetrics' `add_expensive_edges`).
const CARDINALITY_FIRST: f64 = 1.0e6;

/// A limit above any frame total, so one more pair always beats a cheaper smaller matching, even
/// for distances of any scale (3D gates are user-chosen).
fn cardinality_limit(d: &CostMatrix) -> f64 {
    let mut max = 0.0f64;
    for i in 0..d.rows() {
        for j in 0..d.cols() {
            let v = d.get(i, j);
            if v.is_finite() {
                max = max.max(v.abs());
            }
        }
    }
    let pairs = d.rows().min(d.cols()) as f64;
    CARDINALITY_FIRST.max(1.0 + 2.0 * (pairs + 1.0) * max)
}

/// The CLEAR counts and, per frame, the `(gt index, hyp index)` pairs matched in it (identity kept
/// or switched), for measures that need the pairs themselves (the 3D trajectory error).
pub(crate) struct ClearOutcome {
    pub summary: MotSummary,
    pub matches: Vec<Vec<(usize, usize)>>,
}

/// Counts matches, switches, FP, FN, fragmentations, matched distance and MT/PT/ML.
pub(crate) fn clear_mot(frames: &[Frame]) -> ClearOutcome {
    let mut s = MotSummary {
        num_frames: frames.len() as u64,
        ..Default::default()
    };
    let mut all_matches = Vec::with_capacity(frames.len());
    let mut last: HashMap<i64, i64> = HashMap::new(); // gt id → hyp id of its latest match
    let mut seen: HashMap<i64, GtHistory> = HashMap::new();
    for fr in frames {
        s.num_objects += fr.gt.len() as u64;
        s.num_predictions += fr.hyp.len() as u64;
        let mut d = fr.dist.clone();
        let mut pairs = Vec::new();
        let mut gt_done = vec![false; fr.gt.len()];
        let mut hyp_done = vec![false; fr.hyp.len()];
        // 1. Re-establish previous correspondences that are still valid.
        for (i, o) in fr.gt.iter().enumerate() {
            let Some(&h) = last.get(o) else { continue };
            let Some(j) = fr.hyp.iter().enumerate().position(|(j, hid)| !hyp_done[j] && *hid == h) else {
                continue;
            };
            let dist = d.get(i, j);
            if dist.is_finite() {
                gt_done[i] = true;
                hyp_done[j] = true;
                s.num_matches += 1;
                s.sum_distance += dist;
                pairs.push((i, j));
            }
        }
        // 2. Assign the rest: most pairs first, then least total distance.
        d.map_in_place(|i, j, v| if gt_done[i] || hyp_done[j] { f64::NAN } else { v });
        let a = solve(&d, cardinality_limit(&d));
        for &(i, j) in &a.matches {
            let (o, h) = (fr.gt[i], fr.hyp[j]);
            match last.get(&o) {
                Some(&prev) if prev != h => s.num_switches += 1,
                _ => s.num_matches += 1,
            }
            s.sum_distance += d.get(i, j);
            last.insert(o, h);
            gt_done[i] = true;
            hyp_done[j] = true;
            pairs.push((i, j));
        }
        // 3./4. Leftovers are misses and false positives.
        s.num_misses += gt_done.iter().filter(|x| !**x).count() as u64;
        s.num_false_positives += hyp_done.iter().filter(|x| !**x).count() as u64;
        for (i, o) in fr.gt.iter().enumerate() {
            seen.entry(*o).or_default().record(gt_done[i]);
        }
        pairs.sort_unstable();
        all_matches.push(pairs);
    }
    s.num_unique_objects = seen.len() as u64;
    for h in seen.values() {
        s.num_fragmentations += h.fragments;
        let r = h.tracked as f64 / h.present as f64;
        if r >= 0.8 {
            s.mostly_tracked += 1;
        } else if r >= 0.2 {
            s.partially_tracked += 1;
        } else {
            s.mostly_lost += 1;
        }
    }
    ClearOutcome { summary: s, matches: all_matches }
}

/// One ground-truth id's record over the frames where it is present.
#[derive(Default)]
struct GtHistory {
    present: u64,
    tracked: u64,
    /// Runs of misses that ended in a match: py-motmetrics counts a fragmentation for each
    /// tracked → missed transition between the first and last tracked frame, i.e. each such run.
    fragments: u64,
    /// Misses since the last match, once the id has been tracked at least once.
    open_gap: bool,
}

impl GtHistory {
    fn record(&mut self, matched: bool) {
        self.present += 1;
        if matched {
            if self.open_gap {
                self.fragments += 1;
                self.open_gap = false;
            }
            self.tracked += 1;
        } else if self.tracked > 0 {
            self.open_gap = true;
        }
    }
}
