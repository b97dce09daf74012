//! CLEAR-MOT counts by replaying py-motmetrics' `MOTAccumulator.update` frame by frame.

use std::collections::HashMap;

use super::{Frame, MotSummary};
use crate::assignment::{CostMatrix, solve};

/// A limit far above any total of `1 − IoU` distances: turns the cost-limited solver into a
/// maximum-cardinality, then minimum-distance assignment (py-motmetrics' `add_expensive_edges`).
const CARDINALITY_FIRST: f64 = 1.0e6;

/// `1 − IoU` for gt/hyp pairs that may match, NaN for the others (py-motmetrics' `iou_matrix`).
pub(crate) fn distances(fr: &Frame, iou_threshold: f64) -> CostMatrix {
    let mut d = CostMatrix::filled(fr.gt.len(), fr.hyp.len(), f64::NAN);
    let max_d = 1.0 - iou_threshold;
    for (i, (_, g)) in fr.gt.iter().enumerate() {
        for (j, (_, h)) in fr.hyp.iter().enumerate() {
            let dist = 1.0 - g.iou(h);
            if dist <= max_d {
                d.set(i, j, dist);
            }
        }
    }
    d
}

/// Counts matches, switches, FP, FN, matched distance and MT/PT/ML.
pub(crate) fn clear_mot(frames: &[Frame], iou_threshold: f64) -> MotSummary {
    let mut s = MotSummary {
        num_frames: frames.len() as u64,
        ..Default::default()
    };
    let mut last: HashMap<i64, i64> = HashMap::new(); // gt id → hyp id of its latest match
    let mut seen: HashMap<i64, (u64, u64)> = HashMap::new(); // gt id → (frames present, frames matched)
    for fr in frames {
        s.num_objects += fr.gt.len() as u64;
        s.num_predictions += fr.hyp.len() as u64;
        let mut d = distances(fr, iou_threshold);
        let mut gt_done = vec![false; fr.gt.len()];
        let mut hyp_done = vec![false; fr.hyp.len()];
        // 1. Re-establish previous correspondences that are still valid.
        for (i, (o, _)) in fr.gt.iter().enumerate() {
            let Some(&h) = last.get(o) else { continue };
            let Some(j) = fr
                .hyp
                .iter()
                .enumerate()
                .position(|(j, (hid, _))| !hyp_done[j] && *hid == h)
            else {
                continue;
            };
            let dist = d.get(i, j);
            if dist.is_finite() {
                gt_done[i] = true;
                hyp_done[j] = true;
                s.num_matches += 1;
                s.sum_distance += dist;
            }
        }
        // 2. Assign the rest: most pairs first, then least total distance.
        d.map_in_place(|i, j, v| {
            if gt_done[i] || hyp_done[j] {
                f64::NAN
            } else {
                v
            }
        });
        let a = solve(&d, CARDINALITY_FIRST);
        for &(i, j) in &a.matches {
            let (o, h) = (fr.gt[i].0, fr.hyp[j].0);
            match last.get(&o) {
                Some(&prev) if prev != h => s.num_switches += 1,
                _ => s.num_matches += 1,
            }
            s.sum_distance += d.get(i, j);
            last.insert(o, h);
            gt_done[i] = true;
            hyp_done[j] = true;
        }
        // 3./4. Leftovers are misses and false positives.
        s.num_misses += gt_done.iter().filter(|x| !**x).count() as u64;
        s.num_false_positives += hyp_done.iter().filter(|x| !**x).count() as u64;
        for (i, (o, _)) in fr.gt.iter().enumerate() {
            let e = seen.entry(*o).or_insert((0, 0));
            e.0 += 1;
            if gt_done[i] {
                e.1 += 1;
            }
        }
    }
    s.num_unique_objects = seen.len() as u64;
    for (present, tracked) in seen.values() {
        let r = *tracked as f64 / *present as f64;
        if r >= 0.8 {
            s.mostly_tracked += 1;
        } else if r >= 0.2 {
            s.partially_tracked += 1;
        } else {
            s.mostly_lost += 1;
        }
    }
    s
}
