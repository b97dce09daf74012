//! `sitetwin demo`: the newcomer's first command. Serves on loopback without authentication and makes
//! sure a demo site with a point cloud exists, pushed through the same HTTP handlers a user's upload
//! goes through.
//!
//! The site is the synthetic construction site (`sitetwin synth`, scale small, seed 1), generated once
//! into the data directory; its georeferenced UAV and TLS clouds are uploaded like a user's.

use std::path::PathBuf;

use axum::body::Body;
use axum::http::Request;
use http_body_util::BodyExt;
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
            let o = crate::synth::frames::ORIGIN;
            let body = serde_json::json!({"name": DEMO_SITE, "origin": {"lat": o.lat, "lon": o.lon, "h": o.h}});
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
    let scenario = state.files.root().join("demo-scenario");
    if !scenario.join("manifest.json").is_file() {
        eprintln!("generating the demo construction site (sitetwin synth --scale small --seed 1) …");
        let out = scenario.clone();
        tokio::task::spawn_blocking(move || crate::synth::generate(&crate::synth::SynthConfig::for_scale(crate::synth::Scale::Small), &out, false))
            .await
            .map_err(|e| CliError::Failed(e.to_string()))?
            .map_err(|e| CliError::Failed(format!("generating the demo site: {e}")))?;
    }
    let manifest: serde_json::Value = std::fs::read(scenario.join("manifest.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .ok_or_else(|| CliError::Failed(format!("{} is unreadable; delete the folder to regenerate it", scenario.display())))?;
    let georeferenced: Vec<String> = manifest["files"]
        .as_array()
        .into_iter()
        .flatten()
        .filter(|f| f["frame"] == "UTM")
        .filter_map(|f| f["name"].as_str().map(str::to_string))
        .collect();
    for name in georeferenced {
        let path: PathBuf = scenario.join(&name);
        let kind = if name.starts_with("uav") { "uav" } else { "tls" };
        let bytes = tokio::fs::read(&path).await.map_err(|e| CliError::Failed(format!("{}: {e}", path.display())))?;
        let stem = name.trim_end_matches(".laz");
        let req = Request::post(format!("/api/v1/sites/{site_id}/clouds?kind={kind}&name={stem}")).body(Body::from(bytes)).expect("request");
        let (status, c) = call(state, req).await?;
        if status != 201 {
            return Err(CliError::Failed(format!("uploading {name} failed: {c}")));
        }
        eprintln!("demo site `{DEMO_SITE}` ({site_id}): {kind} cloud {name}, {} points", c["points"]);
    }
    Ok(())
}
