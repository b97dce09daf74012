//! `sitetwin demo`: the newcomer's first command. Serves on loopback without authentication and makes
//! sure a demo site with a point cloud exists, pushed through the same HTTP handlers a user's upload
//! goes through.
//!
//! The cloud is a small procedural terrain until the synthetic construction-site generator lands;
//! the demo then switches to it.

use std::path::PathBuf;

use axum::body::Body;
use axum::http::Request;
use http_body_util::BodyExt;
use nalgebra::Point3;
use sitetwin_registration::PointCloud;
use tower::ServiceExt;

use super::CliError;
use super::serve::{StorageArgs, init_logging, runtime};
use crate::api::{self, AppState};
use crate::config::ServerConfig;

/// Flags of `sitetwin demo`.
#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Loopback address and port to listen on.
    #[arg(long, env = "SITETWIN_BIND", default_value = "127.0.0.1:8080")]
    bind: std::net::SocketAddr,
    #[command(flatten)]
    storage: StorageArgs,
    /// Log filter.
    #[arg(long, env = "SITETWIN_LOG", default_value = "info")]
    log: String,
}

const DEMO_SITE: &str = "Demo site";

/// Runs `sitetwin demo`.
pub fn run(args: &DemoArgs) -> Result<(), CliError> {
    init_logging(&args.log)?;
    let mut config = ServerConfig::new(&args.storage.data_dir);
    config.bind = args.bind;
    config.database_url = args.storage.database_url.clone();
    config.no_auth = true;
    config.worker_exe = std::env::current_exe().ok();
    config.validate().map_err(CliError::BadInput)?;
    runtime()?.block_on(async move {
        let state = crate::app::build_state(config.clone()).await.map_err(CliError::Failed)?;
        seed(&state).await?;
        state.db.close().await;
        crate::app::serve(config).await.map_err(CliError::Failed)
    })
}

async fn call(state: &AppState, req: Request<Body>) -> Result<(u16, serde_json::Value), CliError> {
    let response = api::app(state.clone()).oneshot(req).await.map_err(|e| CliError::Failed(e.to_string()))?;
    let status = response.status().as_u16();
    let body = response.into_body().collect().await.map_err(|e| CliError::Failed(e.to_string()))?.to_bytes();
    Ok((status, serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null)))
}

fn json_request(method: &str, uri: &str, body: serde_json::Value) -> Request<Body> {
    Request::builder()
        .method(method)
        .uri(uri)
        .header("content-type", "application/json")
        .body(Body::from(body.to_string()))
        .expect("static request")
}

/// Creates the demo site and its cloud unless they exist.
async fn seed(state: &AppState) -> Result<(), CliError> {
    let (_, sites) = call(state, Request::get("/api/v1/sites").body(Body::empty()).expect("static request")).await?;
    let existing = sites.as_array().and_then(|a| a.iter().find(|s| s["name"] == DEMO_SITE)).and_then(|s| s["id"].as_str()).map(str::to_string);
    let site_id = match existing {
        Some(id) => id,
        None => {
            let body = serde_json::json!({"name": DEMO_SITE, "origin": {"lat": 37.459, "lon": 126.952, "h": 45.0}});
            let (status, site) = call(state, json_request("POST", "/api/v1/sites", body)).await?;
            if status != 201 {
                return Err(CliError::Failed(format!("creating the demo site failed: {site}")));
            }
            site["id"].as_str().unwrap_or_default().to_string()
        }
    };
    let (_, clouds) = call(state, Request::get(format!("/api/v1/sites/{site_id}/clouds")).body(Body::empty()).expect("request")).await?;
    if clouds.as_array().is_some_and(|a| !a.is_empty()) {
        return Ok(());
    }
    let path: PathBuf = state.files.tmp_dir().join("demo-terrain.ply");
    let cloud = terrain();
    let write_path = path.clone();
    tokio::task::spawn_blocking(move || sitetwin_registration::io::write_ply(&write_path, &cloud, true))
        .await
        .map_err(|e| CliError::Failed(e.to_string()))?
        .map_err(|e| CliError::Failed(format!("writing the demo cloud: {e}")))?;
    let bytes = tokio::fs::read(&path).await.map_err(|e| CliError::Failed(e.to_string()))?;
    let _ = tokio::fs::remove_file(&path).await;
    let req = Request::post(format!("/api/v1/sites/{site_id}/clouds?kind=uav&name=demo-terrain")).body(Body::from(bytes)).expect("request");
    let (status, c) = call(state, req).await?;
    if status != 201 {
        return Err(CliError::Failed(format!("uploading the demo cloud failed: {c}")));
    }
    eprintln!("demo site `{DEMO_SITE}` ({site_id}) has cloud {} with {} points", c["id"], c["points"]);
    Ok(())
}

/// A 150 × 200 m terrain at 0.5 m spacing: a gentle slope, a spoil mound and an excavation pit.
fn terrain() -> PointCloud {
    let mut points = Vec::new();
    let mut colors = Vec::new();
    for i in 0..300 {
        for j in 0..400 {
            let (x, y) = (i as f64 * 0.5, j as f64 * 0.5);
            let mound = 4.0 * (-((x - 40.0).powi(2) + (y - 150.0).powi(2)) / 200.0).exp();
            let pit = -5.0 * (-((x - 100.0).powi(2) + (y - 60.0).powi(2)) / 300.0).exp();
            let z = 0.02 * x + 0.01 * y + 0.3 * (x / 9.0).sin() * (y / 13.0).cos() + mound + pit;
            points.push(Point3::new(x, y, z));
            let shade = (120.0 + 20.0 * z).clamp(40.0, 230.0) as u16;
            colors.push([shade * 257, (shade - shade / 8) * 257, (shade - shade / 4) * 257]);
        }
    }
    PointCloud { points, colors: Some(colors), ..Default::default() }
}
