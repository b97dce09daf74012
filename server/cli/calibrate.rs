//! `sitetwin calibrate --cameras CAMERAS.json --out CALIBRATED.json [--refine-focal] [--max-rmse PX]
//! [--keep-existing] [--json]`: fill in every camera's extrinsics (and, with `--refine-focal`, its
//! focal length) from its pixel ↔ site correspondences (`sitetwin_tracking::calibration`).
//!
//! Cameras with ≥ 4 correspondences are calibrated; cameras with extrinsics and no (or < 4)
//! correspondences, and with `--keep-existing` every camera that has extrinsics, are written as
//! they were. One line per camera is printed: id, solver, inliers/total, reprojection RMSE, and when
//! the input had extrinsics the rotation (°) and centre (m) difference to them; `--json` prints the
//! same as one JSON document. Any camera that cannot be calibrated (degenerate points, RMSE above
//! `--max-rmse`) stops the run with exit 2 and a message naming it, and no output is written. The
//! output is written to a temporary file beside it and renamed, so it is whole or absent.

use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;
use sitetwin_tracking::calibration::{calibrate_record, pose_difference, CalibrationOptions};
use sitetwin_tracking::camera::{CameraRecord, CamerasFile};

use super::CliError;

/// Arguments of `sitetwin calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// `cameras.json` (DESIGN.md) with intrinsics and correspondences.
    #[arg(long)]
    pub cameras: PathBuf,
    /// Where to write the calibrated `cameras.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// Also refine the focal length (one scale on fx and fy; aspect and principal point kept).
    #[arg(long)]
    pub refine_focal: bool,
    /// Refuse a camera whose inlier reprojection RMSE exceeds this many pixels.
    #[arg(long)]
    pub max_rmse: Option<f64>,
    /// Leave cameras that already have extrinsics as they are.
    #[arg(long)]
    pub keep_existing: bool,
    /// Print one JSON document instead of one line per camera.
    #[arg(long)]
    pub json: bool,
}

/// What happened to one camera.
#[derive(Debug, Clone, Serialize)]
pub struct CameraReport {
    /// Camera id.
    pub id: String,
    /// `calibrated` or `kept`.
    pub status: &'static str,
    /// Minimal solver that initialised the refinement (`epnp`, `planar`), when calibrated.
    pub solver: Option<String>,
    /// Inlier correspondences, when calibrated.
    pub inliers: Option<usize>,
    /// All correspondences.
    pub correspondences: usize,
    /// Inlier reprojection RMSE, pixels, when calibrated.
    pub rmse_px: Option<f64>,
    /// Rotation difference to the input extrinsics, degrees (when both exist).
    pub rotation_diff_deg: Option<f64>,
    /// Camera-centre difference to the input extrinsics, metres (when both exist).
    pub centre_diff_m: Option<f64>,
    /// Focal lengths written (fx, fy), pixels.
    pub focal_px: [f64; 2],
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<(), CliError> {
    if let Some(m) = args.max_rmse.filter(|m| !(m.is_finite() && *m > 0.0)) {
        return Err(CliError::BadInput(format!("--max-rmse must be a positive number of pixels, not {m}")));
    }
    let name = args.cameras.display().to_string();
    let text = std::fs::read_to_string(&args.cameras).map_err(|e| CliError::BadInput(format!("cannot read {name}: {e}")))?;
    let mut file = CamerasFile::parse(&text, &name).map_err(|e| CliError::BadInput(e.to_string()))?;
    let options = CalibrationOptions::default().with_refine_focal(args.refine_focal).with_max_rmse_px(args.max_rmse);
    let reports = file
        .cameras
        .iter_mut()
        .map(|record| calibrate_one(record, &options, args.keep_existing))
        .collect::<Result<Vec<_>, _>>()?;
    write_atomically(&args.out, &file.to_json())?;
    print_reports(&reports, args.json)
}

/// Calibrates (or keeps) one record in place.
fn calibrate_one(record: &mut CameraRecord, options: &CalibrationOptions, keep_existing: bool) -> Result<CameraReport, CliError> {
    let mut report = CameraReport {
        id: record.id.clone(),
        status: "kept",
        solver: None,
        inliers: None,
        correspondences: record.correspondences.len(),
        rmse_px: None,
        rotation_diff_deg: None,
        centre_diff_m: None,
        focal_px: [record.intrinsics.fx, record.intrinsics.fy],
    };
    let keep = record.extrinsics.is_some() && (keep_existing || record.correspondences.len() < 4);
    if keep {
        return Ok(report);
    }
    let c = calibrate_record(record, options).map_err(|e| CliError::BadInput(e.to_string()))?;
    if let Some(before) = &record.extrinsics {
        let (deg, m) = pose_difference(&c.extrinsics, before);
        report.rotation_diff_deg = Some(deg);
        report.centre_diff_m = Some(m);
    }
    report.status = "calibrated";
    report.solver = Some(c.solver.to_string());
    report.inliers = Some(c.inlier_count());
    report.rmse_px = Some(c.rmse_px);
    report.focal_px = [c.intrinsics.fx, c.intrinsics.fy];
    record.extrinsics = Some(c.extrinsics);
    record.intrinsics = c.intrinsics;
    Ok(report)
}

/// Writes `text` to a temporary file beside `path`, flushes it to disk, then renames it over `path`.
fn write_atomically(path: &Path, text: &str) -> Result<(), CliError> {
    let failed = |what: &str, e: std::io::Error| CliError::Failed(format!("cannot {what} {}: {e}", path.display()));
    let file_name = path.file_name().ok_or_else(|| CliError::BadInput(format!("--out {} is not a file path", path.display())))?;
    let tmp = path.with_file_name(format!(".{}.tmp-{}", file_name.to_string_lossy(), std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.write_all(b"\n")?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        failed("write", e)
    })
}

fn print_reports(reports: &[CameraReport], json: bool) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    let io = |e: std::io::Error| CliError::Failed(format!("cannot write to stdout: {e}"));
    if json {
        let doc = serde_json::json!({ "cameras": reports });
        writeln!(out, "{}", serde_json::to_string_pretty(&doc).map_err(|e| CliError::Failed(e.to_string()))?).map_err(io)?;
        return Ok(());
    }
    for r in reports {
        let mut line = format!("{}: {}", r.id, r.status);
        if let (Some(solver), Some(inliers), Some(rmse)) = (&r.solver, r.inliers, r.rmse_px) {
            line += &format!(" solver={solver} inliers={inliers}/{} rmse={rmse:.3}px", r.correspondences);
        }
        if let (Some(deg), Some(m)) = (r.rotation_diff_deg, r.centre_diff_m) {
            line += &format!(" vs-input: rotation={deg:.4}° centre={m:.4}m");
        }
        writeln!(out, "{line}").map_err(io)?;
    }
    Ok(())
}
