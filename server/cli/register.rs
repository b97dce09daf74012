//! `sitetwin register SOURCE TARGET`: align one point cloud onto another.
//!
//! Reads both files (any format the readers take, each in its own coordinates), runs
//! [`sitetwin_registration::align`] and prints either a table (stage, points, seconds; fitness and
//! inlier RMSE per threshold) or, with `--json`, exactly one JSON object on stdout. The printed
//! `transform` maps SOURCE-file coordinates into TARGET-file coordinates, `--init` included.
//! Exit status: 0 converged, 3 finished but not converged (the output still says so), 2 bad input.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

use nalgebra::Matrix4;
use sitetwin_registration::io::{read_file, write_las, CloudSummary, IoError};
use sitetwin_registration::pipeline::{align, Convergence, RegistrationResult, Settings, VoxelSize};
use sitetwin_registration::pose::{orthonormalise, parse_matrix4, transform_point, Prior};
use sitetwin_registration::{PointCloud, RegistrationError};

use super::CliError;

/// Arguments of `sitetwin register`.
#[derive(Debug, clap::Args)]
pub struct RegisterArgs {
    /// The cloud to move (any supported format).
    pub source: PathBuf,
    /// The cloud to align onto (any supported format).
    pub target: PathBuf,
    /// Voxel size in metres, or `auto` (larger of: the smaller cloud's diagonal / 200, and 1.5 × the
    /// median point spacing).
    #[arg(long, default_value = "auto")]
    pub voxel: String,
    /// Initial transform source → target: a text file of 16 numbers (4×4, row by row).
    #[arg(long)]
    pub init: Option<PathBuf>,
    /// Largest rotation (degrees) the answer may differ from the initial transform by.
    #[arg(long)]
    pub prior_rot_deg: Option<f64>,
    /// Largest displacement (metres) of the source centroid from where the initial transform puts it.
    #[arg(long)]
    pub prior_trans_m: Option<f64>,
    /// Comma-separated thresholds (metres) for fitness and RMSE (default 1, 2, 3 × voxel).
    #[arg(long)]
    pub thresholds: Option<String>,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Write the source, moved into the target's coordinates, here (`.laz` compressed, else LAS).
    #[arg(long)]
    pub write_aligned: Option<PathBuf>,
}

fn io_err(path: &Path, e: IoError) -> CliError {
    let msg = format!("{}: {e}", path.display());
    if e.is_bad_input() { CliError::BadInput(msg) } else { CliError::Failed(msg) }
}

fn reg_err(e: RegistrationError) -> CliError {
    match e {
        RegistrationError::Numerical(m) => CliError::Failed(m),
        other => CliError::BadInput(other.to_string()),
    }
}

/// Reads a cloud file with a one-line error.
pub fn read_cloud(path: &Path) -> Result<(PointCloud, CloudSummary), CliError> {
    if !path.is_file() {
        return Err(CliError::BadInput(format!("{}: no such file", path.display())));
    }
    read_file(path).map_err(|e| io_err(path, e))
}

fn parse_settings(args: &RegisterArgs) -> Result<Settings, CliError> {
    let bad = |m: String| CliError::BadInput(m);
    let voxel = match args.voxel.trim() {
        "auto" => VoxelSize::Auto,
        v => match v.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => VoxelSize::Fixed(x),
            _ => return Err(bad(format!("--voxel must be a positive number of metres or `auto`, got {v:?}"))),
        },
    };
    let mut s = Settings::default().with_voxel(voxel);
    if let Some(p) = &args.init {
        let text = std::fs::read_to_string(p).map_err(|e| bad(format!("cannot read --init {}: {e}", p.display())))?;
        let m = parse_matrix4(&text).map_err(|e| bad(format!("--init {}: {e}", p.display())))?;
        s = s.with_init(orthonormalise(&m));
    }
    let rot = args.prior_rot_deg.unwrap_or(f64::INFINITY);
    let trans = args.prior_trans_m.unwrap_or(f64::INFINITY);
    if !(rot >= 0.0) || !(trans >= 0.0) {
        return Err(bad("--prior-rot-deg and --prior-trans-m must be non-negative".into()));
    }
    s = s.with_prior(Prior::new(rot, trans));
    if let Some(t) = &args.thresholds {
        let v: Result<Vec<f64>, _> = t.split(',').map(|x| x.trim().parse::<f64>()).collect();
        match v {
            Ok(v) if !v.is_empty() && v.iter().all(|d| d.is_finite() && *d > 0.0) => s = s.with_thresholds(v),
            _ => return Err(bad(format!("--thresholds must be comma-separated positive numbers, got {t:?}"))),
        }
    }
    Ok(s)
}

/// Runs `sitetwin register`.
pub fn run(args: &RegisterArgs) -> Result<(), CliError> {
    let settings = parse_settings(args)?;
    let t0 = std::time::Instant::now();
    let (source, _) = read_cloud(&args.source)?;
    let (target, target_summary) = read_cloud(&args.target)?;
    let load = t0.elapsed().as_secs_f64();
    eprintln!("sitetwin register: read {} + {} points in {load:.2} s", source.len(), target.len());
    let tty = std::io::stderr().is_terminal();
    let mut progress = |stage: &str, f: f64| {
        if tty {
            let n = (f * 30.0) as usize;
            eprint!("\r[{}{}] {:3.0}% {stage:<18}", "#".repeat(n), " ".repeat(30 - n.min(30)), f * 100.0);
            if f >= 1.0 {
                eprintln!();
            }
        }
    };
    let result = align(&source.points, &target.points, &settings, &mut progress).map_err(reg_err)?;
    if let Some(out) = &args.write_aligned {
        let moved = PointCloud {
            points: source.points.iter().map(|p| transform_point(&result.transform, p)).collect(),
            normals: None,
            ..source.clone()
        };
        let compressed = out.extension().is_some_and(|e| e.eq_ignore_ascii_case("laz"));
        write_las(out, &moved, target_summary.crs.as_ref(), compressed).map_err(|e| io_err(out, e))?;
        eprintln!("sitetwin register: wrote {}", out.display());
    }
    let mut stdout = std::io::stdout().lock();
    let text = if args.json { serde_json::to_string(&to_json(&result, load)).map_err(|e| CliError::Failed(e.to_string()))? } else { table(&result, load) };
    writeln!(stdout, "{text}").map_err(|e| CliError::Failed(e.to_string()))?;
    match result.convergence {
        Convergence::Converged => Ok(()),
        c => Err(CliError::NotConverged(format!("registration did not converge: {}", explain(c)))),
    }
}

fn explain(c: Convergence) -> &'static str {
    match c {
        Convergence::Converged => "converged",
        Convergence::MaxIterations => "ICP reached its iteration cap",
        Convergence::LowFitness => "too little of the source lies on the target",
        Convergence::Degenerate => "the geometry leaves some motion unconstrained (planar, linear or featureless)",
        Convergence::OutsidePrior => "the best answer lies outside the prior",
    }
}

fn rows(m: &Matrix4<f64>) -> Vec<[f64; 4]> {
    (0..4).map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)], m[(r, 3)]]).collect()
}

/// A threshold as a JSON key: shortest decimal form (`0.5`, `1`, `1.5`), rounded to the micrometre
/// so that 3 × 0.1 prints as `0.3`.
fn key(t: f64) -> String {
    format!("{}", (t * 1e6).round() / 1e6)
}

/// The `--json` object.
pub fn to_json(r: &RegistrationResult, load_seconds: f64) -> serde_json::Value {
    let fitness: serde_json::Map<String, serde_json::Value> = r.evaluations.iter().map(|e| (key(e.threshold), e.fitness.into())).collect();
    let rmse: serde_json::Map<String, serde_json::Value> = r.evaluations.iter().map(|e| (key(e.threshold), e.inlier_rmse.into())).collect();
    let mut stages = vec![serde_json::json!({"name": "load", "seconds": load_seconds, "points": [0, 0]})];
    stages.extend(r.stages.iter().map(|s| serde_json::json!({"name": s.name, "seconds": s.seconds, "points": s.points})));
    serde_json::json!({
        "transform": rows(&r.transform),
        "converged": r.convergence.is_converged(),
        "status": r.convergence,
        "voxel": r.voxel,
        "fitness": fitness,
        "inlier_rmse": rmse,
        "stages": stages,
        "global": r.global,
        "icp": r.icp,
        "icp_start": r.icp_start,
        "conditioning": r.conditioning,
    })
}

fn table(r: &RegistrationResult, load: f64) -> String {
    let mut s = String::new();
    s += &format!("{:<18} {:>10} {:>10} {:>9}\n", "stage", "source", "target", "seconds");
    s += &format!("{:<18} {:>10} {:>10} {:>9.3}\n", "load", "", "", load);
    for st in &r.stages {
        s += &format!("{:<18} {:>10} {:>10} {:>9.3}\n", st.name, st.points[0], st.points[1], st.seconds);
    }
    s += &format!("\nvoxel {:.4} m, status {:?}, ICP from {}\n", r.voxel, r.convergence, r.icp_start);
    s += &format!("{:>12} {:>9} {:>12}\n", "threshold m", "fitness", "inlier RMSE");
    for e in &r.evaluations {
        s += &format!("{:>12} {:>9.4} {:>12.4}\n", key(e.threshold), e.fitness, e.inlier_rmse);
    }
    s += "transform (source → target):\n";
    for row in rows(&r.transform) {
        s += &format!("  {:>14.9} {:>14.9} {:>14.9} {:>16.6}\n", row[0], row[1], row[2], row[3]);
    }
    s.trim_end().to_string()
}

