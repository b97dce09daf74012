//! `sitetwin synth --out DIR [--seed N] [--scale small|paper] [--cameras K] [--workers W]
//! [--seconds S]`: writes a synthetic construction-site scenario with ground truth (see
//! [`crate::synth`]). Prints the realism statistics; progress goes to stderr.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::CliError;
use crate::synth::{self, Scale, SynthConfig, SynthError};

/// Scenario size.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ScaleArg {
    /// ≤ 1.5 M points in all, a few seconds.
    Small,
    /// 10.8 M UAV + 74.2 M TLS points.
    Paper,
}

/// Arguments of `sitetwin synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// Output directory (created if missing; files in it are overwritten).
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of every random stream.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scenario size.
    #[arg(long, value_enum, default_value_t = ScaleArg::Small)]
    pub scale: ScaleArg,
    /// Number of CCTV cameras.
    #[arg(long, default_value_t = 4)]
    pub cameras: usize,
    /// Number of workers.
    #[arg(long, default_value_t = 12)]
    pub workers: usize,
    /// Scenario length in seconds.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Camera frame rate.
    #[arg(long, default_value_t = 10.0)]
    pub fps: f64,
    /// CCTV image size as WxH.
    #[arg(long, default_value = "640x360")]
    pub image_size: String,
    /// Keypoint noise σ in pixels (contract default 3).
    #[arg(long)]
    pub keypoint_px: Option<f64>,
    /// Box corner jitter σ as a fraction of box height (contract default 0.02).
    #[arg(long)]
    pub box_jitter: Option<f64>,
    /// Fraction of detectable people missed per frame (contract default 0.10).
    #[arg(long)]
    pub miss_rate: Option<f64>,
    /// False positives per frame per camera (contract default 0.05).
    #[arg(long)]
    pub fp_per_frame: Option<f64>,
    /// UAV points (default by scale: 300 000 small, 10 800 000 paper).
    #[arg(long)]
    pub uav_points: Option<usize>,
    /// TLS points over all stations (default by scale: 600 000 small, 74 200 000 paper).
    #[arg(long)]
    pub tls_points: Option<usize>,
    /// TLS stations (default by scale: 2 small, 4 paper).
    #[arg(long)]
    pub tls_stations: Option<usize>,
    /// Print nothing on stderr.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `sitetwin synth`.
pub fn run(args: &SynthArgs) -> Result<(), CliError> {
    let mut cfg = SynthConfig::for_scale(match args.scale {
        ScaleArg::Small => Scale::Small,
        ScaleArg::Paper => Scale::Paper,
    });
    cfg.seed = args.seed;
    cfg.cameras = args.cameras;
    cfg.workers = args.workers;
    cfg.seconds = args.seconds;
    cfg.fps = args.fps;
    let (w, h) = args
        .image_size
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)))
        .ok_or_else(|| CliError::BadInput(format!("--image-size must be WxH, got {:?}", args.image_size)))?;
    cfg.width = w;
    cfg.height = h;
    if let Some(v) = args.uav_points {
        cfg.uav_points = v;
    }
    if let Some(v) = args.tls_points {
        cfg.tls_points = v;
    }
    if let Some(v) = args.tls_stations {
        cfg.tls_stations = v;
    }
    if let Some(v) = args.keypoint_px {
        cfg.noise.keypoint_px = v;
    }
    if let Some(v) = args.box_jitter {
        cfg.noise.box_jitter = v;
    }
    if let Some(v) = args.miss_rate {
        cfg.noise.miss_rate = v;
    }
    if let Some(v) = args.fp_per_frame {
        cfg.noise.fp_per_frame = v;
    }
    let report = synth::generate(&cfg, &args.out, args.quiet).map_err(|e| match e {
        SynthError::Setting(m) => CliError::BadInput(m),
        other => CliError::Failed(other.to_string()),
    })?;
    let d = |x: &synth::stats::Density| format!("horizontal {:9.1}  vertical {:9.1}", x.horizontal, x.vertical);
    println!("scenario written to {}", args.out.display());
    println!("points: UAV {}  TLS {:?}  map {}", report.uav_points, report.tls_points, report.map_points);
    println!("density pts/m²  UAV      {}", d(&report.uav_density));
    println!("density pts/m²  TLS      {}", d(&report.tls_density));
    println!("density pts/m²  UAV+TLS  {}", d(&report.combined_density));
    println!("camera  foot-in-image  foot-visible  visible-frac  in-view  detectable  person-dets  machine-dets  FP");
    for c in &report.cameras {
        println!(
            "{:6}  {:13}  {:12}  {:12.3}  {:7}  {:10}  {:11}  {:12}  {:3}",
            c.camera,
            c.foot_in_image,
            c.foot_visible,
            c.foot_visible as f64 / c.foot_in_image.max(1) as f64,
            c.person_in_view,
            c.person_detectable,
            c.person_detections,
            c.machine_detections,
            c.false_positives
        );
    }
    println!("recall (in view) {:.3}  recall (detectable) {:.3}  precision {:.3}", report.recall_in_view, report.recall_detectable, report.precision);
    for (s, t) in &report.timings {
        println!("  {s:40} {t:8.2} s");
    }
    println!("total {:.2} s", report.total_seconds);
    Ok(())
}
