//! The benchmark's site, made through the API as a client would: the site with its origin, the
//! small synthetic site's UAV cloud as the map (one map build, no registration job: the cloud is
//! already georeferenced), and K cameras posted with the synthetic cameras' extrinsics, camera `i`
//! a copy of synthetic camera `i mod 4`.

use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use sitetwin_tracking::camera::{Camera, CamerasFile};

use crate::api::AppState;
use crate::cli::CliError;
use crate::cli::demo::api::{expect, get, send_bytes, send_json};

/// One benchmark camera.
pub struct BenchCamera {
    /// Its name, `cam{i}`.
    pub name: String,
    /// Its server id.
    pub id: String,
    /// The calibrated model the detections are projected through.
    pub camera: Camera,
    /// Which synthetic camera it copies (cameras of one group see the same people).
    pub group: usize,
    /// Site points on the ground in this camera's view (its calibration clicks).
    pub ground: Vec<[f64; 3]>,
}

/// Longest wait for the map build.
const MAP_PATIENCE: Duration = Duration::from_secs(10 * 60);

/// Creates the site, its map and `cameras` cameras; returns the site id and the cameras.
pub async fn make(state: &AppState, scenario: &Path, cameras: usize) -> Result<(String, Vec<BenchCamera>), CliError> {
    let o = crate::synth::frames::ORIGIN;
    let (status, site) = send_json(state, "POST", "/api/v1/sites", json!({"name": "bench-live", "origin": {"lat": o.lat, "lon": o.lon, "h": o.h}})).await?;
    expect(status, 201, "creating the site", &site)?;
    let site_id = site["id"].as_str().unwrap_or_default().to_string();

    let bytes = tokio::fs::read(scenario.join("uav_utm.laz")).await.map_err(|e| CliError::Failed(format!("uav_utm.laz: {e}")))?;
    let (status, cloud) = send_bytes(state, &format!("/api/v1/sites/{site_id}/clouds?kind=uav&name=uav_utm"), "application/octet-stream", bytes).await?;
    expect(status, 201, "uploading uav_utm.laz", &cloud)?;
    let (status, b) = send_json(state, "POST", &format!("/api/v1/sites/{site_id}/map"), json!({})).await?;
    expect(status, 202, "building the site map", &b)?;
    let started = Instant::now();
    loop {
        let (_, versions) = get(state, &format!("/api/v1/sites/{site_id}/map/versions")).await?;
        if let Some(v) = versions.as_array().and_then(|a| a.first()) {
            eprintln!("bench-live: map version {} ({} points) in {:.1} s", v["version"], v["points"], started.elapsed().as_secs_f64());
            break;
        }
        if started.elapsed() > MAP_PATIENCE {
            return Err(CliError::Failed("the site map was not built in time".into()));
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }

    let text = std::fs::read_to_string(scenario.join("cameras.json")).map_err(|e| CliError::Failed(format!("cameras.json: {e}")))?;
    let file = CamerasFile::parse(&text, "cameras.json").map_err(|e| CliError::Failed(e.to_string()))?;
    let raw: Value = serde_json::from_str(&text).map_err(|e| CliError::Failed(format!("cameras.json: {e}")))?;
    let entries = raw["cameras"].as_array().cloned().unwrap_or_default();
    if file.cameras.is_empty() || entries.len() != file.cameras.len() {
        return Err(CliError::Failed("the synthetic site has no cameras".into()));
    }
    let mut out = Vec::with_capacity(cameras);
    for i in 0..cameras {
        let group = i % file.cameras.len();
        let record = &file.cameras[group];
        let camera = record.camera().map_err(|e| CliError::Failed(e.to_string()))?.ok_or_else(|| CliError::Failed(format!("synthetic camera {} has no extrinsics", record.id)))?;
        let name = format!("cam{i}");
        let mut entry = entries[group].clone();
        entry["id"] = Value::from(name.clone());
        let (status, cam) = send_json(state, "POST", &format!("/api/v1/sites/{site_id}/cameras"), entry).await?;
        expect(status, 201, &format!("adding camera {name}"), &cam)?;
        let ground = record.correspondences.iter().map(|c| c.site).collect::<Vec<_>>();
        if ground.len() < 3 {
            return Err(CliError::Failed(format!("synthetic camera {} has fewer than 3 ground clicks", record.id)));
        }
        out.push(BenchCamera { name, id: cam["id"].as_str().unwrap_or_default().to_string(), camera, group, ground });
    }
    Ok((site_id, out))
}
