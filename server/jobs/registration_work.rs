//! The computation of one registration job, independent of where it runs: in a child
//! `sitetwin registration-worker SPEC.json` (the server's default, so a cancel can kill it and a crash
//! in a decoder cannot take the server down) or in-process when no worker executable is configured.
//!
//! Georeferenced clouds are first converted into the site frame (ENU at the site origin, f64), so a
//! `cloud` job's transform maps site-frame source into site-frame target; clouds without a CRS are
//! aligned in their own coordinates. A `georef` job fits the 7-DoF similarity SfM → site frame from
//! the camera-GPS CSV, as `sitetwin georef` does.

use std::path::PathBuf;

use nalgebra::{Matrix4, Point3};
use serde::{Deserialize, Serialize};
use sitetwin_registration::geodesy::georef::{GeorefParams, georeference};
use sitetwin_registration::geodesy::{Crs, Geodetic, SiteFrame};
use sitetwin_registration::io::read_file;
use sitetwin_registration::pipeline::{Progress, Settings, VoxelSize, align};
use sitetwin_registration::pose::{Prior, orthonormalise};
use sitetwin_registration::RegistrationError;

use crate::storage::placements::matrix_rows as rows;

/// Everything a worker needs, written by the server as JSON.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WorkSpec {
    /// `cloud` or `georef`.
    pub kind: String,
    /// The moving cloud's file, and its CRS text (`EPSG:n` or WKT) when georeferenced.
    pub source: PathBuf,
    /// CRS of the source.
    pub source_crs: Option<String>,
    /// The fixed cloud (`cloud` jobs).
    pub target: Option<PathBuf>,
    /// CRS of the target.
    pub target_crs: Option<String>,
    /// Site origin `[lat, lon, h]`, needed when a CRS is involved and for `georef`.
    pub origin: Option<[f64; 3]>,
    /// Voxel in metres; `None` = auto.
    pub voxel: Option<f64>,
    /// Initial transform, row-major.
    pub init: Option<[[f64; 4]; 4]>,
    /// Prior bound on rotation, degrees.
    pub prior_rot_deg: Option<f64>,
    /// Prior bound on the source centroid's displacement, metres.
    pub prior_trans_m: Option<f64>,
    /// Reported thresholds, metres.
    pub thresholds: Option<Vec<f64>>,
    /// `georef`: the camera CSV text (see `sitetwin georef`).
    pub cameras_csv: Option<String>,
}

/// How a job's computation ended without a result.
#[derive(Debug, thiserror::Error)]
pub enum WorkError {
    /// The input cannot be used (unreadable file, bad CSV, degenerate geometry…).
    #[error("{0}")]
    BadInput(String),
    /// Anything else.
    #[error("{0}")]
    Failed(String),
}

/// What a finished computation gives.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct WorkOutcome {
    /// The result document (`sitetwin register --json`'s object plus `frame`, or the georef fit).
    pub result: serde_json::Value,
    /// Whether the result is trustworthy (converged registration / georef with ≥3 inliers).
    pub converged: bool,
    /// Source placement transform candidate: maps the source's (CRS-converted) coordinates into the
    /// target's (CRS-converted) coordinates, or SfM into the site frame for `georef`.
    pub transform: [[f64; 4]; 4],
}

/// Parses `EPSG:n` or a WKT.
pub fn crs_from_text(text: &str) -> Result<Crs, String> {
    let epsg = text.strip_prefix("EPSG:").or_else(|| text.strip_prefix("epsg:")).and_then(|n| n.parse::<u32>().ok());
    match epsg {
        Some(code) => Crs::from_epsg(code),
        None => Crs::from_wkt(text),
    }
    .map_err(|e| e.to_string())
}

fn site_frame(spec: &WorkSpec) -> Result<SiteFrame, WorkError> {
    let [lat, lon, h] = spec.origin.ok_or_else(|| WorkError::BadInput("the site has no origin".into()))?;
    SiteFrame::new(Geodetic { lat, lon, h }).map_err(|e| WorkError::BadInput(e.to_string()))
}

/// Reads a cloud and brings it into the site frame when it has a CRS.
fn load(path: &std::path::Path, crs: Option<&str>, spec: &WorkSpec) -> Result<Vec<Point3<f64>>, WorkError> {
    let (cloud, _) = read_file(path).map_err(|e| {
        if e.is_bad_input() { WorkError::BadInput(format!("cannot read the cloud: {e}")) } else { WorkError::Failed(e.to_string()) }
    })?;
    match crs {
        None => Ok(cloud.points),
        Some(text) => {
            let crs = crs_from_text(text).map_err(|e| WorkError::BadInput(format!("the cloud's CRS cannot be used: {e}")))?;
            site_frame(spec)?.from_crs(&crs, &cloud.points).map_err(|e| WorkError::BadInput(e.to_string()))
        }
    }
}

fn settings(spec: &WorkSpec) -> Settings {
    let voxel = spec.voxel.map_or(VoxelSize::Auto, VoxelSize::Fixed);
    let mut s = Settings::default().with_voxel(voxel);
    if let Some(init) = spec.init {
        s = s.with_init(orthonormalise(&Matrix4::from_fn(|r, c| init[r][c])));
    }
    s = s.with_prior(Prior::new(spec.prior_rot_deg.unwrap_or(f64::INFINITY), spec.prior_trans_m.unwrap_or(f64::INFINITY)));
    if let Some(t) = &spec.thresholds {
        s = s.with_thresholds(t.clone());
    }
    s
}

/// Runs the job's computation (blocking; CPU-heavy).
pub fn execute(spec: &WorkSpec, progress: Progress<'_>) -> Result<WorkOutcome, WorkError> {
    match spec.kind.as_str() {
        "cloud" => register(spec, progress),
        "georef" => georef(spec, progress),
        other => Err(WorkError::BadInput(format!("unknown job kind `{other}`"))),
    }
}

fn register(spec: &WorkSpec, progress: Progress<'_>) -> Result<WorkOutcome, WorkError> {
    let t0 = std::time::Instant::now();
    progress("load", 0.0);
    let target_path = spec.target.as_ref().ok_or_else(|| WorkError::BadInput("a registration needs a target".into()))?;
    let source = load(&spec.source, spec.source_crs.as_deref(), spec)?;
    let target = load(target_path, spec.target_crs.as_deref(), spec)?;
    let load_seconds = t0.elapsed().as_secs_f64();
    let result = align(&source, &target, &settings(spec), progress).map_err(|e| match e {
        RegistrationError::Numerical(m) => WorkError::Failed(m),
        other => WorkError::BadInput(other.to_string()),
    })?;
    let mut json = crate::cli::register::to_json(&result, load_seconds);
    json["frame"] = serde_json::Value::from(frame_name(spec.source_crs.is_some(), spec.target_crs.is_some()));
    Ok(WorkOutcome { converged: result.convergence.is_converged(), transform: rows(&result.transform), result: json })
}

/// Which coordinates a `cloud` job's transform maps between: `site` (both georeferenced, site frame
/// to site frame), `file` (neither: the files' own), `file-to-site` (a plain source onto a
/// georeferenced target) or `site-to-file`.
fn frame_name(source_georeferenced: bool, target_georeferenced: bool) -> &'static str {
    match (source_georeferenced, target_georeferenced) {
        (true, true) => "site",
        (false, false) => "file",
        (false, true) => "file-to-site",
        (true, false) => "site-to-file",
    }
}

fn georef(spec: &WorkSpec, progress: Progress<'_>) -> Result<WorkOutcome, WorkError> {
    progress("load", 0.0);
    let text = spec.cameras_csv.as_deref().ok_or_else(|| WorkError::BadInput("a georef job needs the camera CSV".into()))?;
    let cams = crate::cli::georef::parse_cameras(text, "cameras").map_err(|e| WorkError::BadInput(e.to_string()))?;
    if cams.len() < 3 {
        return Err(WorkError::BadInput(format!("at least 3 cameras are needed, found {}", cams.len())));
    }
    let site = site_frame(spec)?;
    // The cloud is read so a job on an unreadable file fails here, not later when the map is built.
    let points = load(&spec.source, None, spec)?.len();
    progress("similarity", 0.5);
    let sfm: Vec<Point3<f64>> = cams.iter().map(|c| c.sfm).collect();
    let enu: Vec<Point3<f64>> = cams.iter().map(|c| site.from_geodetic(&c.gps)).collect();
    let fit = georeference(&sfm, &enu, &GeorefParams::default()).map_err(|e| WorkError::BadInput(e.to_string()))?;
    let m = fit.similarity.to_matrix();
    let inliers = fit.inliers.iter().filter(|k| **k).count();
    let outliers: Vec<&str> = cams.iter().zip(&fit.inliers).filter(|(_, k)| !**k).map(|(c, _)| c.name.as_str()).collect();
    progress("similarity", 1.0);
    let result = serde_json::json!({
        "transform": rows(&m),
        "scale": fit.similarity.scale,
        "cameras": cams.len(),
        "inliers": inliers,
        "outliers": outliers,
        "residuals": fit.stats,
        "points": points,
        "frame": "site",
    });
    Ok(WorkOutcome { converged: inliers >= 3, transform: rows(&m), result })
}
