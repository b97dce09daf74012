//! `sitetwin-tracking`: from camera detections to tracks, and how good those tracks are.
//!
//! The per-camera tracker is BoT-SORT (Aharon et al. 2022) re-written as small pure pieces, split as
//! ByteTrack/BoT-SORT split theirs but with the state in one place:
//! [`kalman`] (stateless filter), [`matching`] (cost matrices), [`assignment`] (optimal assignment
//! with a cost limit), [`track`] (one lifecycle enum), [`tracker`] (the numbered `update()` steps),
//! [`config`] (presets + TOML), [`gmc`] (applying a supplied camera-motion affine), [`foot`] (the
//! worker's foot point and its pixel covariance, consumed by the 3D stage), [`detection`] (input
//! type), [`io`] (MOTChallenge and JSONL files) and [`mot_metrics`] (CLEAR-MOT, identity metrics
//! and HOTA with py-motmetrics' conventions).
//!
//! The crate knows nothing of HTTP or databases.
#![deny(missing_docs)]

pub mod assignment;
pub mod camera;
pub mod config;
pub mod detection;
pub mod error;
pub mod foot;
pub mod gmc;
pub mod io;
pub mod kalman;
pub mod matching;
pub mod mot_metrics;
pub mod offline;
pub mod sequence;
pub mod track;
pub mod tracker;

pub use config::{Preset, TrackerConfig};
pub use detection::{BBox, Detection};
pub use error::{Result, TrackingError};
pub use gmc::Affine2;
pub use track::{Lifecycle, Track};
pub use tracker::Tracker;
