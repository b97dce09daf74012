//! `sitetwin track`: run the per-camera BoT-SORT tracker over a detections file and write
//! MOTChallenge results.
//!
//! Input is MOTChallenge `det.txt` (`frame,-1,x,y,w,h,score,…`) or the DESIGN.md JSONL detections
//! (recognised from the first character). Output keeps the input's frame numbers and pixel
//! convention. Frames missing from the input are fed to the tracker as empty frames (from frame 1
//! for MOTChallenge, which is 1-based; from the first listed frame for JSONL), so the lost-track
//! buffer counts real frames. Causal by default: each frame's rows use only frames up to it and list
//! the tracks confirmed at that frame. `--offline` adds look-ahead post-processing: tracks shorter than
//! 5 frames are dropped and gaps of up to 10 frames interpolated.

use std::path::PathBuf;

use sitetwin_tracking::io::mot::{self, MotKind};
use sitetwin_tracking::io::{self as tio, FrameDetections, jsonl};
use sitetwin_tracking::offline::OfflineConfig;
use sitetwin_tracking::sequence::{track_sequence, track_sequence_offline};
use sitetwin_tracking::{Preset, TrackerConfig, TrackingError};

use super::CliError;

/// Arguments of `sitetwin track`.
#[derive(Debug, clap::Args)]
pub struct TrackArgs {
    /// Detections: MOTChallenge det.txt or JSONL detections (one camera, or pick with --camera).
    #[arg(long)]
    pub det: PathBuf,
    /// Where to write the MOTChallenge result file.
    #[arg(long)]
    pub out: PathBuf,
    /// Frame rate of the stream (scales the lost-track buffer).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Parameter preset: paper (BoT-SORT's thresholds), ultralytics (botsort.yaml) or default (ours).
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// TOML file overriding preset parameters (keys as in `TrackerConfig`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Camera to track when the JSONL file holds several.
    #[arg(long)]
    pub camera: Option<String>,
    /// Allow look-ahead post-processing (drop tracks under 5 frames, interpolate gaps up to 10).
    #[arg(long)]
    pub offline: bool,
}

fn bad(e: TrackingError) -> CliError {
    CliError::BadInput(e.to_string())
}

/// Reads a detections file into frames.
pub fn read_detections(
    path: &std::path::Path,
    camera: Option<&str>,
) -> Result<(Vec<FrameDetections>, bool), CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::BadInput(format!("cannot read {}: {e}", path.display())))?;
    let name = path.display().to_string();
    if tio::looks_like_jsonl(&text) {
        Ok((jsonl::parse(&text, &name, camera).map_err(bad)?, false))
    } else {
        if camera.is_some() {
            return Err(CliError::BadInput(
                "--camera applies to JSONL detections only".into(),
            ));
        }
        let rows = mot::parse(&text, &name, MotKind::Detections).map_err(bad)?;
        Ok((mot::group_detections(&rows), true))
    }
}

/// Builds the tracker config from a preset name and an optional TOML file.
pub fn load_config(
    preset: &str,
    file: Option<&std::path::Path>,
) -> Result<TrackerConfig, CliError> {
    let p: Preset = preset.parse().map_err(bad)?;
    let base = TrackerConfig::preset(p);
    match file {
        None => Ok(base),
        Some(f) => {
            let text = std::fs::read_to_string(f)
                .map_err(|e| CliError::BadInput(format!("cannot read {}: {e}", f.display())))?;
            TrackerConfig::from_toml_over(&text, &base)
                .map_err(|e| CliError::BadInput(format!("{}: {e}", f.display())))
        }
    }
}

/// Entry point of `sitetwin track`.
pub fn run(args: &TrackArgs) -> Result<(), CliError> {
    let cfg = load_config(&args.preset, args.config.as_deref())?;
    let (frames, is_mot) = read_detections(&args.det, args.camera.as_deref())?;
    let first = if is_mot {
        1
    } else {
        frames.first().map(|f| f.frame).unwrap_or(0)
    };
    let run = if args.offline {
        track_sequence_offline(&frames, first, cfg, args.fps, &OfflineConfig::default())
    } else {
        track_sequence(&frames, first, cfg, args.fps)
    }
    .map_err(bad)?;
    let (rows, seconds, updates) = (run.rows, run.update_seconds, run.updates);
    std::fs::write(&args.out, mot::format_results(&rows))
        .map_err(|e| CliError::Failed(format!("cannot write {}: {e}", args.out.display())))?;
    let fps = if seconds > 0.0 {
        updates as f64 / seconds
    } else {
        f64::INFINITY
    };
    eprintln!(
        "tracked {updates} frames in {:.1} ms of update() ({fps:.0} frames/s); wrote {} rows to {}",
        seconds * 1e3,
        rows.len(),
        args.out.display()
    );
    Ok(())
}
