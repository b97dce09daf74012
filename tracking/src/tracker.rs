//! The BoT-SORT tracker for one camera: [`Tracker::update`] takes one frame's detections (and,
//! optionally, the camera motion since the previous frame) and advances every track.
//!
//! `update()` follows BoT-SORT / ultralytics step by step (numbered below) so that the `paper`
//! preset reproduces it; our additions are switched by [`TrackerConfig`] fields that the `paper`
//! preset leaves off. The tracker owns its config, its id allocator and its track lists — two lists,
//! in ultralytics' order, because the order decides ties in the assignment and we want to be
//! comparable to it. Output is deterministic: no hashing, no randomness.

use crate::assignment::{CostMatrix, solve};
use crate::config::TrackerConfig;
use crate::detection::{BBox, Detection};
use crate::error::{Result, TrackingError};
use crate::gmc::Affine2;
use crate::matching::{embedding_distance, fuse_appearance, fuse_score, iou_distance};
use crate::track::{Lifecycle, Track};

/// A multi-object tracker for one camera stream.
#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackerConfig,
    max_time_lost: u64,
    frame: u64,
    next_id: u64,
    /// Tentative and confirmed tracks.
    active: Vec<Track>,
    /// Lost tracks awaiting re-identification.
    lost: Vec<Track>,
    /// Tracks removed by the latest update.
    removed: Vec<Track>,
}

/// Which list a pool entry lives in.
#[derive(Debug, Clone, Copy)]
enum Slot {
    Active(usize),
    Lost(usize),
}

impl Tracker {
    /// A tracker for a stream at `fps` frames per second (scales the lost buffer). Fails on an
    /// invalid config or a non-positive frame rate.
    pub fn new(config: TrackerConfig, fps: f64) -> Result<Self> {
        config.validate()?;
        if !(fps.is_finite() && fps > 0.0) {
            return Err(TrackingError::Config(format!(
                "frame rate {fps} must be > 0"
            )));
        }
        let max_time_lost = config.max_time_lost(fps);
        Ok(Tracker {
            config,
            max_time_lost,
            frame: 0,
            next_id: 1,
            active: vec![],
            lost: vec![],
            removed: vec![],
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }

    /// Number of frames processed so far (the latest frame is this, counted from 1).
    pub fn frame(&self) -> u64 {
        self.frame
    }

    /// Tracks reported at the latest frame: confirmed and matched in it.
    pub fn confirmed(&self) -> impl Iterator<Item = &Track> {
        self.active
            .iter()
            .filter(|t| t.state == Lifecycle::Confirmed)
    }

    /// The box to report for a confirmed track: its filtered state, or its latest detection when
    /// `output_detection_box` is set.
    pub fn report_box(&self, t: &Track) -> BBox {
        if self.config.output_detection_box {
            t.detection_bbox()
        } else {
            t.bbox()
        }
    }

    /// Every track the tracker holds (tentative, confirmed, lost), plus those removed by the latest
    /// update (state [`Lifecycle::Removed`]).
    pub fn tracks(&self) -> impl Iterator<Item = &Track> {
        self.active.iter().chain(&self.lost).chain(&self.removed)
    }

    fn track(&self, s: Slot) -> &Track {
        match s {
            Slot::Active(i) => &self.active[i],
            Slot::Lost(i) => &self.lost[i],
        }
    }

    fn track_mut(&mut self, s: Slot) -> &mut Track {
        match s {
            Slot::Active(i) => &mut self.active[i],
            Slot::Lost(i) => &mut self.lost[i],
        }
    }

    /// The association box of a track: the predicted box, widened for lost tracks by the buffered-IoU
    /// ratio (0 in the paper preset). Returns the ratio too, as the detection is widened alike.
    fn association_box(&self, t: &Track) -> (BBox, f64) {
        let b = t.bbox();
        if let Lifecycle::Lost { .. } = t.state {
            let gap = self.frame.saturating_sub(t.last_frame).saturating_sub(1) as f64;
            let r = (self.config.lost_expand_per_frame * gap).min(self.config.lost_expand_max);
            if r > 0.0 {
                return (b.expanded(r), r);
            }
        }
        (b, 0.0)
    }

    /// BoT-SORT's `get_dists`: IoU distance (buffered for lost tracks), score fusion, and appearance
    /// fusion when embeddings are present and enabled.
    fn costs(&self, slots: &[Slot], dets: &[&Detection]) -> CostMatrix {
        let mut raw = CostMatrix::filled(slots.len(), dets.len(), 1.0);
        for (i, &s) in slots.iter().enumerate() {
            let (tb, r) = self.association_box(self.track(s));
            for (j, d) in dets.iter().enumerate() {
                let db = if r > 0.0 { d.bbox.expanded(r) } else { d.bbox };
                raw.set(i, j, 1.0 - tb.iou(&db));
            }
        }
        let mut cost = raw.clone();
        if self.config.fuse_score {
            let scores: Vec<f64> = dets.iter().map(|d| d.score).collect();
            fuse_score(&mut cost, &scores);
        }
        if self.config.use_embeddings && dets.iter().any(|d| d.embedding.is_some()) {
            let tf: Vec<Option<&[f32]>> = slots.iter().map(|&s| self.track(s).feature()).collect();
            let df: Vec<Option<&[f32]>> = dets.iter().map(|d| d.embedding.as_deref()).collect();
            let emb = embedding_distance(&tf, &df);
            fuse_appearance(
                &mut cost,
                &raw,
                &emb,
                self.config.proximity_gate,
                self.config.appearance_gate,
            );
        }
        cost
    }

    /// Advances one frame. `motion` is the camera's 2×3 affine from the previous frame to this one
    /// (BoT-SORT's GMC), `None` for a static camera. Detections must have finite boxes with
    /// non-negative size and scores in `[0, 1]`; anything else is an error and changes nothing.
    pub fn update(&mut self, detections: &[Detection], motion: Option<&Affine2>) -> Result<()> {
        for (k, d) in detections.iter().enumerate() {
            let b = &d.bbox;
            let finite = [b.x1, b.y1, b.x2, b.y2, d.score]
                .iter()
                .all(|v| v.is_finite());
            if !finite || b.width() < 0.0 || b.height() < 0.0 {
                return Err(TrackingError::Input(format!(
                    "detection {k}: non-finite or negative-size box {b:?} / score {}",
                    d.score
                )));
            }
            if !(0.0..=1.0).contains(&d.score) {
                return Err(TrackingError::Input(format!(
                    "detection {k}: score {} outside [0, 1] (the thresholds assume probabilities; rescale the detector's scores)",
                    d.score
                )));
            }
        }
        self.frame += 1;
        let frame = self.frame;
        self.removed.clear();
        let cfg = self.config.clone();
        let kf = cfg.kalman;

        // 1. Split detections by score: high for the first association, (low, high) for the second.
        //    Zero-size boxes are dropped (as ultralytics does: they carry no position information).
        let valid = |d: &&Detection| d.bbox.width() > 0.0 && d.bbox.height() > 0.0;
        let high: Vec<&Detection> = detections
            .iter()
            .filter(valid)
            .filter(|d| d.score >= cfg.track_high_thresh)
            .collect();
        let second: Vec<&Detection> = detections
            .iter()
            .filter(valid)
            .filter(|d| d.score > cfg.track_low_thresh && d.score < cfg.track_high_thresh)
            .collect();

        // 2. Pool = confirmed + lost tracks; predict them (tentative ones are not predicted, as in
        //    BoT-SORT); apply camera motion to all.
        let mut pool: Vec<Slot> = Vec::with_capacity(self.active.len() + self.lost.len());
        let mut unconfirmed: Vec<Slot> = Vec::new();
        for (i, t) in self.active.iter().enumerate() {
            if t.state == Lifecycle::Tentative {
                unconfirmed.push(Slot::Active(i))
            } else {
                pool.push(Slot::Active(i))
            }
        }
        pool.extend((0..self.lost.len()).map(Slot::Lost));
        for &s in &pool {
            self.track_mut(s)
                .predict(&kf, &cfg.foot, cfg.lost_velocity_decay);
        }
        if cfg.predict_tentative {
            for &s in &unconfirmed {
                self.track_mut(s)
                    .predict(&kf, &cfg.foot, cfg.lost_velocity_decay);
            }
        }
        if let Some(m) = motion {
            for &s in pool.iter().chain(&unconfirmed) {
                let t = self.track_mut(s);
                m.apply(&mut t.mean, &mut t.cov);
                t.foot.warp(&m.0);
            }
        }

        // 3. First association: pool × high-score detections.
        let cost = self.costs(&pool, &high);
        let first = solve(&cost, cfg.match_thresh);
        let mut refound: Vec<usize> = Vec::new();
        for &(i, j) in &first.matches {
            let s = pool[i];
            if let Slot::Lost(k) = s {
                refound.push(k);
            }
            self.track_mut(s).update(high[j], frame, &kf, &cfg);
        }

        // 4. Second association: still-unmatched confirmed tracks × low-score detections, IoU only.
        let remaining: Vec<Slot> = first
            .unmatched_rows
            .iter()
            .map(|&i| pool[i])
            .filter(|&s| matches!(s, Slot::Active(_)))
            .collect();
        let boxes: Vec<BBox> = remaining.iter().map(|&s| self.track(s).bbox()).collect();
        let dboxes: Vec<BBox> = second.iter().map(|d| d.bbox).collect();
        let second_match = solve(&iou_distance(&boxes, &dboxes), cfg.second_match_thresh);
        for &(i, j) in &second_match.matches {
            self.track_mut(remaining[i])
                .update(second[j], frame, &kf, &cfg);
        }
        for &i in &second_match.unmatched_rows {
            self.track_mut(remaining[i]).state = Lifecycle::Lost { since_frame: frame };
        }

        // 5. Unconfirmed tracks × high-score detections left over from step 3; unmatched ones die.
        let left: Vec<&Detection> = first.unmatched_cols.iter().map(|&j| high[j]).collect();
        let cost = self.costs(&unconfirmed, &left);
        let third = solve(&cost, cfg.unconfirmed_match_thresh);
        for &(i, j) in &third.matches {
            self.track_mut(unconfirmed[i])
                .update(left[j], frame, &kf, &cfg);
        }
        for &i in &third.unmatched_rows {
            self.track_mut(unconfirmed[i]).state = Lifecycle::Removed;
        }

        // 6. Re-find (ours, off in the paper preset): lost tracks × detections still unmatched, gated
        //    by the foot point's Mahalanobis distance, before those detections may start new tracks.
        let mut unmatched: Vec<&Detection> =
            third.unmatched_cols.iter().map(|&j| left[j]).collect();
        if cfg.refind_gate > 0.0 && !unmatched.is_empty() {
            unmatched = self.refind(unmatched, frame, &mut refound);
        }

        // 7. New tentative tracks from confident unmatched detections (confirmed at once on the
        //    first frame, as BoT-SORT does).
        let mut born = Vec::new();
        for d in unmatched {
            if d.score < cfg.new_track_thresh {
                continue;
            }
            let mut t = Track::new(self.next_id, d, frame, &kf, &cfg.foot);
            self.next_id += 1;
            if frame == 1 || cfg.min_hits <= 1 {
                t.state = Lifecycle::Confirmed;
            }
            born.push(t);
        }

        // 8. Expire lost tracks past the buffer. BoT-SORT/ByteTrack subtract this frame's removals from
        //    the lost list only one frame later, so a track stays matchable for `max_time_lost + 1`
        //    frames; we keep that behaviour to stay comparable.
        for t in &mut self.lost {
            if matches!(t.state, Lifecycle::Lost { .. })
                && frame - t.last_frame > self.max_time_lost + 1
            {
                t.state = Lifecycle::Removed;
            }
        }

        // 9. Rebuild the lists in ultralytics' order: surviving active, newborn, re-found; lost =
        //    old lost still lost, then newly lost.
        let old_active = std::mem::take(&mut self.active);
        let old_lost = std::mem::take(&mut self.lost);
        let mut newly_lost = Vec::new();
        for t in old_active {
            match t.state {
                Lifecycle::Lost { .. } => newly_lost.push(t),
                Lifecycle::Removed => self.removed.push(t),
                _ => self.active.push(t),
            }
        }
        self.active.extend(born);
        let mut refound_tracks = Vec::new();
        for (k, t) in old_lost.into_iter().enumerate() {
            match t.state {
                Lifecycle::Removed => self.removed.push(t),
                Lifecycle::Lost { .. } => self.lost.push(t),
                _ => {
                    debug_assert!(refound.contains(&k));
                    refound_tracks.push(t)
                }
            }
        }
        self.active.extend(refound_tracks);
        self.lost.extend(newly_lost);

        // 10. Duplicates: an active and a lost track on the same object; keep the longer-lived one.
        self.remove_duplicates();
        Ok(())
    }

    /// The re-find stage: assigns lost tracks to leftover detections by foot-point Mahalanobis
    /// distance (cost `d² / gate`, limit 1) and returns the detections nobody took.
    fn refind<'d>(
        &mut self,
        dets: Vec<&'d Detection>,
        frame: u64,
        refound: &mut Vec<usize>,
    ) -> Vec<&'d Detection> {
        let cfg = self.config.clone();
        let slots: Vec<Slot> = (0..self.active.len())
            .filter(|&i| matches!(self.active[i].state, Lifecycle::Lost { .. }))
            .map(Slot::Active)
            .chain(
                (0..self.lost.len())
                    .filter(|&k| matches!(self.lost[k].state, Lifecycle::Lost { .. }))
                    .map(Slot::Lost),
            )
            .collect();
        if slots.is_empty() {
            return dets;
        }
        let mut cost = CostMatrix::filled(slots.len(), dets.len(), f64::NAN);
        for (i, &s) in slots.iter().enumerate() {
            let t = self.track(s);
            let th = t.mean[3].max(1e-6);
            for (j, d) in dets.iter().enumerate() {
                let ratio = (d.bbox.height() / th).max(th / d.bbox.height().max(1e-6));
                if ratio > cfg.refind_height_ratio {
                    continue;
                }
                if let Some(m2) = t.foot.mahalanobis2(&cfg.foot, d) {
                    cost.set(i, j, m2 / cfg.refind_gate);
                }
            }
        }
        let a = solve(&cost, 1.0);
        for &(i, j) in &a.matches {
            if let Slot::Lost(k) = slots[i] {
                refound.push(k);
            }
            let kf = cfg.kalman;
            self.track_mut(slots[i]).update(dets[j], frame, &kf, &cfg);
        }
        a.unmatched_cols.iter().map(|&j| dets[j]).collect()
    }

    /// BoT-SORT's `remove_duplicate_stracks` on (active, lost).
    fn remove_duplicates(&mut self) {
        if self.active.is_empty() || self.lost.is_empty() {
            return;
        }
        let a: Vec<BBox> = self.active.iter().map(|t| t.bbox()).collect();
        let b: Vec<BBox> = self.lost.iter().map(|t| t.bbox()).collect();
        let d = iou_distance(&a, &b);
        let mut drop_a = vec![false; a.len()];
        let mut drop_b = vec![false; b.len()];
        for (i, da) in drop_a.iter_mut().enumerate() {
            for (j, db) in drop_b.iter_mut().enumerate() {
                if d.get(i, j) < self.config.duplicate_iou_distance {
                    let ta = self.active[i].last_frame - self.active[i].start_frame;
                    let tb = self.lost[j].last_frame - self.lost[j].start_frame;
                    if ta > tb { *db = true } else { *da = true }
                }
            }
        }
        let mut keep = drop_a.iter().map(|x| !x);
        let (kept, gone): (Vec<Track>, Vec<Track>) = std::mem::take(&mut self.active)
            .into_iter()
            .partition(|_| keep.next().unwrap_or(true));
        self.active = kept;
        let mut keep = drop_b.iter().map(|x| !x);
        let (kept_l, gone_l): (Vec<Track>, Vec<Track>) = std::mem::take(&mut self.lost)
            .into_iter()
            .partition(|_| keep.next().unwrap_or(true));
        self.lost = kept_l;
        for mut t in gone.into_iter().chain(gone_l) {
            t.state = Lifecycle::Removed;
            self.removed.push(t);
        }
    }
}
