//! Camera ingest over HTTP and websocket: a batch is acknowledged only once logged, is all or nothing,
//! and a re-sent frame is a duplicate; on the websocket a bad line gets an error and the stream goes
//! on. On SQLite and PostgreSQL.

mod common;

use axum::body::Body;
use axum::http::Request;
use common::ws::{connect, next_json, refused, serve};
use common::{Backend, TestApp, json_request, request};
use futures_util::SinkExt;
use nalgebra::Point3;
use serde_json::{Value, json};
use sitetwin_tracking::camera::{Camera, Distortion, Extrinsics, Intrinsics};
use tokio_tungstenite::tungstenite::Message;

async fn site_and_camera(app: &TestApp) -> (String, String) {
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "ingest", "origin": {"lat": 38.88, "lon": -76.56, "h": 0.0}}))).await;
    assert_eq!(s, 201, "{site}");
    let site = site["id"].as_str().unwrap().to_string();
    let e = Extrinsics::look_at(&Point3::new(0.0, -20.0, 8.0), &Point3::new(0.0, 0.0, 0.0)).unwrap();
    let entry = json!({"id": "gate", "width": 640, "height": 360,
        "intrinsics": {"fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 179.5, "distortion": [0.0, 0.0, 0.0, 0.0, 0.0]},
        "extrinsics": e});
    let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry)).await;
    assert_eq!(s, 201, "{cam}");
    (site, cam["id"].as_str().unwrap().to_string())
}

fn line(camera: &str, frame: u64) -> String {
    json!({"camera": camera, "frame": frame, "t": 1_765_000_000.0 + frame as f64 * 0.1,
        "detections": [{"bbox": [300.0, 150.0, 320.0, 200.0], "score": 0.9, "class": "person"}]})
    .to_string()
}

fn post(cid: &str, lines: &[String]) -> Request<Body> {
    Request::builder()
        .method("POST")
        .uri(format!("/api/v1/cameras/{cid}/detections"))
        .header("content-type", "application/x-ndjson")
        .body(Body::from(lines.join("\n")))
        .unwrap()
}

async fn logged_frames(app: &TestApp) -> i64 {
    let (n,): (i64,) = sqlx::query_as("SELECT COUNT(*) FROM ingest_frames").fetch_one(app.state.db.pool()).await.unwrap();
    n
}

async fn batches(backend: Backend) {
    let Some(app) = TestApp::start(backend).await else { return };
    let (site, cid) = site_and_camera(&app).await;
    let first: Vec<String> = (0..3).map(|f| line("gate", f)).collect();
    let (s, ack) = app.json(post(&cid, &first)).await;
    assert_eq!(s, 200, "{ack}");
    assert_eq!((ack["accepted"].as_u64(), ack["duplicates"].as_u64()), (Some(3), Some(0)));
    let (_, ack) = app.json(post(&cid, &first)).await;
    assert_eq!((ack["accepted"].as_u64(), ack["duplicates"].as_u64()), (Some(0), Some(3)), "a re-sent batch is all duplicates");

    // One bad line refuses the batch: its good line is not stored either.
    let (s, p) = app.json(post(&cid, &[line("gate", 3), "{\"camera\":\"gate\",\"frame\":4}".into()])).await;
    assert_eq!(s, 422, "{p}");
    assert!(p["detail"].as_str().unwrap().contains("line 2"), "{p}");
    assert_eq!(logged_frames(&app).await, 3);
    let (_, ack) = app.json(post(&cid, &[line("gate", 3)])).await;
    assert_eq!(ack["accepted"], 1, "the refused batch's good frame was not stored: {ack}");

    for (body, status, needle) in [
        (vec![line("other", 9)], 422, "other"),
        (vec!["[1,2,3]".to_string()], 422, "line 1"),
        (vec![line("gate", 9).replace("\"t\":", "\"tt\":")], 422, "line 1"),
    ] {
        let (s, p) = app.json(post(&cid, &body)).await;
        assert_eq!(s, status, "{p}");
        assert!(p["detail"].as_str().unwrap().contains(needle), "{p}");
    }
    let (s, _) = app.json(post("cam_nosuchcamera0000", &first)).await;
    assert_eq!(s, 404);
    let (s, _, p) = app.send(Request::post(format!("/api/v1/cameras/{cid}/detections")).body(Body::from(vec![0xffu8, 0xfe])).unwrap()).await;
    assert_eq!(s, 400, "{}", String::from_utf8_lossy(&p));
    assert_eq!(logged_frames(&app).await, 4);

    // No map yet: the frames are kept and the pipeline says what it waits for.
    let mut state = Value::Null;
    for _ in 0..100 {
        let (s, st) = app.json(request("GET", &format!("/api/v1/sites/{site}/pipeline"))).await;
        assert_eq!(s, 200);
        state = st["state"].clone();
        if state != "starting" {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    assert_eq!(state, "waiting for a map");
    let (s, _) = app.json(request("GET", "/api/v1/sites/site_nosuchsite000000/pipeline")).await;
    assert_eq!(s, 404);
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn batches_are_durable_idempotent_and_all_or_nothing_sqlite() {
    batches(Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn batches_are_durable_idempotent_and_all_or_nothing_postgres() {
    batches(Backend::Postgres).await;
}

async fn socket(backend: Backend) {
    let Some(app) = TestApp::start(backend).await else { return };
    let (_, cid) = site_and_camera(&app).await;
    let addr = serve(&app).await;
    assert_eq!(refused(addr, "/api/v1/cameras/cam_nosuchcamera0000/ingest").await, 404);
    let mut ws = connect(addr, &format!("/api/v1/cameras/{cid}/ingest")).await;
    ws.send(Message::text(format!("{}\nnot json\n{}", line("gate", 0), line("gate", 1)))).await.unwrap();
    let error: Value = next_json(&mut ws).await;
    assert_eq!((error["type"].as_str(), error["line"].as_u64()), (Some("error"), Some(2)), "{error}");
    let ack = next_json(&mut ws).await;
    assert_eq!((ack["type"].as_str(), ack["accepted"].as_u64()), (Some("ack"), Some(2)), "{ack}");
    ws.send(Message::binary(vec![1u8, 2, 3])).await.unwrap();
    assert_eq!(next_json(&mut ws).await["type"], "error");
    // The stream carries on after both errors; a re-sent frame is a duplicate.
    ws.send(Message::text(format!("{}\n{}", line("gate", 1), line("gate", 2)))).await.unwrap();
    let ack = next_json(&mut ws).await;
    assert_eq!((ack["accepted"].as_u64(), ack["duplicates"].as_u64()), (Some(1), Some(1)), "{ack}");
    assert_eq!(logged_frames(&app).await, 3);
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn websocket_lines_stand_alone_sqlite() {
    socket(Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn websocket_lines_stand_alone_postgres() {
    socket(Backend::Postgres).await;
}

/// Before the site has a map, cameras with ground correspondences are fused on their ground
/// homographies: positions on the ground plane their clicks give, `method` homography and no map
/// version; cameras without them wait for the map (see `batches`).
async fn homography_before_the_map(backend: Backend) {
    let Some(app) = TestApp::start(backend).await else { return };
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "no map", "origin": {"lat": 38.88, "lon": -76.56, "h": 0.0}}))).await;
    assert_eq!(s, 201, "{site}");
    let site = site["id"].as_str().unwrap().to_string();
    let intrinsics = Intrinsics { fx: 500.0, fy: 500.0, cx: 319.5, cy: 179.5, distortion: Distortion([0.0; 5]) };
    let e = Extrinsics::look_at(&Point3::new(0.0, -20.0, 8.0), &Point3::new(0.0, 0.0, 0.0)).unwrap();
    let camera = Camera::new(640, 360, intrinsics, e).unwrap();
    // Six clicks on flat ground (z = 0), spread over the view.
    let clicks: Vec<Value> = [(-6.0, -4.0), (6.0, -4.0), (-8.0, 6.0), (8.0, 6.0), (0.0, 12.0), (2.0, 0.0)]
        .into_iter()
        .map(|(x, y)| {
            let p = Point3::new(x, y, 0.0);
            let px = camera.project(&p).unwrap();
            json!({"pixel": [px.x, px.y], "site": [x, y, 0.0]})
        })
        .collect();
    let entry = json!({"id": "gate", "width": 640, "height": 360,
        "intrinsics": {"fx": 500.0, "fy": 500.0, "cx": 319.5, "cy": 179.5, "distortion": [0.0, 0.0, 0.0, 0.0, 0.0]},
        "extrinsics": e, "correspondences": clicks});
    let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry)).await;
    assert_eq!(s, 201, "{cam}");
    assert!(cam["calibration"]["ground"].is_object(), "six ground clicks give a ground homography: {cam}");
    let cid = cam["id"].as_str().unwrap().to_string();

    // A person standing at (1, 2) on the ground: the box's bottom centre is their foot.
    let foot = camera.project(&Point3::new(1.0, 2.0, 0.0)).unwrap();
    let lines: Vec<String> = (0..40)
        .map(|k| {
            json!({"camera": "gate", "frame": k, "t": 1_765_000_000.0 + k as f64 * 0.1,
                "detections": [{"bbox": [foot.x - 12.0, foot.y - 60.0, foot.x + 12.0, foot.y], "score": 0.97, "class": "person"}]})
            .to_string()
        })
        .collect();
    let (s, ack) = app.json(post(&cid, &lines)).await;
    assert_eq!(s, 200, "{ack}");
    let objects = common::wait_for("positions on the homography", std::time::Duration::from_secs(30), async || {
        let (_, page) = app.json(request("GET", &format!("/api/v1/sites/{site}/objects?from=1765000000&to=1765000010"))).await;
        let objects = page["objects"].as_array()?.clone();
        (!objects.is_empty()).then_some(objects)
    })
    .await;
    let (_, st) = app.json(request("GET", &format!("/api/v1/sites/{site}/pipeline"))).await;
    assert_eq!(st["state"], "running", "{st}");
    let oid = objects[0]["id"].as_str().unwrap();
    let (_, track) = app.json(request("GET", &format!("/api/v1/objects/{oid}/trajectory"))).await;
    let seen: Vec<&Value> = track["points"].as_array().unwrap().iter().filter(|p| !p["predicted"].as_bool().unwrap()).collect();
    assert!(!seen.is_empty(), "{track}");
    for p in seen {
        assert_eq!(p["method"], "homography", "{p}");
        assert!(p["map_version"].is_null(), "no map yet: {p}");
        let xyz: Vec<f64> = p["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let off = ((xyz[0] - 1.0).powi(2) + (xyz[1] - 2.0).powi(2)).sqrt();
        assert!(off < 0.3 && xyz[2].abs() < 0.1, "the person stands at (1, 2, 0), placed at {xyz:?}");
    }
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cameras_fall_back_on_their_homography_before_the_map_sqlite() {
    homography_before_the_map(Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn cameras_fall_back_on_their_homography_before_the_map_postgres() {
    homography_before_the_map(Backend::Postgres).await;
}
