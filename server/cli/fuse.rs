//! `sitetwin fuse`: cameras' detections → per-camera tracks → 3D positions in the map → fused
//! objects, offline and as fast as it can.
//!
//! Inputs are DESIGN.md files: `cameras.json` (a camera without extrinsics is calibrated from its
//! correspondences first, exactly as `sitetwin calibrate` does), the site map in any cloud format we
//! read (site frame), and the detections JSONL of all cameras. Output is the fused-objects JSONL,
//! one line per distinct input timestamp (or per tick of `--step`), written atomically.
//! `--method homography` replaces ray marching by the paper's baseline: per camera, a ground-plane
//! homography fitted to its correspondences that lie on the map's ground.
//! Since the whole recording is at hand, each line's objects are smoothed with the frames of the
//! next `--smoothing-lag` seconds too (default 2 s; 0 gives what the live server would have said).

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use sitetwin_registration::io::read_file;
use sitetwin_tracking::calibration::{calibrate_record, CalibrationOptions};
use sitetwin_tracking::camera::{Camera, CameraRecord, CamerasFile};
use sitetwin_tracking::homography::{ground_correspondences, GroundHomography};
use sitetwin_tracking::fusion::FusionConfig;
use sitetwin_tracking::io::jsonl;
use sitetwin_tracking::io::objects::{FusedObject, ObjectSource, ObjectsLine};
use sitetwin_tracking::io::FrameDetections;
use sitetwin_tracking::multiview::frame_rate::estimate_fps;
use sitetwin_tracking::multiview::refine::{RefineOptions, refine_extrinsics};
use sitetwin_tracking::multiview::{Cadence, CameraFrame, CameraSetup, Method, PipelineConfig, SitePipeline, Step};
use sitetwin_tracking::surface::{SurfaceConfig, SurfaceMap};

use super::CliError;

/// Arguments of `sitetwin fuse`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Calibrated cameras (DESIGN.md `cameras.json`).
    #[arg(long)]
    pub cameras: PathBuf,
    /// The site map (LAS/LAZ/PLY/PCD/E57/XYZ, site frame).
    #[arg(long)]
    pub map: PathBuf,
    /// Detections of all cameras (DESIGN.md JSONL).
    #[arg(long)]
    pub detections: PathBuf,
    /// Where to write the fused objects (JSONL).
    #[arg(long)]
    pub out: PathBuf,
    /// raymarch (default) or homography (the paper's baseline).
    #[arg(long, default_value = "raymarch")]
    pub method: String,
    /// Cameras' frame rate, when the timestamps do not give it.
    #[arg(long)]
    pub fps: Option<f64>,
    /// Emit a line every S seconds (t = k·S) instead of at each input timestamp.
    #[arg(long)]
    pub step: Option<f64>,
    /// Tracker preset (paper, ultralytics, default).
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// TOML file overriding any of the per-camera tracker's parameters on top of the preset
    /// (`sitetwin_tracking::config::TrackerConfig`'s fields; unknown keys are an error).
    #[arg(long)]
    pub tracker_config: Option<PathBuf>,
    /// TOML file overriding any of the fusion parameters (`sitetwin_tracking::fusion::FusionConfig`'s
    /// fields, e.g. `person_gate = 1.5`). Its values are final: they replace the frame-rate-scaled
    /// defaults rather than being scaled themselves.
    #[arg(long)]
    pub fusion_config: Option<PathBuf>,
    /// Smooth each object's track with the frames after each line too, up to this many seconds
    /// ahead (fixed-lag Rauch–Tung–Striebel over the fusion's filter states). 0: every line from
    /// the frames up to its time only, as the live server reports it.
    #[arg(long, default_value_t = 2.0)]
    pub smoothing_lag: f64,
    /// Re-ordering window for frames out of time order, seconds.
    #[arg(long, default_value_t = 0.2)]
    pub latency: f64,
    /// Ray-march hit threshold τ, metres.
    #[arg(long, default_value_t = 0.1)]
    pub hit_threshold: f64,
    /// Keep the cameras' extrinsics as given. By default a first pass refines them from the people
    /// two or more cameras saw at once (see `refine_first`), and the output comes from a second.
    #[arg(long)]
    pub no_refine_extrinsics: bool,
    /// Also write the cameras as fused (refined extrinsics where the refinement moved them,
    /// calibrated ones where CAMERAS had none) to this file, in `cameras.json` format: keep the
    /// refined calibration, or feed it to later runs with `--no-refine-extrinsics`.
    #[arg(long)]
    pub write_cameras: Option<PathBuf>,
}

fn bad(e: impl std::fmt::Display) -> CliError {
    CliError::BadInput(e.to_string())
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<(), CliError> {
    let started = Instant::now();
    let method = match args.method.as_str() {
        "raymarch" => Method::Raymarch,
        "homography" => Method::Homography,
        other => return Err(CliError::BadInput(format!("--method {other:?}: use raymarch or homography"))),
    };
    // Checked before any file is read: a typo should not wait for the map and the refinement.
    let smoothing_lag = match args.smoothing_lag {
        0.0 => None,
        lag if lag.is_finite() && lag > 0.0 => Some(lag),
        lag => return Err(CliError::BadInput(format!("--smoothing-lag {lag} must be 0 (off) or a positive number of seconds"))),
    };
    let cameras_text = std::fs::read_to_string(&args.cameras).map_err(|e| bad(format!("cannot read {}: {e}", args.cameras.display())))?;
    let cameras = CamerasFile::parse(&cameras_text, &args.cameras.display().to_string()).map_err(bad)?;
    let det_text = std::fs::read_to_string(&args.detections).map_err(|e| bad(format!("cannot read {}: {e}", args.detections.display())))?;
    let lines = jsonl::parse_all(&det_text, &args.detections.display().to_string()).map_err(bad)?;
    drop(det_text);

    let (cloud, _) = read_file(&args.map).map_err(|e| bad(format!("{}: {e}", args.map.display())))?;
    let surface_config = SurfaceConfig { hit_threshold: args.hit_threshold, voxel: args.hit_threshold, ..SurfaceConfig::default() };
    let map = Arc::new(SurfaceMap::build(&cloud.points, surface_config).map_err(|e| bad(format!("{}: {e}", args.map.display())))?);
    drop(cloud);
    let map_built = started.elapsed();

    let mut setups = Vec::new();
    for rec in &cameras.cameras {
        let camera = match rec.camera().map_err(bad)? {
            Some(c) => c,
            // No extrinsics: calibrate from the correspondences now, as `sitetwin calibrate` would.
            None => {
                let cal = calibrate_record(rec, &CalibrationOptions::default()).map_err(|e| bad(format!("{e} (or give its extrinsics in {})", args.cameras.display())))?;
                eprintln!("fuse: camera {:?} calibrated from {} correspondences ({} inliers, reprojection RMSE {:.2} px)", rec.id, rec.correspondences.len(), cal.inlier_count(), cal.rmse_px);
                Camera::new(rec.width, rec.height, cal.intrinsics, cal.extrinsics).map_err(bad)?
            }
        };
        let homography = if method == Method::Homography {
            let ground = ground_correspondences(&map, &rec.correspondences, 0.15);
            let h = GroundHomography::fit(&rec.intrinsics, &ground).map_err(|e| bad(format!("camera {:?}: ground homography: {e}", rec.id)))?;
            Some(h)
        } else {
            None
        };
        setups.push(CameraSetup { name: rec.id.clone(), camera, homography, tracker: None });
    }
    let index: HashMap<&str, usize> = cameras.cameras.iter().enumerate().map(|(i, c)| (c.id.as_str(), i)).collect();
    if let Some((name, _)) = lines.iter().find(|(c, _)| !index.contains_key(c.as_str())) {
        return Err(CliError::BadInput(format!("{}: detections for camera {name:?}, which {} does not have", args.detections.display(), args.cameras.display())));
    }
    if let Some((name, f)) = lines.iter().find(|(_, f)| f.t.is_none()) {
        return Err(CliError::BadInput(format!("{}: camera {name:?} frame {} has no timestamp t (fusion needs one per frame)", args.detections.display(), f.frame)));
    }
    let fps = match args.fps {
        Some(f) if f.is_finite() && f > 0.0 => f,
        Some(f) => return Err(CliError::BadInput(format!("--fps {f} must be a positive number"))),
        None => estimate_fps(lines.iter().map(|(c, f)| (c.as_str(), f.frame, f.t.unwrap_or_default())))
            .ok_or_else(|| CliError::BadInput("cannot tell the frame rate from the timestamps; give --fps".into()))?,
    };
    let mut config = PipelineConfig::new(method, fps);
    config.tracker = super::track::load_config(&args.preset, args.tracker_config.as_deref())?;
    if let Some(f) = &args.fusion_config {
        let text = std::fs::read_to_string(f).map_err(|e| bad(format!("cannot read {}: {e}", f.display())))?;
        config.fusion = FusionConfig::from_toml_over(&text, &config.fusion).map_err(|e| bad(format!("{}: {e}", f.display())))?;
    }
    config.latency = args.latency;
    if let Some(s) = args.step {
        config.cadence = Cadence::Fixed(s);
    }
    if method == Method::Raymarch && !args.no_refine_extrinsics && setups.len() >= 2 {
        refine_first(&mut setups, &cameras.cameras, &map, &config, &lines, &index)?;
    }
    if let Some(path) = &args.write_cameras {
        write_cameras(path, &cameras, &setups)?;
    }
    config.smoothing_lag = smoothing_lag;
    let mut pipeline = SitePipeline::new(setups, Some(map), config).map_err(bad)?;
    let names: Vec<String> = pipeline.camera_names().into_iter().map(str::to_string).collect();

    let tmp = args.out.with_extension("jsonl.partial");
    let file = std::fs::File::create(&tmp).map_err(|e| CliError::Failed(format!("cannot write {}: {e}", tmp.display())))?;
    let mut out = std::io::BufWriter::new(file);
    let mut written = 0usize;
    let mut write = |steps: Vec<Step>, out: &mut std::io::BufWriter<std::fs::File>| -> Result<(), CliError> {
        for s in steps {
            writeln!(out, "{}", to_line(&s, &names).to_json()).map_err(|e| CliError::Failed(format!("writing {}: {e}", tmp.display())))?;
            written += 1;
        }
        Ok(())
    };
    let n_frames = lines.len();
    for (name, f) in lines {
        let frame = CameraFrame { camera: index[name.as_str()], frame: f.frame, t: f.t.unwrap_or_default(), detections: f.detections, motion: f.motion };
        let steps = pipeline.push(frame).map_err(bad)?;
        write(steps, &mut out)?;
    }
    let steps = pipeline.finish().map_err(bad)?;
    write(steps, &mut out)?;
    out.flush().map_err(|e| CliError::Failed(format!("writing {}: {e}", tmp.display())))?;
    drop(out);
    std::fs::rename(&tmp, &args.out).map_err(|e| CliError::Failed(format!("cannot move {} to {}: {e}", tmp.display(), args.out.display())))?;

    let s = pipeline.stats();
    let f = pipeline.fusion().stats();
    let secs = started.elapsed().as_secs_f64();
    eprintln!(
        "fuse: {} frames of {} cameras at {fps:.2} fps, {} observations ({} degraded, {} unplaced), {} late frames; objects: {} started, {} merged, {} re-entries, {} triangulated updates; {written} lines → {}; map {:.2} s, total {secs:.2} s",
        n_frames,
        names.len(),
        s.observations,
        s.degraded,
        s.unplaced,
        s.late_frames,
        f.created,
        f.merged,
        f.reentries,
        f.triangulated,
        display(&args.out),
        map_built.as_secs_f64(),
    );
    Ok(())
}

/// The first pass: refines the extrinsics of `setups` from the people two or more cameras saw
/// together ([`refine_extrinsics`]), so the output comes from a second pass with the refined
/// cameras. Offline fusion sees the whole recording before it writes a line, so it can afford
/// to run the pipeline twice. Prints one line per camera on stderr.
fn refine_first(
    setups: &mut [CameraSetup],
    records: &[CameraRecord],
    map: &Arc<SurfaceMap>,
    config: &PipelineConfig,
    lines: &[(String, FrameDetections)],
    index: &HashMap<&str, usize>,
) -> Result<(), CliError> {
    let frames = lines.iter().map(|(name, f)| CameraFrame {
        camera: index[name.as_str()],
        frame: f.frame,
        t: f.t.unwrap_or_default(),
        detections: f.detections.clone(),
        motion: f.motion,
    });
    let clicks: Vec<_> = records.iter().map(|r| r.correspondences.as_slice()).collect();
    let failed = |e: sitetwin_tracking::TrackingError| CliError::Failed(format!("extrinsics refinement: {e}"));
    let result = refine_extrinsics(setups, &clicks, map, config, frames, &RefineOptions::default()).map_err(failed)?;
    for (setup, c) in setups.iter().zip(&result.cameras) {
        let o = &c.outcome;
        match &o.kept_because {
            None => eprintln!(
                "fuse: camera {:?} refined from {} shared sightings: moved {:.3}° / {:.3} m; clicks {:.2} → {:.2} px, feet {:.2} → {:.2} px",
                setup.name, o.sightings, c.moved_deg, c.moved_m, o.click_rmse_px.0, o.click_rmse_px.1, o.foot_rmse_px.0, o.foot_rmse_px.1
            ),
            Some(why) => eprintln!("fuse: camera {:?} kept as calibrated: {why}", setup.name),
        }
    }
    result.apply(setups).map_err(failed)
}

/// `cameras` with each camera's extrinsics replaced by the pose fusion uses.
fn write_cameras(path: &Path, cameras: &CamerasFile, setups: &[CameraSetup]) -> Result<(), CliError> {
    let mut used = cameras.clone();
    for (rec, setup) in used.cameras.iter_mut().zip(setups) {
        rec.extrinsics = Some(setup.camera.extrinsics);
    }
    let text = serde_json::to_string_pretty(&used).map_err(|e| CliError::Failed(format!("cannot serialise the cameras: {e}")))?;
    std::fs::write(path, text + "\n").map_err(|e| CliError::Failed(format!("cannot write {}: {e}", path.display())))
}

fn display(p: &Path) -> String {
    p.display().to_string()
}

fn round(v: f64, q: f64) -> f64 {
    (v * q).round() / q
}

/// A pipeline step as a DESIGN.md objects line (positions to 0.1 mm, covariances to 1e-8 m²).
pub fn to_line(s: &Step, cameras: &[String]) -> ObjectsLine {
    ObjectsLine {
        t: s.t,
        objects: s
            .objects
            .iter()
            .map(|o| FusedObject {
                id: o.id.to_string(),
                class: o.class.clone(),
                position: [o.position.x, o.position.y, o.position.z].map(|v| round(v, 1e4)),
                covariance: Some([0, 1, 2].map(|r| [0, 1, 2].map(|c| round(o.covariance[(r, c)], 1e8)))),
                velocity: Some([o.velocity.x, o.velocity.y, o.velocity.z].map(|v| round(v, 1e3))),
                method: o.method.to_string(),
                predicted: o.predicted,
                degraded: o.degraded,
                sources: o.sources.iter().map(|&(c, track)| ObjectSource { camera: cameras.get(c).cloned().unwrap_or_default(), track }).collect(),
            })
            .collect(),
    }
}
