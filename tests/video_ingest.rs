//! Cameras that send images (issue #9) through the API: without a detector the server says what is
//! missing; with the test detector (a generated ONNX model that finds red squares from the pixels)
//! pushed JPEG frames — over HTTP and as websocket binary messages — become detections, tracks and
//! fused positions on the live websocket, where the square's foot point lands on the ground under
//! it. Bad frames get 4xx answers and leave the feed running.

mod common;

use std::time::Duration;

use axum::body::Body;
use axum::http::Request;
use common::vision::{self, HEIGHT, WIDTH, camera_entry, frame_with_squares, ground_at, jpeg};
use common::ws::{connect, next_json, serve};
use common::{Backend, TestApp, json_request, request, wait_for};
use futures_util::SinkExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

const EPOCH: f64 = 1_765_000_000.0;

fn frame_request(camera: &str, t: Option<f64>, body: Vec<u8>, content_type: &str) -> Request<Body> {
    let uri = match t {
        Some(t) => format!("/api/v1/cameras/{camera}/frames?t={t}"),
        None => format!("/api/v1/cameras/{camera}/frames"),
    };
    Request::post(uri).header("content-type", content_type).body(Body::from(body)).unwrap()
}

async fn site_with_camera(app: &TestApp, video: Option<Value>) -> (String, String) {
    let o = sitetwin::synth::frames::ORIGIN;
    let name = sitetwin::ids::new_id("video");
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": name, "origin": {"lat": o.lat, "lon": o.lon, "h": o.h}}))).await;
    assert_eq!(s, 201, "{site}");
    let site = site["id"].as_str().unwrap().to_string();
    let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), camera_entry("gate", video))).await;
    assert_eq!(s, 201, "{cam}");
    (site, cam["id"].as_str().unwrap().to_string())
}

#[tokio::test]
async fn without_a_detector_the_server_says_what_is_missing() {
    let app = TestApp::start(Backend::Sqlite).await.unwrap();
    let (s, d) = app.json(request("GET", "/api/v1/detector")).await;
    assert_eq!((s.as_u16(), d["configured"].as_bool()), (200, Some(false)), "{d}");
    assert!(d["detail"].as_str().unwrap().contains("--detector-model"), "{d}");

    let (_, pushed) = site_with_camera(&app, None).await;
    let (s, v) = app.json(request("GET", &format!("/api/v1/cameras/{pushed}/video"))).await;
    assert_eq!(s, 404, "a camera with no video block has no feed: {v}");
    let frame = jpeg(&frame_with_squares(&[([100, 100], 40)]));
    let (s, v) = app.json(frame_request(&pushed, Some(EPOCH), frame, "image/jpeg")).await;
    assert_eq!(s, 503, "{v}");
    assert!(v["detail"].as_str().unwrap().contains("--detector-model"), "{v}");

    let (_, pulled) = site_with_camera(&app, Some(json!({"url": "rtsp://127.0.0.1:9/none"}))).await;
    let (s, v) = app.json(request("GET", &format!("/api/v1/cameras/{pulled}/video"))).await;
    assert_eq!((s.as_u16(), v["state"].as_str()), (200, Some("needs a detector")), "{v}");

    // Stream credentials are never shown, and an entry sent back as shown keeps them.
    let (s, shown) = app.json(json_request("PUT", &format!("/api/v1/cameras/{pulled}"), camera_entry("gate", Some(json!({"url": "rtsp://admin:s3cret@127.0.0.1:9/x"}))))).await;
    assert_eq!(s, 200, "{shown}");
    assert_eq!(shown["entry"]["video"]["url"], "rtsp://***@127.0.0.1:9/x", "{shown}");
    let (s, again) = app.json(json_request("PUT", &format!("/api/v1/cameras/{pulled}"), shown["entry"].clone())).await;
    assert_eq!(s, 200, "{again}");
    let stored = sitetwin::storage::cameras::get(&app.state.db, &pulled).await.unwrap().unwrap();
    assert_eq!(stored.record.video.unwrap().url.as_deref(), Some("rtsp://admin:s3cret@127.0.0.1:9/x"));
    let moved = camera_entry("gate", Some(json!({"url": "rtsp://***@10.0.0.9/x"})));
    let (s, v) = app.json(json_request("PUT", &format!("/api/v1/cameras/{pulled}"), moved)).await;
    assert_eq!(s, 422, "a placeholder for another url stands for no known password: {v}");

    // A bad stream url is refused when the camera is stored, not when it is first pulled.
    let site = app.new_site("bad-url").await;
    let (s, v) =
        app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), camera_entry("x", Some(json!({"url": "file:///etc/passwd"}))))).await;
    assert_eq!(s, 422, "{v}");
    app.finish().await;
}

/// Where the test square is at step `k`: walking right and towards the camera.
fn square_at(k: u32) -> ([u32; 2], u32) {
    ([150 + 12 * k, 90 + 3 * k], 36)
}

/// The ground under the square's bottom centre (the foot point of a box without keypoints).
fn expected_ground(k: u32) -> [f64; 2] {
    let ([x, y], side) = square_at(k);
    // Box corners are pixel edges; the detector reports continuous coordinates.
    ground_at([x as f64 + side as f64 / 2.0 - 0.5, (y + side) as f64 - 0.5])
}

#[tokio::test]
async fn pushed_frames_become_tracked_positions_on_the_live_websocket() {
    let Some(models) = vision::test_models() else { return };
    let app = TestApp::start_with(Backend::Sqlite, |c| {
        c.no_auth = true;
        c.detector = Some(vision::detector_settings(&models));
    })
    .await
    .unwrap();
    let (s, d) = app.json(request("GET", "/api/v1/detector")).await;
    assert_eq!((s.as_u16(), d["configured"].as_bool(), d["detector"]["task"].as_str()), (200, Some(true), Some("detect")), "{d}");
    assert_eq!(d["detector"]["input"], json!([640, 640]), "{d}");

    let (_, detections_only) = site_with_camera(&app, None).await;
    let (s, v) = app.json(frame_request(&detections_only, Some(EPOCH), jpeg(&frame_with_squares(&[])), "image/jpeg")).await;
    assert_eq!(s, 409, "a camera without a video block takes detections only: {v}");
    let (site, cam) = site_with_camera(&app, Some(json!({}))).await;
    let addr = serve(&app).await;
    let mut live = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    assert_eq!(next_json(&mut live).await["type"], "snapshot");
    let mut ingest = connect(addr, &format!("/api/v1/cameras/{cam}/ingest")).await;

    // Bad frames first: each refused with its reason, nothing started on them.
    let (s, v) = app.json(frame_request(&cam, Some(EPOCH), b"not a jpeg".to_vec(), "image/jpeg")).await;
    assert_eq!(s, 422, "{v}");
    let (s, v) = app.json(frame_request(&cam, Some(EPOCH), jpeg(&frame_with_squares(&[])), "image/png")).await;
    assert_eq!(s, 415, "{v}");
    let mut small = sitetwin_tracking::image::RgbImage::filled(WIDTH / 2, HEIGHT / 2, [0, 0, 0]);
    small.set_pixel(0, 0, [255, 255, 255]);
    let (s, v) = app.json(frame_request(&cam, Some(EPOCH), jpeg(&small), "image/jpeg")).await;
    assert_eq!(s, 422, "{v}");
    assert!(v["detail"].as_str().unwrap().contains("calibrated at 640×360"), "{v}");
    let (s, v) = app.json(frame_request(&cam, Some(f64::NAN), jpeg(&small), "image/jpeg")).await;
    assert_eq!(s, 400, "{v}");

    // A video camera's detections are the server's own: sent ones are refused.
    let line = format!(r#"{{"camera":"gate","frame":1,"t":{EPOCH},"detections":[]}}"#);
    let (s, v) = app.json(Request::post(format!("/api/v1/cameras/{cam}/detections")).body(Body::from(line.clone())).unwrap()).await;
    assert_eq!(s, 409, "{v}");
    ingest.send(Message::text(line)).await.unwrap();
    let refused = next_json(&mut ingest).await;
    assert!(refused["type"] == "error" && refused["detail"].as_str().unwrap().contains("video block"), "{refused}");

    // A frame not after the previous one is refused with the reason.
    let now = sitetwin::timestamps::seconds(sitetwin::timestamps::now_micros());
    let (s, v) = app.json(frame_request(&cam, Some(now - 1.0), jpeg(&frame_with_squares(&[])), "image/jpeg")).await;
    assert_eq!(s, 202, "{v}");
    let (s, v) = app.json(frame_request(&cam, Some(now - 1.5), jpeg(&frame_with_squares(&[])), "image/jpeg")).await;
    assert_eq!(s, 422, "{v}");
    assert!(v["detail"].as_str().unwrap().contains("time order"), "{v}");

    // Thirty steps at 10 Hz, the even ones over HTTP and the odd ones over the websocket (timed
    // on arrival there, so those go at the real pace).
    let steps = 30;
    for k in 0..steps {
        let body = jpeg(&frame_with_squares(&[square_at(k)]));
        if k % 2 == 0 {
            let (s, v) =
                app.json(frame_request(&cam, Some(sitetwin::timestamps::seconds(sitetwin::timestamps::now_micros())), body, "image/jpeg")).await;
            assert_eq!(s, 202, "{v}");
        } else {
            ingest.send(Message::binary(body)).await.unwrap();
            let ack = next_json(&mut ingest).await;
            assert_eq!(ack["type"], "frame", "{ack}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let status = wait_for("every pushed frame detected or dropped", Duration::from_secs(20), async || {
        let (_, v) = app.json(request("GET", &format!("/api/v1/cameras/{cam}/video"))).await;
        let done = v["frames_detected"].as_u64()? + v["frames_dropped"].as_u64()?;
        (done > steps as u64).then_some(v)
    })
    .await;
    assert_eq!(status["state"], "running", "{status}");
    assert_eq!(status["frames_received"], steps + 1, "{status}");
    assert!(status["frames_detected"].as_u64().unwrap() >= (steps as u64) * 2 / 3, "the detector kept up with 10 Hz: {status}");
    assert_eq!(status["last_detections"], 1, "{status}");

    // The live view: one object, following the square, on the ground under its foot point.
    let mut seen = Vec::new();
    while seen.len() < 10 {
        let m = next_json(&mut live).await;
        if m["type"] != "step" {
            continue;
        }
        for o in m["objects"].as_array().unwrap() {
            seen.push((o["id"].as_str().unwrap().to_string(), o["position"].clone()));
        }
    }
    let ids: std::collections::BTreeSet<_> = seen.iter().map(|(id, _)| id.clone()).collect();
    assert_eq!(ids.len(), 1, "one square, one identity: {ids:?}");
    let track_ground: Vec<[f64; 2]> = (0..steps).map(expected_ground).collect();
    let mut worst: f64 = 0.0;
    for (_, p) in &seen {
        let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        let nearest = track_ground.iter().map(|g| ((g[0] - x).powi(2) + (g[1] - y).powi(2)).sqrt()).fold(f64::INFINITY, f64::min);
        assert!(nearest < 0.35, "position ({x:.2}, {y:.2}) is {nearest:.2} m from the square's path");
        worst = worst.max(nearest);
    }
    eprintln!("pushed frames: {} positions, worst {worst:.3} m from the path; feed {status}", seen.len());
    app.finish().await;
}

#[tokio::test]
async fn a_restarted_server_starts_the_feeds_of_its_stored_video_cameras() {
    let Some(models) = vision::test_models() else { return };
    let configure = |c: &mut sitetwin::config::ServerConfig| {
        c.no_auth = true;
        c.detector = Some(vision::detector_settings(&models));
    };
    let mut app = TestApp::start_with(Backend::Sqlite, configure).await.unwrap();
    let (_, cam) = site_with_camera(&app, Some(json!({"motion_compensation": true}))).await;
    let (s, v) = app.json(request("GET", &format!("/api/v1/cameras/{cam}/video"))).await;
    assert_eq!((s.as_u16(), v["state"].as_str()), (200, Some("waiting for frames")), "{v}");

    // The same data directory, opened again: the camera's feed is back before any request touches it.
    let mut config = sitetwin::config::ServerConfig::new(app.dir.path().join("data"));
    configure(&mut config);
    app.state.db.close().await;
    app.state = sitetwin::app::build_state(config).await.unwrap();
    let (s, v) = app.json(request("GET", &format!("/api/v1/cameras/{cam}/video"))).await;
    assert_eq!((s.as_u16(), v["state"].as_str(), v["motion_compensation"].as_bool()), (200, Some("waiting for frames"), Some(true)), "{v}");
    let (s, v) = app.json(frame_request(&cam, None, jpeg(&frame_with_squares(&[square_at(0)])), "image/jpeg")).await;
    assert_eq!(s, 202, "{v}");
    wait_for("the pushed frame detected after the restart", Duration::from_secs(10), async || {
        let (_, v) = app.json(request("GET", &format!("/api/v1/cameras/{cam}/video"))).await;
        (v["frames_detected"] == 1).then_some(())
    })
    .await;
    app.finish().await;
}
