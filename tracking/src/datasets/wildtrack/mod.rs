//! The WILDTRACK dataset as sitetwin inputs: `cameras.json`, `detections.jsonl`, `truth.jsonl`
//! and a flat ground map, so `calibrate` / `fuse` / `eval-3d` run on it unchanged.
//!
//! Decisions:
//! - **Calibration**: the `intrinsic_zero` matrices (the annotations are on undistorted images)
//!   and the shipped extrinsics, centimetres → metres (`calibration.rs`). View `v` of the annotations
//!   is camera [`CAMERAS`]`[v]` (C1…C7 = CVLab1…4, IDIAP1…3); the tests check it by projecting the
//!   annotated ground positions onto the boxes' bottoms.
//! - **Correspondences** for calibrating from the data instead: per camera, `K` box bottom-centres
//!   ↔ annotated ground positions chosen by farthest-point sampling in pixel space among the boxes
//!   clear of the image border (a box cut by the border has no true bottom), starting from the box
//!   nearest the image centre — deterministic and spread over the image, as a user would click.
//! - **Detections**: every visible box of a view, clipped to the image, score 1, class `person`;
//!   optionally dropped (probability `drop`) and jittered (N(0, `jitter`) px per coordinate) with a
//!   seeded generator (`noise.rs`). One line per camera per annotated frame, even when empty, so the
//!   tracker sees time pass. `t` = frame number / 10 s (WILDTRACK's 10 fps numbering); `frame` =
//!   frame number / 5 (the annotation step) when every frame number is a multiple of 5, else the
//!   frame number itself.
//! - **Truth**: the fused-objects format, id `p<personID>`, method `truth`.
//! - **Map**: a z = 0 grid over the dataset's ground grid (X −3…9 m, Y −9…27 m) and every
//!   annotated position, plus a 2 m margin.

mod annotations;
mod calibration;
mod check;
mod noise;
mod outputs;
mod xml;

use std::path::Path;

use serde::Serialize;
use sitetwin_registration::PointCloud;

pub use annotations::{AnnotatedFrame, Person, ground_position};
pub use check::{CameraCheck, check_calibration};
pub use outputs::{DetectionRecord, DetectionsLine};

use crate::camera::CamerasFile;
use crate::error::{Result, TrackingError};
use crate::io::objects::ObjectsLine;

/// Camera names in view order.
pub const CAMERAS: [&str; VIEWS] = ["CVLab1", "CVLab2", "CVLab3", "CVLab4", "IDIAP1", "IDIAP2", "IDIAP3"];
/// Number of views.
pub const VIEWS: usize = 7;
/// Image width, pixels.
pub const WIDTH: u32 = 1920;
/// Image height, pixels.
pub const HEIGHT: u32 = 1080;
/// Ground grid cells along X.
pub const GRID_COLS: i64 = 480;
/// Ground grid cells along Y.
pub const GRID_ROWS: i64 = 1440;
/// Ground grid spacing, metres.
pub const GRID_SPACING: f64 = 0.025;
/// Ground grid origin (X, Y), metres.
pub const GRID_ORIGIN: [f64; 2] = [-3.0, -9.0];
/// Video frames per second of WILDTRACK's frame numbering.
pub const FPS: f64 = 10.0;
/// Margin of the ground map around the annotated area, metres.
pub const MAP_MARGIN: f64 = 2.0;
/// Most points a ground map may have (a guard against a tiny `map_spacing`).
pub const MAX_MAP_POINTS: usize = 50_000_000;

/// Importer settings. `Default`: no drop-out, no jitter, seed 0, 12 correspondences per camera,
/// 5 cm map spacing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WildtrackOptions {
    /// Probability of dropping each box, in [0, 1]. Default 0.
    pub drop: f64,
    /// Standard deviation of the Gaussian noise added to each box coordinate, pixels. Default 0.
    pub jitter: f64,
    /// Seed of drop-out and jitter. Default 0.
    pub seed: u64,
    /// Correspondences per camera. Default 12.
    pub correspondences: usize,
    /// Ground map point spacing, metres. Default 0.05.
    pub map_spacing: f64,
}

impl Default for WildtrackOptions {
    fn default() -> Self {
        WildtrackOptions { drop: 0.0, jitter: 0.0, seed: 0, correspondences: 12, map_spacing: 0.05 }
    }
}

impl WildtrackOptions {
    fn validate(&self) -> Result<()> {
        if !(0.0..=1.0).contains(&self.drop) {
            return Err(TrackingError::Input(format!("drop {} must be a probability in [0, 1]", self.drop)));
        }
        if !(self.jitter.is_finite() && (0.0..=1e4).contains(&self.jitter)) {
            return Err(TrackingError::Input(format!("jitter {} px must be finite, ≥ 0 and ≤ 10000", self.jitter)));
        }
        if !(self.map_spacing.is_finite() && self.map_spacing > 0.0) {
            return Err(TrackingError::Input(format!("map spacing {} m must be positive and finite", self.map_spacing)));
        }
        Ok(())
    }
}

/// Counts for the manifest.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ImportCounts {
    /// Annotated frames read.
    pub frames: u64,
    /// Distinct person ids.
    pub persons: u64,
    /// Person × frame annotations.
    pub positions: u64,
    /// Visible boxes over all views.
    pub boxes: u64,
    /// Boxes dropped by `drop`.
    pub dropped: u64,
    /// Detections written.
    pub detections: u64,
    /// Map points.
    pub map_points: u64,
}

/// Everything the importer produces, in memory; the CLI writes it out.
#[derive(Debug, Clone)]
pub struct WildtrackImport {
    /// Cameras with shipped extrinsics and sampled correspondences.
    pub cameras: CamerasFile,
    /// One line per camera per annotated frame, sorted by `t` then camera.
    pub detections: Vec<DetectionsLine>,
    /// Ground truth, one line per annotated frame.
    pub truth: Vec<ObjectsLine>,
    /// The flat ground map.
    pub map: PointCloud,
    /// The annotations as read.
    pub frames: Vec<AnnotatedFrame>,
    /// The settings used.
    pub options: WildtrackOptions,
    /// Counts.
    pub counts: ImportCounts,
}

/// Reads the dataset at `dir` (with `calibrations/` and `annotations_positions/`) and builds all
/// outputs. Any number of annotation files; errors name the file on malformed input.
pub fn import(dir: &Path, options: &WildtrackOptions) -> Result<WildtrackImport> {
    options.validate()?;
    let mut cameras = calibration::read_cameras(dir)?;
    let frames = annotations::read_all(dir)?;
    for (view, cam) in cameras.iter_mut().enumerate() {
        cam.correspondences = outputs::correspondences(&frames, view, options.correspondences);
    }
    let mut counts = ImportCounts { frames: frames.len() as u64, ..Default::default() };
    let detections = outputs::detections(&frames, options, &mut counts);
    let truth = outputs::truth(&frames);
    let map = outputs::ground_map(&frames, options.map_spacing)?;
    let mut ids = std::collections::HashSet::new();
    for f in &frames {
        counts.positions += f.people.len() as u64;
        ids.extend(f.people.iter().map(|p| p.person_id));
    }
    counts.persons = ids.len() as u64;
    counts.map_points = map.len() as u64;
    Ok(WildtrackImport { cameras: CamerasFile { cameras }, detections, truth, map, frames, options: options.clone(), counts })
}

/// Reads a file as text; returns it and its display name.
fn read_text(path: &Path) -> Result<(String, String)> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| TrackingError::Io { context: name.clone(), source: e })?;
    Ok((text, name))
}
