//! Running a tracker over a whole recorded sequence, as `sitetwin track`, the MOT15 example and the
//! tests all do: frames missing from the input become empty updates, so the lost-track buffer
//! counts real frames, and each frame's output is the set of tracks confirmed at that frame (causal).

use std::time::Instant;

use crate::config::TrackerConfig;
use crate::error::Result;
use crate::io::FrameDetections;
use crate::io::mot::MotRow;
use crate::offline::{OfflineConfig, postprocess};
use crate::track::Lifecycle;
use crate::tracker::Tracker;

/// Result rows of a causal run and how long `update()` took.
#[derive(Debug, Clone, Default)]
pub struct SequenceRun {
    /// One row per confirmed track per frame, frame numbers as in the input.
    pub rows: Vec<MotRow>,
    /// Number of `update()` calls (frames).
    pub updates: u64,
    /// Wall time spent inside `update()` only, seconds.
    pub update_seconds: f64,
}

/// Tracks `frames` (sorted by frame) from frame `first_frame` to the last listed one.
pub fn track_sequence(
    frames: &[FrameDetections],
    first_frame: u64,
    cfg: TrackerConfig,
    fps: f64,
) -> Result<SequenceRun> {
    run(frames, first_frame, cfg, fps, false)
}

/// The offline variant (look-ahead allowed): a track's tentative frames (before it was confirmed)
/// are reported too once it is confirmed; with [`OfflineConfig::lookahead_birth`] tracks are born
/// from any first-association detection and survive only if they ever matched a detection scoring
/// ≥ the config's `new_track_thresh`; then [`postprocess`] drops short tracks and interpolates gaps.
pub fn track_sequence_offline(
    frames: &[FrameDetections],
    first_frame: u64,
    cfg: TrackerConfig,
    fps: f64,
    off: &OfflineConfig,
) -> Result<SequenceRun> {
    let mut r = if off.lookahead_birth {
        let strict = cfg.new_track_thresh;
        let loose = TrackerConfig {
            new_track_thresh: cfg.track_high_thresh.min(strict),
            ..cfg
        };
        let mut r = run(frames, first_frame, loose, fps, true)?;
        let mut best: std::collections::HashMap<i64, f64> = std::collections::HashMap::new();
        for row in &r.rows {
            let b = best.entry(row.id).or_insert(f64::NEG_INFINITY);
            *b = b.max(row.conf);
        }
        r.rows
            .retain(|row| best.get(&row.id).is_some_and(|b| *b >= strict));
        r
    } else {
        run(frames, first_frame, cfg, fps, true)?
    };
    r.rows = postprocess(&r.rows, off);
    Ok(r)
}

/// The shared loop; `with_tentative` also reports tentative tracks that later get confirmed.
fn run(
    frames: &[FrameDetections],
    first_frame: u64,
    cfg: TrackerConfig,
    fps: f64,
    with_tentative: bool,
) -> Result<SequenceRun> {
    let mut tracker = Tracker::new(cfg, fps)?;
    let mut pending: Vec<MotRow> = Vec::new();
    let mut run = SequenceRun::default();
    let Some(last) = frames.last().map(|f| f.frame) else {
        return Ok(run);
    };
    let mut next = frames.iter().peekable();
    for frame in first_frame.min(last)..=last {
        // A frame's measured camera motion compensates its update; frames missing from the
        // input have none.
        let no_detections: &[crate::detection::Detection] = &[];
        let (dets, motion) = match next.peek() {
            Some(f) if f.frame == frame => next
                .next()
                .map(|f| (f.detections.as_slice(), f.motion.as_ref()))
                .unwrap_or((no_detections, None)),
            Some(f) if f.frame < frame => {
                // Only possible for frames before `first_frame`: skipped.
                next.next();
                continue;
            }
            _ => (no_detections, None),
        };
        let t0 = Instant::now();
        tracker.update(dets, motion)?;
        run.update_seconds += t0.elapsed().as_secs_f64();
        run.updates += 1;
        run.rows.extend(tracker.confirmed().map(|t| MotRow {
            frame,
            id: t.id() as i64,
            bbox: tracker.report_box(t),
            conf: t.score(),
            class: None,
        }));
        if with_tentative {
            pending.extend(
                tracker
                    .tracks()
                    .filter(|t| t.state() == Lifecycle::Tentative && t.last_frame() == frame)
                    .map(|t| MotRow {
                        frame,
                        id: t.id() as i64,
                        bbox: t.detection_bbox(),
                        conf: t.score(),
                        class: None,
                    }),
            );
        }
    }
    if with_tentative {
        let confirmed: std::collections::HashSet<i64> = run.rows.iter().map(|r| r.id).collect();
        run.rows
            .extend(pending.into_iter().filter(|r| confirmed.contains(&r.id)));
        run.rows.sort_by_key(|r| (r.frame, r.id));
    }
    Ok(run)
}
