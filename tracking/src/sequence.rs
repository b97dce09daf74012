//! Running a tracker over a whole recorded sequence, as `sitetwin track`, the MOT15 example and the
//! tests all do: frames missing from the input become empty updates, so the lost-track buffer
//! counts real frames, and each frame's output is the set of tracks confirmed at that frame (causal).

use std::time::Instant;

use crate::config::TrackerConfig;
use crate::error::Result;
use crate::io::FrameDetections;
use crate::io::mot::MotRow;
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
pub fn track_sequence(frames: &[FrameDetections], first_frame: u64, cfg: TrackerConfig, fps: f64) -> Result<SequenceRun> {
    let mut tracker = Tracker::new(cfg, fps)?;
    let mut run = SequenceRun::default();
    let Some(last) = frames.last().map(|f| f.frame) else { return Ok(run) };
    let mut next = frames.iter().peekable();
    for frame in first_frame.min(last)..=last {
        let dets = match next.peek() {
            Some(f) if f.frame == frame => next.next().map(|f| f.detections.as_slice()).unwrap_or(&[]),
            Some(f) if f.frame < frame => {
                // Only possible for frames before `first_frame`: skipped.
                next.next();
                continue;
            }
            _ => &[],
        };
        let t0 = Instant::now();
        tracker.update(dets, None)?;
        run.update_seconds += t0.elapsed().as_secs_f64();
        run.updates += 1;
        run.rows.extend(tracker.confirmed().map(|t| MotRow { frame, id: t.id() as i64, bbox: t.bbox(), conf: t.score(), class: None }));
    }
    Ok(run)
}
