//! Offline (look-ahead) post-processing for `sitetwin track --offline`: drops tracks too short to be
//! trusted and fills short gaps inside each track by linear interpolation of its reported boxes.
//! Never used in the causal default: both need to see a track's future.

use std::collections::HashMap;

use crate::detection::BBox;
use crate::io::mot::MotRow;

/// Offline post-processing parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OfflineConfig {
    /// Longest gap (missing frames) inside a track that is interpolated. Default 10.
    pub max_gap: u64,
    /// Tracks with fewer reported frames than this are dropped. Default 5.
    pub min_track_frames: usize,
    /// Look-ahead birth: tracks may be born from any first-association detection, and a track is
    /// kept (from its birth frame on) only if some detection it matched over its whole life reached
    /// the causal `new_track_thresh`. Default false (on MOT15 it traded misses for as many false
    /// positives).
    pub lookahead_birth: bool,
}

impl Default for OfflineConfig {
    fn default() -> Self {
        OfflineConfig {
            max_gap: 10,
            min_track_frames: 5,
            lookahead_birth: false,
        }
    }
}

/// Drops short tracks, then interpolates gaps (see [`OfflineConfig`]).
pub fn postprocess(rows: &[MotRow], cfg: &OfflineConfig) -> Vec<MotRow> {
    let mut len: HashMap<i64, usize> = HashMap::new();
    for r in rows {
        *len.entry(r.id).or_insert(0) += 1;
    }
    let kept: Vec<MotRow> = rows
        .iter()
        .filter(|r| len.get(&r.id).copied().unwrap_or(0) >= cfg.min_track_frames)
        .copied()
        .collect();
    interpolate_gaps(&kept, cfg.max_gap)
}

/// Adds linearly interpolated rows for gaps of at most `max_gap` missing frames inside every track.
/// Input and output are sorted by frame (ties by id).
pub fn interpolate_gaps(rows: &[MotRow], max_gap: u64) -> Vec<MotRow> {
    let mut by_id: Vec<MotRow> = rows.to_vec();
    by_id.sort_by_key(|r| (r.id, r.frame));
    let mut out = by_id.clone();
    for w in by_id.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.id != b.id || b.frame <= a.frame + 1 || b.frame - a.frame - 1 > max_gap {
            continue;
        }
        let n = (b.frame - a.frame) as f64;
        for f in a.frame + 1..b.frame {
            let t = (f - a.frame) as f64 / n;
            let l = |x: f64, y: f64| x + (y - x) * t;
            out.push(MotRow {
                frame: f,
                id: a.id,
                bbox: BBox {
                    x1: l(a.bbox.x1, b.bbox.x1),
                    y1: l(a.bbox.y1, b.bbox.y1),
                    x2: l(a.bbox.x2, b.bbox.x2),
                    y2: l(a.bbox.y2, b.bbox.y2),
                },
                conf: a.conf.min(b.conf),
                class: a.class,
            });
        }
    }
    out.sort_by_key(|r| (r.frame, r.id));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fills_short_gaps_only() {
        let r = |frame, id, x| MotRow {
            frame,
            id,
            bbox: BBox::from_tlwh(x, 0.0, 10.0, 10.0),
            conf: 1.0,
            class: None,
        };
        let out = interpolate_gaps(&[r(1, 1, 0.0), r(4, 1, 30.0), r(20, 1, 0.0)], 5);
        let frames: Vec<u64> = out.iter().map(|r| r.frame).collect();
        assert_eq!(frames, vec![1, 2, 3, 4, 20]);
        assert!((out[1].bbox.x1 - 10.0).abs() < 1e-12);
    }
}
