//! The whole video path against a real RTSP server (issue #9): GStreamer's RTSP server on loopback
//! streams a clip of a red square walking across grey ground (baseline-profile H.264, rendered from
//! a spec); a camera whose entry names that stream is pulled by the server, decoded at the clip's
//! frame rate, detected by the test model, tracked with camera-motion compensation on, and fused:
//! the live websocket shows one object following the square's foot point on the ground.
//!
//! Skips with a NOTICE when the RTSP server's GStreamer packages (`bash scripts/video_env.sh`) or
//! the ONNX venv (`bash scripts/onnx_venv.sh`) are missing; CI installs both.

mod common;

use std::path::Path;
use std::time::Duration;

use common::rtsp::{RtspServer, free_port, rtsp_server_available};
use common::vision::{self, camera_entry, ground_at};
use common::ws::{connect, next_json, serve};
use common::{Backend, TestApp, json_request, request, wait_for};
use serde_json::json;

const FPS: u32 = 10;
const SIDE: u32 = 36;

/// Top-left corner of the square in frame `k` (even numbers: the chroma planes of 4:2:0 H.264 keep
/// the square's colour edges where the luma has them).
fn square_at(k: u32) -> [u32; 2] {
    [150 + 4 * k, 90 + 2 * k]
}

fn start_rtsp_server(dir: &Path) -> RtspServer {
    let spec = json!({
        "width": vision::WIDTH, "height": vision::HEIGHT, "fps": FPS, "frames": 100,
        "background": [30, 30, 30],
        "squares": [{"color": [255, 0, 0], "size": SIDE, "start": square_at(0), "velocity": [4, 2]}],
    });
    let spec_path = dir.join("clip.json");
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    RtspServer::start(free_port(), &spec_path)
}

#[tokio::test]
async fn a_pulled_rtsp_stream_becomes_one_tracked_object_on_the_ground() {
    let Some(models) = vision::test_models() else { return };
    if !rtsp_server_available() {
        return;
    }
    let app = TestApp::start_with(Backend::Sqlite, |c| {
        c.no_auth = true;
        c.detector = Some(vision::detector_settings(&models));
    })
    .await
    .unwrap();
    let server = start_rtsp_server(app.dir.path());
    let url = server.url.clone();
    let o = sitetwin::synth::frames::ORIGIN;
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "rtsp", "origin": {"lat": o.lat, "lon": o.lon, "h": o.h}}))).await;
    assert_eq!(s, 201, "{site}");
    let site = site["id"].as_str().unwrap().to_string();
    let addr = serve(&app).await;
    let mut live = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    assert_eq!(next_json(&mut live).await["type"], "snapshot");
    let entry = camera_entry("mast", Some(json!({"url": url, "motion_compensation": true})));
    let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry)).await;
    assert_eq!(s, 201, "{cam}");
    let cam = cam["id"].as_str().unwrap().to_string();

    // The live view: steps with the square's object, for two seconds of the clip.
    let mut positions = Vec::new();
    let mut ids = std::collections::BTreeSet::new();
    while positions.len() < 2 * FPS as usize {
        let m = tokio::time::timeout(Duration::from_secs(30), next_json(&mut live)).await.expect("live steps from the stream");
        if m["type"] != "step" {
            continue;
        }
        for o in m["objects"].as_array().unwrap() {
            ids.insert(o["id"].as_str().unwrap().to_string());
            positions.push([o["position"][0].as_f64().unwrap(), o["position"][1].as_f64().unwrap()]);
        }
    }
    assert_eq!(ids.len(), 1, "one square, one identity: {ids:?}");
    let path: Vec<[f64; 2]> = (0..100)
        .map(|k| {
            let [x, y] = square_at(k);
            ground_at([x as f64 + SIDE as f64 / 2.0 - 0.5, (y + SIDE) as f64 - 0.5])
        })
        .collect();
    let mut worst: f64 = 0.0;
    for p in &positions {
        let nearest = path.iter().map(|g| ((g[0] - p[0]).powi(2) + (g[1] - p[1]).powi(2)).sqrt()).fold(f64::INFINITY, f64::min);
        assert!(nearest < 0.35, "position ({:.2}, {:.2}) is {nearest:.2} m from the square's path on the ground", p[0], p[1]);
        worst = worst.max(nearest);
    }
    eprintln!("rtsp: {} positions, worst {worst:.3} m from the path", positions.len());

    // The feed's own account: streaming at the clip's rate, every frame decoded and detected or
    // dropped, motion estimated (a fixed camera: the identity, near enough).
    let status = wait_for("the feed reports its stream", Duration::from_secs(10), async || {
        let (_, v) = app.json(request("GET", &format!("/api/v1/cameras/{cam}/video"))).await;
        (v["source"]["state"] == "streaming" && v["source"]["fps"].as_f64().is_some()).then_some(v)
    })
    .await;
    assert_eq!(status["state"], "running", "{status}");
    let fps = status["source"]["fps"].as_f64().unwrap();
    assert!((fps - FPS as f64).abs() < 0.2 * FPS as f64, "decoded at the clip's rate: {status}");
    assert!(status["frames_detected"].as_u64().unwrap() >= 2 * FPS as u64, "{status}");
    assert_eq!(status["last_detections"], 1, "{status}");
    let m = &status["last_motion"];
    let shift = (m[0][2].as_f64().unwrap().powi(2) + m[1][2].as_f64().unwrap().powi(2)).sqrt();
    assert!(shift < 0.5 && (m[0][0].as_f64().unwrap() - 1.0).abs() < 0.01, "a fixed camera has not moved: {m}");
    eprintln!("rtsp feed: {status}");
    app.finish().await;
}
