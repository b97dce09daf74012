//! Making the demo site through the API, as a user would: create the site, upload the synthetic
//! site's georeferenced UAV and TLS clouds, register each TLS station to the UAV map (a job), wait
//! for the map version it produces, and add the cameras by their clicked correspondences (so the
//! server calibrates them). Every step is skipped when a previous run already did it.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use super::api::{expect, get, send_bytes, send_json};
use crate::api::AppState;
use crate::cli::CliError;

/// The demo site's name.
pub const DEMO_SITE: &str = "Demo site";

/// What the replay needs.
#[derive(Debug, Clone)]
pub struct DemoSite {
    /// The site id.
    pub site_id: String,
    /// Camera name → server id.
    pub cameras: Vec<(String, String)>,
    /// The scenario folder (its `detections.jsonl` is replayed).
    pub scenario: PathBuf,
}

/// Longest wait for a registration job or a map build.
const JOB_PATIENCE: Duration = Duration::from_secs(15 * 60);

/// Creates whatever of the demo site does not exist yet.
pub async fn seed(state: &AppState) -> Result<DemoSite, CliError> {
    let site_id = site(state).await?;
    let scenario = scenario(state).await?;
    let manifest: Value = std::fs::read(scenario.join("manifest.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .ok_or_else(|| CliError::Failed(format!("{} is unreadable; delete the folder to regenerate it", scenario.display())))?;
    let clouds = upload_clouds(state, &site_id, &scenario, &manifest).await?;
    let uav = clouds.iter().find(|(kind, _, _)| kind == "uav").map(|(_, _, id)| id.clone()).ok_or_else(|| CliError::Failed("the scenario has no georeferenced UAV cloud".into()))?;
    for (_, name, tls) in clouds.iter().filter(|(kind, _, _)| kind == "tls") {
        register(state, &site_id, name, tls, &uav).await?;
    }
    wait_for_map(state, &site_id).await?;
    let cameras = add_cameras(state, &site_id, &scenario).await?;
    Ok(DemoSite { site_id, cameras, scenario })
}

async fn site(state: &AppState) -> Result<String, CliError> {
    let (_, sites) = get(state, "/api/v1/sites").await?;
    if let Some(id) = sites.as_array().and_then(|a| a.iter().find(|s| s["name"] == DEMO_SITE)).and_then(|s| s["id"].as_str()) {
        return Ok(id.to_string());
    }
    let o = crate::synth::frames::ORIGIN;
    let (status, site) = send_json(state, "POST", "/api/v1/sites", json!({"name": DEMO_SITE, "origin": {"lat": o.lat, "lon": o.lon, "h": o.h}})).await?;
    expect(status, 201, "creating the demo site", &site)?;
    Ok(site["id"].as_str().unwrap_or_default().to_string())
}

async fn scenario(state: &AppState) -> Result<PathBuf, CliError> {
    let scenario = state.files.root().join("demo-scenario");
    if !scenario.join("manifest.json").is_file() {
        eprintln!("demo: generating the synthetic construction site (sitetwin synth --scale small --seed 1) …");
        let out = scenario.clone();
        tokio::task::spawn_blocking(move || crate::synth::generate(&crate::synth::SynthConfig::for_scale(crate::synth::Scale::Small), &out, true))
            .await
            .map_err(|e| CliError::Failed(e.to_string()))?
            .map_err(|e| CliError::Failed(format!("generating the demo site: {e}")))?;
    }
    Ok(scenario)
}

/// Uploads the georeferenced clouds the site does not have; returns (kind, name, id) of each.
async fn upload_clouds(state: &AppState, site_id: &str, scenario: &Path, manifest: &Value) -> Result<Vec<(String, String, String)>, CliError> {
    let (_, existing) = get(state, &format!("/api/v1/sites/{site_id}/clouds")).await?;
    let existing = existing.as_array().cloned().unwrap_or_default();
    let mut out = Vec::new();
    let files = manifest["files"].as_array().cloned().unwrap_or_default();
    for f in files.iter().filter(|f| f["frame"] == "UTM") {
        let Some(file) = f["name"].as_str() else { continue };
        let kind = if file.starts_with("uav") { "uav" } else { "tls" };
        let name = file.trim_end_matches(".laz").to_string();
        if let Some(c) = existing.iter().find(|c| c["name"] == name.as_str()) {
            out.push((kind.to_string(), name, c["id"].as_str().unwrap_or_default().to_string()));
            continue;
        }
        let path = scenario.join(file);
        let bytes = tokio::fs::read(&path).await.map_err(|e| CliError::Failed(format!("{}: {e}", path.display())))?;
        let (status, c) = send_bytes(state, &format!("/api/v1/sites/{site_id}/clouds?kind={kind}&name={name}"), "application/octet-stream", bytes).await?;
        expect(status, 201, &format!("uploading {file}"), &c)?;
        eprintln!("demo: uploaded {kind} cloud {file} ({} points)", c["points"]);
        out.push((kind.to_string(), name, c["id"].as_str().unwrap_or_default().to_string()));
    }
    Ok(out)
}

/// Registers TLS station `tls` to the UAV cloud unless a job already did (or is doing it).
async fn register(state: &AppState, site_id: &str, name: &str, tls: &str, uav: &str) -> Result<(), CliError> {
    let (_, jobs) = get(state, &format!("/api/v1/sites/{site_id}/registrations")).await?;
    let previous = jobs.as_array().into_iter().flatten().filter(|j| j["source"] == tls && j["target"] == uav).find(|j| j["state"] != "failed" && j["state"] != "cancelled");
    let id = match previous.and_then(|j| j["id"].as_str()) {
        Some(id) => id.to_string(),
        None => {
            // The synthetic scanner's GPS is metres and degrees off: a prior of that size.
            let body = json!({"source": tls, "target": uav, "prior": {"rot_deg": 10.0, "trans_m": 10.0}});
            let (status, job) = send_json(state, "POST", &format!("/api/v1/sites/{site_id}/registrations"), body).await?;
            expect(status, 202, &format!("starting the registration of {name}"), &job)?;
            eprintln!("demo: registering {name} to the UAV map (job {}) …", job["id"].as_str().unwrap_or_default());
            job["id"].as_str().unwrap_or_default().to_string()
        }
    };
    let started = Instant::now();
    loop {
        let (_, job) = get(state, &format!("/api/v1/registrations/{id}")).await?;
        match job["state"].as_str() {
            Some("succeeded") => {
                // The tightest threshold's figures, as `sitetwin register` prints first.
                let first = |key: &str| job["result"][key].as_object().and_then(|m| m.iter().next().map(|(d, v)| (d.clone(), v.as_f64().unwrap_or(f64::NAN))));
                let summary = match (first("fitness"), first("inlier_rmse")) {
                    (Some((d, f)), Some((_, r))) => format!("fitness {f:.3} and inlier RMSE {r:.3} m at {d} m"),
                    _ => "no metrics".to_string(),
                };
                eprintln!("demo: {name} registered in {:.1} s ({summary})", job["seconds"].as_f64().unwrap_or_default());
                return Ok(());
            }
            Some("failed") | Some("cancelled") => {
                return Err(CliError::Failed(format!("registering {name} failed: {}", job["error"].as_str().unwrap_or("no reason given"))));
            }
            _ if started.elapsed() > JOB_PATIENCE => return Err(CliError::Failed(format!("registering {name} took over {} min", JOB_PATIENCE.as_secs() / 60))),
            _ => tokio::time::sleep(Duration::from_millis(500)).await,
        }
    }
}

async fn wait_for_map(state: &AppState, site_id: &str) -> Result<(), CliError> {
    let started = Instant::now();
    let mut asked = false;
    loop {
        let (_, versions) = get(state, &format!("/api/v1/sites/{site_id}/map/versions")).await?;
        if let Some(v) = versions.as_array().and_then(|a| a.first()) {
            eprintln!("demo: site map version {} ({} points)", v["version"], v["points"]);
            return Ok(());
        }
        if !asked && started.elapsed() > Duration::from_secs(5) {
            // No build was queued by the registrations (a previous run stopped half way): ask.
            let (status, b) = send_json(state, "POST", &format!("/api/v1/sites/{site_id}/map"), json!({})).await?;
            expect(status, 202, "building the site map", &b)?;
            asked = true;
        }
        if started.elapsed() > JOB_PATIENCE {
            return Err(CliError::Failed("the site map was not built in time".into()));
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

/// Adds the scenario's cameras by their correspondences only, as a user clicking them would.
async fn add_cameras(state: &AppState, site_id: &str, scenario: &Path) -> Result<Vec<(String, String)>, CliError> {
    let text = std::fs::read_to_string(scenario.join("cameras.json")).map_err(|e| CliError::Failed(format!("cameras.json: {e}")))?;
    let file: Value = serde_json::from_str(&text).map_err(|e| CliError::Failed(format!("cameras.json: {e}")))?;
    let (_, existing) = get(state, &format!("/api/v1/sites/{site_id}/cameras")).await?;
    let existing = existing.as_array().cloned().unwrap_or_default();
    let mut out = Vec::new();
    for entry in file["cameras"].as_array().cloned().unwrap_or_default() {
        let name = entry["id"].as_str().unwrap_or_default().to_string();
        if let Some(c) = existing.iter().find(|c| c["name"] == name.as_str()) {
            out.push((name, c["id"].as_str().unwrap_or_default().to_string()));
            continue;
        }
        let mut clicked = entry.clone();
        if let Some(o) = clicked.as_object_mut() {
            o.remove("extrinsics");
        }
        let (status, cam) = send_json(state, "POST", &format!("/api/v1/sites/{site_id}/cameras"), clicked).await?;
        expect(status, 201, &format!("calibrating camera {name}"), &cam)?;
        let rmse = cam["calibration"]["rmse_px"].as_f64().or(cam["report"]["rmse_px"].as_f64());
        eprintln!("demo: camera {name} calibrated from its clicks (reprojection RMSE {} px)", rmse.map_or("?".into(), |r| format!("{r:.2}")));
        out.push((name, cam["id"].as_str().unwrap_or_default().to_string()));
    }
    Ok(out)
}
