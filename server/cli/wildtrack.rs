//! `sitetwin wildtrack`: convert the WILDTRACK dataset into `cameras.json`, `detections.jsonl`,
//! `truth.jsonl`, `map.ply` and `manifest.json` (see `sitetwin_tracking::datasets::wildtrack`),
//! and print how well the shipped calibration explains the annotations.

use std::path::{Path, PathBuf};

use sitetwin_tracking::TrackingError;
use sitetwin_tracking::datasets::wildtrack::{CameraCheck, WildtrackImport, WildtrackOptions, check_calibration, import};

use super::CliError;

/// Arguments of `sitetwin wildtrack`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The dataset directory (with `calibrations/` and `annotations_positions/`).
    #[arg(long)]
    pub data: PathBuf,
    /// Output directory (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Probability of dropping each box.
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    /// Standard deviation of the noise added to each box coordinate, pixels.
    #[arg(long, default_value_t = 0.0)]
    pub jitter: f64,
    /// Seed for drop-out and jitter.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Correspondences per camera (from the annotations) written into cameras.json.
    #[arg(long, default_value_t = 12)]
    pub correspondences: usize,
    /// Ground map point spacing, metres.
    #[arg(long, default_value_t = 0.05)]
    pub map_spacing: f64,
}

/// Every import failure is about the dataset given (missing or malformed files, bad settings).
fn bad(e: TrackingError) -> CliError {
    CliError::BadInput(e.to_string())
}

fn write(path: &Path, text: &str) -> Result<(), CliError> {
    std::fs::write(path, text).map_err(|e| CliError::Failed(format!("cannot write {}: {e}", path.display())))
}

fn jsonl<T>(lines: &[T], f: impl Fn(&T) -> String) -> String {
    let mut s: String = lines.iter().map(|l| f(l) + "\n").collect();
    s.shrink_to_fit();
    s
}

fn manifest(args: &Args, imp: &WildtrackImport, checks: &[CameraCheck]) -> serde_json::Value {
    serde_json::json!({
        "dataset": "WILDTRACK",
        "source": args.data.display().to_string(),
        "files": {
            "cameras.json": "7 cameras (ids = WILDTRACK names, view order CVLab1..4, IDIAP1..3): intrinsic_zero intrinsics, shipped extrinsics in metres, correspondences = box bottom-centre pixel <-> annotated ground position",
            "detections.jsonl": "one line per camera per annotated frame, sorted by t then camera; t = frame number / 10 s; the annotated boxes (clipped, after drop/jitter), score 1, class person",
            "truth.jsonl": "fused-objects format at each annotated frame: id p<personID>, class person, ground position (z = 0), method truth",
            "map.ply": "flat ground grid z = 0 over the dataset grid and every annotated position, plus 2 m",
            "manifest.json": "this file"
        },
        "settings": imp.options,
        "counts": imp.counts,
        "calibration_check": checks,
    })
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<(), CliError> {
    let options = WildtrackOptions {
        drop: args.drop,
        jitter: args.jitter,
        seed: args.seed,
        correspondences: args.correspondences,
        map_spacing: args.map_spacing,
    };
    let imp = import(&args.data, &options).map_err(bad)?;
    let checks = check_calibration(&imp).map_err(bad)?;
    std::fs::create_dir_all(&args.out).map_err(|e| CliError::Failed(format!("cannot create {}: {e}", args.out.display())))?;
    write(&args.out.join("cameras.json"), &(imp.cameras.to_json() + "\n"))?;
    write(&args.out.join("detections.jsonl"), &jsonl(&imp.detections, |l| l.to_json()))?;
    write(&args.out.join("truth.jsonl"), &jsonl(&imp.truth, |l| l.to_json()))?;
    let map = args.out.join("map.ply");
    sitetwin_registration::io::write_ply(&map, &imp.map, true).map_err(|e| CliError::Failed(format!("cannot write {}: {e}", map.display())))?;
    let man = serde_json::to_string_pretty(&manifest(args, &imp, &checks)).map_err(|e| CliError::Failed(format!("manifest: {e}")))?;
    write(&args.out.join("manifest.json"), &(man + "\n"))?;
    let c = &imp.counts;
    println!(
        "{} frames, {} persons, {} boxes ({} dropped), {} detections, map {} points -> {}",
        c.frames,
        c.persons,
        c.boxes,
        c.dropped,
        c.detections,
        c.map_points,
        args.out.display()
    );
    println!("shipped calibration vs annotations (boxes clear of the border):");
    for k in &checks {
        println!(
            "  {:<7} {:>5} boxes  projection median {:>6.2} px  ground median {:.3} m  p90 {:.3} m",
            k.camera, k.boxes, k.median_projection_px, k.median_ground_m, k.p90_ground_m
        );
    }
    Ok(())
}
