//! Tracker parameters, the named presets, and TOML overrides.
//!
//! Every threshold of the tracker lives here, not inline in `update()`. Three presets:
//! - [`Preset::Paper`]: BoT-SORT's published thresholds (high 0.6, low 0.1, new 0.7, buffer 30,
//!   match 0.8, proximity 0.5, appearance 0.25), nothing of ours switched on;
//! - [`Preset::Ultralytics`]: ultralytics' `botsort.yaml` (high 0.25, new 0.25, appearance 0.8 in
//!   its "similarity" sense, i.e. a 0.2 distance gate, ReID off);
//! - [`Preset::Default`]: our tuned settings (see [`TrackerConfig::tuned`]), fixed for all
//!   sequences.
//!
//! A TOML file overrides any subset of fields on top of a preset; unknown keys are an error so that
//! a typo never silently does nothing.

use serde::{Deserialize, Serialize};

use crate::error::{Result, TrackingError};
use crate::foot::FootConfig;
use crate::kalman::KalmanXywh;

/// A named parameter set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preset {
    /// BoT-SORT's published thresholds.
    Paper,
    /// ultralytics' `botsort.yaml`.
    Ultralytics,
    /// Our tuned defaults.
    #[default]
    Default,
}

impl std::str::FromStr for Preset {
    type Err = TrackingError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "paper" => Ok(Preset::Paper),
            "ultralytics" => Ok(Preset::Ultralytics),
            "default" => Ok(Preset::Default),
            other => Err(TrackingError::Config(format!(
                "unknown preset {other:?} (expected paper, ultralytics or default)"
            ))),
        }
    }
}

/// All tracker parameters. Field docs give the `paper` value, then the `default` preset's if it
/// differs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerConfig {
    /// Detections with score ≥ this go to the first association. Paper 0.6; default 0.7.
    pub track_high_thresh: f64,
    /// Detections with score in (low, high) go to the second association; below are dropped. 0.1.
    pub track_low_thresh: f64,
    /// An unmatched high-score detection starts a track only with score ≥ this. Paper 0.7;
    /// default 0.95.
    pub new_track_thresh: f64,
    /// Frames (at 30 fps) a lost track is kept for re-identification. 30.
    pub track_buffer: u32,
    /// Scale `track_buffer` by `fps / 30` (BoT-SORT as published; ultralytics 8.4 does not). true.
    pub scale_buffer_with_fps: bool,
    /// Cost limit of the first association (fused IoU distance). 0.8.
    pub match_thresh: f64,
    /// Cost limit of the second (low-score, IoU-only) association. 0.5.
    pub second_match_thresh: f64,
    /// Cost limit for matching unconfirmed (one-frame-old) tracks. 0.7.
    pub unconfirmed_match_thresh: f64,
    /// Multiply IoU similarity by the detection score before matching (BoT-SORT's `fuse_score`,
    /// on unless MOT20). true.
    pub fuse_score: bool,
    /// Appearance may only pair a track and a detection whose IoU distance is ≤ this. 0.5.
    pub proximity_gate: f64,
    /// Appearance pairs only when half the cosine distance is ≤ this (paper 0.25; ultralytics'
    /// `appearance_thresh: 0.8` similarity is a 0.2 gate).
    pub appearance_gate: f64,
    /// Use detection embeddings when present. true (ultralytics preset: false, as `with_reid`).
    pub use_embeddings: bool,
    /// EMA weight of the old track feature when a new one arrives. 0.9.
    pub feature_ema: f64,
    /// A tracked and a lost track overlapping at IoU distance < this are duplicates; the younger
    /// one is dropped. 0.15.
    pub duplicate_iou_distance: f64,
    /// Kalman noise weights (BoT-SORT: 1/20, 1/160).
    pub kalman: KalmanXywh,
    /// Scale the measurement noise by `(1 − score)` (NSA Kalman of GIAOTracker), so confident
    /// boxes pull harder. false (it lowered MOTA and IDF1 on MOT15).
    pub score_aware_noise: bool,
    /// Per frame spent lost, grow the lost track's box by this fraction on each side before IoU
    /// matching (a buffered IoU for re-finding after occlusion), capped by `lost_expand_max`.
    /// 0 (off: no gain on MOT15).
    pub lost_expand_per_frame: f64,
    /// Cap of the accumulated expansion. 0.3.
    pub lost_expand_max: f64,
    /// Each lost frame the position velocity is multiplied by this (1 keeps constant velocity as
    /// BoT-SORT). Paper 1; default 0.9.
    pub lost_velocity_decay: f64,
    /// Matches a track needs (birth included) before it is confirmed and reported. BoT-SORT: 2.
    pub min_hits: u32,
    /// Also Kalman-predict tentative tracks (BoT-SORT does not, so their covariance skips one
    /// step of process noise). Paper false; default true.
    pub predict_tentative: bool,
    /// Report the matched detection's box rather than the filtered state's. Paper false.
    pub output_detection_box: bool,
    /// Re-find stage: a lost track may take a detection left over by all IoU stages when the
    /// squared Mahalanobis distance of the detection's foot point from the track's predicted foot
    /// point (whose covariance grows while lost) is below this χ² gate (e.g. 9.21, χ²₂ 99 %), and
    /// their heights agree within `refind_height_ratio`. 0 (off: it added ID switches on MOT15).
    pub refind_gate: f64,
    /// Maximum height ratio (≥ 1) between a re-found track's box and the detection. Default 1.3.
    pub refind_height_ratio: f64,
    /// Foot point smoothing (used by the 3D stage, not for association unless `foot_gate` > 0).
    pub foot: FootConfig,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self::tuned()
    }
}

impl TrackerConfig {
    /// The parameters of a preset.
    pub fn preset(p: Preset) -> Self {
        match p {
            Preset::Paper => Self::paper(),
            Preset::Ultralytics => Self::ultralytics(),
            Preset::Default => Self::tuned(),
        }
    }

    /// BoT-SORT's published thresholds, none of our additions.
    pub fn paper() -> Self {
        TrackerConfig {
            track_high_thresh: 0.6,
            track_low_thresh: 0.1,
            new_track_thresh: 0.7,
            track_buffer: 30,
            scale_buffer_with_fps: true,
            match_thresh: 0.8,
            second_match_thresh: 0.5,
            unconfirmed_match_thresh: 0.7,
            fuse_score: true,
            proximity_gate: 0.5,
            appearance_gate: 0.25,
            use_embeddings: true,
            feature_ema: 0.9,
            duplicate_iou_distance: 0.15,
            kalman: KalmanXywh::default(),
            score_aware_noise: false,
            lost_expand_per_frame: 0.0,
            lost_expand_max: 0.3,
            lost_velocity_decay: 1.0,
            refind_gate: 0.0,
            refind_height_ratio: 1.3,
            min_hits: 2,
            predict_tentative: false,
            output_detection_box: false,
            foot: FootConfig::default(),
        }
    }

    /// ultralytics' `botsort.yaml`.
    pub fn ultralytics() -> Self {
        TrackerConfig {
            track_high_thresh: 0.25,
            new_track_thresh: 0.25,
            appearance_gate: 0.2,
            use_embeddings: false,
            ..Self::paper()
        }
    }

    /// Our tuned defaults, fixed for every sequence: BoT-SORT with stricter score thresholds, lost
    /// tracks that coast to a stop, and predicted tentative tracks.
    ///
    /// Why the thresholds: on the MOT15 public detections only boxes scoring ≥ 0.95 are more often
    /// right than wrong when they stand alone (precision 0.86 vs 0.22–0.44 below), so a track may
    /// only be born from such a box (`new_track_thresh` 0.95), while weaker boxes still extend
    /// existing tracks, first with score ≥ 0.7 and IoU·score fusion, then IoU-only down to 0.1. A lost
    /// track's velocity decays (×0.9 per frame) instead of carrying it away at constant speed, which
    /// re-finds people who stopped behind an occluder.
    pub fn tuned() -> Self {
        TrackerConfig {
            track_high_thresh: 0.7,
            new_track_thresh: 0.95,
            lost_velocity_decay: 0.9,
            predict_tentative: true,
            ..Self::paper()
        }
    }

    /// Our tuned lifecycle with the score thresholds of ultralytics' `botsort.yaml` (high 0.25, new
    /// 0.25), for detections from a YOLO model run by sitetwin itself.
    ///
    /// Why not [`TrackerConfig::tuned`]: its thresholds (new track only from a box ≥ 0.95) are set
    /// for the MOT15 public detector's score scale; a YOLO model scores a clear person 0.6–0.9 and
    /// would never start a track under them. ultralytics set theirs for YOLO's scale, and its
    /// confidence floor (`--detector-conf`, 0.25) is where they start tracks.
    pub fn for_yolo() -> Self {
        TrackerConfig { track_high_thresh: 0.25, new_track_thresh: 0.25, ..Self::tuned() }
    }

    /// `base` with the fields present in the TOML text replaced. Unknown keys and wrong types are
    /// errors; the result is validated.
    pub fn from_toml_over(text: &str, base: &TrackerConfig) -> Result<Self> {
        let cfg: TrackerConfig = toml_over(text, base)?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks ranges; an out-of-range value is an error, never silently clamped.
    pub fn validate(&self) -> Result<()> {
        let unit = |name: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(TrackingError::Config(format!(
                    "{name} = {v} must be in [0, 1]"
                )))
            }
        };
        unit("track_high_thresh", self.track_high_thresh)?;
        unit("track_low_thresh", self.track_low_thresh)?;
        unit("new_track_thresh", self.new_track_thresh)?;
        unit("match_thresh", self.match_thresh)?;
        unit("second_match_thresh", self.second_match_thresh)?;
        unit("unconfirmed_match_thresh", self.unconfirmed_match_thresh)?;
        unit("proximity_gate", self.proximity_gate)?;
        unit("appearance_gate", self.appearance_gate)?;
        unit("feature_ema", self.feature_ema)?;
        unit("duplicate_iou_distance", self.duplicate_iou_distance)?;
        unit("lost_velocity_decay", self.lost_velocity_decay)?;
        if !(self.refind_height_ratio >= 1.0 && self.refind_height_ratio.is_finite()) {
            return Err(TrackingError::Config(
                "refind_height_ratio must be finite and ≥ 1".into(),
            ));
        }
        if self.min_hits < 1 {
            return Err(TrackingError::Config("min_hits must be ≥ 1".into()));
        }
        if self.track_low_thresh > self.track_high_thresh {
            return Err(TrackingError::Config(
                "track_low_thresh exceeds track_high_thresh".into(),
            ));
        }
        for (name, v) in [
            (
                "kalman.std_weight_position",
                self.kalman.std_weight_position,
            ),
            (
                "kalman.std_weight_velocity",
                self.kalman.std_weight_velocity,
            ),
            ("lost_expand_per_frame", self.lost_expand_per_frame),
            ("lost_expand_max", self.lost_expand_max),
            ("refind_gate", self.refind_gate),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(TrackingError::Config(format!(
                    "{name} = {v} must be finite and ≥ 0"
                )));
            }
        }
        self.foot.validate()
    }

    /// The lost buffer in frames at `fps`: BoT-SORT's `int(fps / 30 · track_buffer)`, or
    /// `track_buffer` unscaled.
    pub fn max_time_lost(&self, fps: f64) -> u64 {
        if self.scale_buffer_with_fps {
            (fps / 30.0 * self.track_buffer as f64).floor().max(0.0) as u64
        } else {
            self.track_buffer as u64
        }
    }
}

/// `base` with the fields present in the TOML text replaced, for any parameter struct that
/// refuses unknown fields: a typo in an override file is an error, never silently ignored. The
/// caller validates the result.
pub(crate) fn toml_over<T: Serialize + serde::de::DeserializeOwned>(text: &str, base: &T) -> Result<T> {
    let overrides: toml::Table = toml::from_str(text).map_err(|e| TrackingError::Config(format!("TOML: {e}")))?;
    let mut merged = toml::Table::try_from(base).map_err(|e| TrackingError::Config(format!("cannot serialise base config: {e}")))?;
    merge(&mut merged, overrides);
    toml::Value::Table(merged).try_into().map_err(|e| TrackingError::Config(format!("{e}")))
}

fn merge(into: &mut toml::Table, from: toml::Table) {
    for (k, v) in from {
        match (into.get_mut(&k), v) {
            (Some(toml::Value::Table(a)), toml::Value::Table(b)) => merge(a, b),
            (_, v) => {
                into.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_overrides_only_named_fields_and_rejects_typos() {
        let base = TrackerConfig::paper();
        let cfg = TrackerConfig::from_toml_over(
            "new_track_thresh = 0.5\n[kalman]\nstd_weight_velocity = 0.01\n",
            &base,
        )
        .unwrap();
        assert_eq!(cfg.new_track_thresh, 0.5);
        assert_eq!(cfg.kalman.std_weight_velocity, 0.01);
        assert_eq!(
            cfg.kalman.std_weight_position,
            base.kalman.std_weight_position
        );
        assert_eq!(cfg.track_high_thresh, 0.6);
        assert!(TrackerConfig::from_toml_over("new_trak_thresh = 0.5", &base).is_err());
        assert!(TrackerConfig::from_toml_over("new_track_thresh = 1.5", &base).is_err());
        assert!(TrackerConfig::from_toml_over("new_track_thresh = \"x\"", &base).is_err());
    }

    #[test]
    fn buffer_scales_with_frame_rate() {
        assert_eq!(TrackerConfig::paper().max_time_lost(30.0), 30);
        assert_eq!(TrackerConfig::paper().max_time_lost(14.0), 14);
        assert_eq!(TrackerConfig::paper().max_time_lost(25.0), 25);
    }
}
