//! `sitetwin-tracking`: from camera detections to tracks, and how good those tracks are.
//!
//! The per-camera tracker is BoT-SORT (Aharon et al. 2022) re-written as small pure pieces, split as
//! ByteTrack/BoT-SORT split theirs but with the state in one place:
//! [`kalman`] (stateless filter), [`matching`] (cost matrices), [`assignment`] (optimal assignment
//! with a cost limit), [`track`] (one lifecycle enum), [`tracker`] (the numbered `update()` steps),
//! [`config`] (presets + TOML), [`gmc`] (camera motion: measured from the frames, applied to
//! the track states), [`foot`] (the worker's foot point and its pixel covariance, consumed by the
//! 3D stage), [`detection`] (input type), [`io`] (MOTChallenge and JSONL files) and
//! [`mot_metrics`] (CLEAR-MOT, identity metrics and HOTA with py-motmetrics' conventions).
//!
//! How it is measured (all on the shared MOT15 sequences, same public detections):
//! - `cargo run --release -p sitetwin-tracking --example mot15 -- paper default --offline` prints
//!   per-sequence MOTA / IDF1 / IDSW / HOTA and single-threaded `update()` frames/s;
//! - `tests/mot15_reference.rs`: the `paper` preset within 1 point of ultralytics BoT-SORT's
//!   published reference figures, the `default` preset better overall on MOTA, IDF1 and IDSW;
//! - `tests/eval_mot_vs_motmetrics.rs` and `tests/hota_vs_trackeval.rs`: our metrics against
//!   py-motmetrics 1.4 and TrackEval (when `scripts/mot_venv.sh` / `scripts/mot_hota_venv.sh` made
//!   their venvs);
//! - `scripts/mot_compare.sh`: ultralytics BOTSORT/BYTETracker next to `sitetwin track` (large venv).
//!
//! From pixels to the map (issue #6), one concept per module:
//! [`camera`] (pinhole + OpenCV distortion, `cameras.json`), [`calibration`] (EPnP / planar
//! homography in RANSAC, Levenberg–Marquardt on reprojection error), [`surface`] (the site map as a
//! ray-marching structure and a terrain model), [`homography`] (the paper's ground-plane baseline),
//! [`backproject`] (foot pixel → ground point with its covariance, occlusion checks and the
//! upper-body fallback), [`fusion`] (the multi-view object store), [`multiview`] (trackers →
//! back-projection → fusion for a whole site), [`metrics3d`] (time-synchronised ATE, 3D MOTA/IDF1)
//! and [`datasets`] (WILDTRACK as our files). `sitetwin calibrate`, `fuse` and `eval-3d` are their
//! command-line faces; `examples/bench_rays.rs` and `examples/bench_fusion.rs` measure them.
//!
//! From video to detections (issue #9): [`image`] (RGB frames) and [`detector`] (YOLOv8/YOLO11
//! detection and pose models and ReID embeddings through ONNX Runtime, behind the `onnx` feature;
//! letterbox, decoding and NMS always built).
//!
//! The crate knows nothing of HTTP or databases.
#![deny(missing_docs)]

pub mod assignment;
pub mod backproject;
pub mod calibration;
pub mod camera;
pub mod config;
pub mod datasets;
pub mod detection;
pub mod detector;
pub mod error;
pub mod foot;
pub mod fusion;
pub mod gmc;
pub mod homography;
pub mod image;
pub mod io;
pub mod kalman;
pub mod matching;
pub mod metrics3d;
pub mod mot_metrics;
pub mod multiview;
pub mod offline;
pub mod sequence;
pub mod surface;
pub mod track;
pub mod tracker;

pub use config::{Preset, TrackerConfig};
pub use detection::{BBox, Detection};
pub use error::{Result, TrackingError};
pub use gmc::Affine2;
pub use track::{Lifecycle, Track};
pub use tracker::Tracker;
