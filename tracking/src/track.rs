//! One tracked object: its Kalman state, its lifecycle, its appearance feature and its smoothed foot
//! point.
//!
//! The lifecycle is ONE enum ([`Lifecycle`]) instead of ByteTrack's state constant + `is_activated`
//! flag + list membership:
//!
//! ```text
//!  birth ──► Tentative ──match──► Confirmed ◄──re-found── Lost{since_frame}
//!               │                    │  └────no match────────►  │
//!               └──no match──► Removed ◄──── buffer expired ────┘
//! ```
//!
//! Only the tracker changes states; users read them.

use crate::detection::{BBox, COCO17_KEYPOINTS, Detection, Keypoint};
use crate::foot::{FootConfig, FootSource, FootState};
use crate::kalman::{Covariance, KalmanXywh, Mean, Measurement};

/// Where a track is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lifecycle {
    /// Born from one detection, not yet matched a second time; not reported.
    Tentative,
    /// Matched in the latest frame and reported.
    Confirmed,
    /// Not matched since `since_frame`; kept for re-identification until the lost buffer expires.
    Lost {
        /// The frame at which the track was first missed.
        since_frame: u64,
    },
    /// Finished; never matched again. Kept by the tracker only until its next update.
    Removed,
}

/// A track. Read-only outside the tracker.
#[derive(Debug, Clone)]
pub struct Track {
    pub(crate) id: u64,
    pub(crate) state: Lifecycle,
    pub(crate) mean: Mean,
    pub(crate) cov: Covariance,
    pub(crate) score: f64,
    pub(crate) class: Option<String>,
    pub(crate) start_frame: u64,
    pub(crate) last_frame: u64,
    pub(crate) hits: u32,
    pub(crate) feature: Option<Vec<f32>>,
    pub(crate) foot: FootState,
    pub(crate) last_det: BBox,
    pub(crate) last_keypoints: Option<Box<[Keypoint; COCO17_KEYPOINTS]>>,
}

/// Measurement `[cx, cy, w, h]` of a detection.
pub(crate) fn measurement(det: &Detection) -> Measurement {
    let [cx, cy, w, h] = det.bbox.to_xywh();
    Measurement::new(cx, cy, w, h)
}

fn normalised(v: &[f32]) -> Option<Vec<f32>> {
    let n = v
        .iter()
        .map(|x| (*x as f64) * (*x as f64))
        .sum::<f64>()
        .sqrt();
    (n > 0.0 && n.is_finite()).then(|| v.iter().map(|x| (*x as f64 / n) as f32).collect())
}

impl Track {
    /// A new tentative track from a detection.
    pub(crate) fn new(
        id: u64,
        det: &Detection,
        frame: u64,
        kf: &KalmanXywh,
        foot: &FootConfig,
    ) -> Self {
        let (mean, cov) = kf.initiate(&measurement(det));
        Track {
            id,
            state: Lifecycle::Tentative,
            mean,
            cov,
            score: det.score,
            class: det.class.clone(),
            start_frame: frame,
            last_frame: frame,
            hits: 0,
            feature: det.embedding.as_deref().and_then(normalised),
            foot: FootState::new(foot, det),
            last_det: det.bbox,
            last_keypoints: det.keypoints.clone(),
        }
    }

    /// Kalman predict one frame. Lost tracks stop changing size (BoT-SORT) and, with `decay < 1`,
    /// slow down.
    pub(crate) fn predict(&mut self, kf: &KalmanXywh, foot: &FootConfig, decay: f64) {
        if matches!(self.state, Lifecycle::Lost { .. }) {
            self.mean[6] = 0.0;
            self.mean[7] = 0.0;
            self.mean[4] *= decay;
            self.mean[5] *= decay;
        }
        (self.mean, self.cov) = kf.predict(&self.mean, &self.cov);
        self.foot.predict(foot);
    }

    /// Correct with a matched detection; the track becomes (or stays) confirmed.
    pub(crate) fn update(
        &mut self,
        det: &Detection,
        frame: u64,
        kf: &KalmanXywh,
        cfg: &crate::TrackerConfig,
    ) {
        let noise = if cfg.score_aware_noise {
            (1.0 - det.score).clamp(0.0, 1.0)
        } else {
            1.0
        };
        (self.mean, self.cov) = kf.update(&self.mean, &self.cov, &measurement(det), noise);
        match self.state {
            Lifecycle::Lost { .. } => {
                self.hits = 0;
                self.state = Lifecycle::Confirmed;
            }
            Lifecycle::Tentative => {
                self.hits += 1;
                if self.hits + 1 >= cfg.min_hits {
                    self.state = Lifecycle::Confirmed;
                }
            }
            _ => {
                self.hits += 1;
                self.state = Lifecycle::Confirmed;
            }
        }
        self.last_det = det.bbox;
        self.last_keypoints.clone_from(&det.keypoints);
        self.score = det.score;
        self.last_frame = frame;
        if det.class.is_some() {
            self.class.clone_from(&det.class);
        }
        if let Some(new) = det.embedding.as_deref().and_then(normalised) {
            self.feature = match self.feature.take() {
                Some(old) if old.len() == new.len() => {
                    let a = cfg.feature_ema as f32;
                    normalised(
                        &old.iter()
                            .zip(&new)
                            .map(|(o, n)| a * o + (1.0 - a) * n)
                            .collect::<Vec<_>>(),
                    )
                }
                _ => Some(new),
            };
        }
        self.foot.update(&cfg.foot, det);
    }

    /// The COCO-17 keypoints of the last matched detection, when it had them (the 3D stage reads
    /// their confidences to tell a hidden foot from a visible one).
    pub fn keypoints(&self) -> Option<&[Keypoint; COCO17_KEYPOINTS]> {
        self.last_keypoints.as_deref()
    }

    /// Track id, unique within its tracker, starting at 1.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Lifecycle state.
    pub fn state(&self) -> Lifecycle {
        self.state
    }

    /// The box of the current state (after the latest update, or the prediction while lost).
    pub fn bbox(&self) -> BBox {
        BBox::from_xywh(self.mean[0], self.mean[1], self.mean[2], self.mean[3])
    }

    /// The box of the latest matched detection.
    pub fn detection_bbox(&self) -> BBox {
        self.last_det
    }

    /// The full Kalman state `[cx, cy, w, h, vcx, vcy, vw, vh]` and covariance.
    pub fn kalman_state(&self) -> (&Mean, &Covariance) {
        (&self.mean, &self.cov)
    }

    /// Score of the latest matched detection.
    pub fn score(&self) -> f64 {
        self.score
    }

    /// Class of the latest detection that named one.
    pub fn class(&self) -> Option<&str> {
        self.class.as_deref()
    }

    /// Frame of birth.
    pub fn start_frame(&self) -> u64 {
        self.start_frame
    }

    /// Last frame a detection was matched.
    pub fn last_frame(&self) -> u64 {
        self.last_frame
    }

    /// Smoothed appearance feature (unit length), if detections carried embeddings.
    pub fn feature(&self) -> Option<&[f32]> {
        self.feature.as_deref()
    }

    /// The smoothed **foot point** `[u, v]` in pixels (input's convention): the midpoint of the
    /// ankles when both are confident, the bottom centre of the box otherwise, Kalman-smoothed over
    /// the track's history (see [`crate::foot`]). While lost it is the prediction. This is the 2D
    /// point the 3D stage back-projects.
    pub fn foot_point(&self) -> [f64; 2] {
        self.foot.point()
    }

    /// 2×2 covariance of [`Self::foot_point`] in pixels² (row-major): how far to trust it. Grows
    /// while the track is lost; larger for box-bottom than for ankle measurements.
    pub fn foot_covariance(&self) -> [[f64; 2]; 2] {
        self.foot.covariance()
    }

    /// Whether the latest foot measurement came from the ankles or the box bottom.
    pub fn foot_source(&self) -> FootSource {
        self.foot.source()
    }
}
