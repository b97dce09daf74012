//! `kill -9` of the server in the middle of camera ingest, then a restart on the same data: every
//! frame the server acknowledged is fused into stored positions (the restarted server replays its
//! ingest log), nothing is stored twice, and ingest resumes where the cameras left off. On SQLite and
//! on PostgreSQL, against the real `sitetwin serve` binary over loopback.

mod common;

use std::collections::BTreeSet;
use std::io::{Read, Write};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::ws::{Client, connect, next_json};
use common::{Backend, TestApp, json_request, request, upload_request};
use futures_util::SinkExt;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

const EPOCH: f64 = 1_765_000_000.0;

fn scenario() -> &'static PathBuf {
    common::small_synthetic_site("ingest-crash-seed1")
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// `sitetwin serve` on the test's data directory and database.
fn spawn_server(app: &TestApp, port: u16) -> Child {
    let config = &app.state.config;
    Command::new(env!("CARGO_BIN_EXE_sitetwin"))
        .args(["serve", "--no-auth", "--log", "warn", "--bind", &format!("127.0.0.1:{port}")])
        .arg("--data-dir")
        .arg(&config.data_dir)
        .args(["--database-url", &config.effective_database_url()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start sitetwin serve")
}

/// A GET over a plain TCP connection (HTTP/1.1, connection close): the body as JSON.
fn http_get(port: u16, path: &str) -> Option<Value> {
    let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    s.set_read_timeout(Some(Duration::from_secs(10))).ok()?;
    write!(s, "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n").ok()?;
    let mut text = String::new();
    s.read_to_string(&mut text).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    if !head.starts_with("HTTP/1.1 200") {
        return None;
    }
    // The server answers small bodies with a content length, not chunks.
    serde_json::from_str(body).ok()
}

async fn until<T>(what: &str, mut probe: impl FnMut() -> Option<T>) -> T {
    let started = Instant::now();
    loop {
        if let Some(v) = probe() {
            return v;
        }
        assert!(started.elapsed() < Duration::from_secs(120), "{what}: not within 2 min");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// Stored step times (µs) of the site, from every object's trajectory.
async fn stored_times(app: &TestApp, site: &str) -> BTreeSet<i64> {
    let (_, list) = app.json(request("GET", &format!("/api/v1/sites/{site}/objects?from={}&to={}&limit=10000", EPOCH - 10.0, EPOCH + 100.0))).await;
    let mut times = BTreeSet::new();
    for o in list["objects"].as_array().unwrap() {
        let (_, tr) = app.json(request("GET", &format!("/api/v1/objects/{}/trajectory?limit=10000", o["id"].as_str().unwrap()))).await;
        let points = tr["points"].as_array().unwrap();
        let mut own: Vec<i64> = points.iter().map(|p| (p["t"].as_f64().unwrap() * 1e6).round() as i64).collect();
        let n = own.len();
        own.dedup();
        assert_eq!(own.len(), n, "an object has two positions at one time");
        times.extend(own);
    }
    times
}

/// Sends frames one message each, in order, awaiting each acknowledgement; returns how many of them
/// were acknowledged as new.
async fn send(clients: &mut [(String, Client)], frames: &[Value]) -> u64 {
    let mut accepted = 0;
    for f in frames {
        let name = f["camera"].as_str().unwrap();
        let (_, ws) = clients.iter_mut().find(|(n, _)| n == name).unwrap();
        ws.send(Message::text(f.to_string())).await.unwrap();
        let ack = next_json(ws).await;
        assert_eq!(ack["type"], "ack", "{ack}");
        accepted += ack["accepted"].as_u64().unwrap();
    }
    accepted
}

async fn crash(backend: Backend) {
    let Some(app) = TestApp::start(backend).await else { return };
    let dir = scenario();
    // The site, a map from the UAV cloud (placed by its CRS) and the cameras, through the API.
    let o = sitetwin::synth::frames::ORIGIN;
    let (_, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "crash", "origin": {"lat": o.lat, "lon": o.lon, "h": o.h}}))).await;
    let site = site["id"].as_str().unwrap().to_string();
    let (s, c) = app.json(upload_request(&format!("/api/v1/sites/{site}/clouds?kind=uav&name=uav"), std::fs::read(dir.join("uav_utm.laz")).unwrap())).await;
    assert_eq!(s, 201, "{c}");
    let (s, b) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/map"), json!({}))).await;
    assert_eq!(s, 202, "{b}");
    let started = Instant::now();
    while app.json(request("GET", &format!("/api/v1/sites/{site}/map/versions"))).await.1.as_array().is_none_or(|a| a.is_empty()) {
        assert!(started.elapsed() < Duration::from_secs(120), "map build");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    let file: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("cameras.json")).unwrap()).unwrap();
    let mut cameras = Vec::new();
    for entry in file["cameras"].as_array().unwrap() {
        let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry.clone())).await;
        assert_eq!(s, 201, "{cam}");
        cameras.push((entry["id"].as_str().unwrap().to_string(), cam["id"].as_str().unwrap().to_string()));
    }
    let text = std::fs::read_to_string(dir.join("detections.jsonl")).unwrap();
    let mut frames: Vec<Value> = text.lines().filter(|l| !l.trim().is_empty()).map(|l| serde_json::from_str(l).unwrap()).collect();
    frames.sort_by(|a, b| a["t"].as_f64().unwrap().total_cmp(&b["t"].as_f64().unwrap()));
    for f in &mut frames {
        f["t"] = json!(f["t"].as_f64().unwrap() + EPOCH);
    }
    let half = frames.len() / 2;

    // First server: half the frames, every one acknowledged, then SIGKILL.
    let port = free_port();
    let mut server = spawn_server(&app, port);
    until("server up", || http_get(port, "/healthz").or_else(|| http_get(port, "/api/v1/sites"))).await;
    let mut clients = Vec::new();
    for (name, id) in &cameras {
        clients.push((name.clone(), connect(format!("127.0.0.1:{port}").parse().unwrap(), &format!("/api/v1/cameras/{id}/ingest")).await));
    }
    assert_eq!(send(&mut clients, &frames[..half]).await, half as u64);
    server.kill().unwrap(); // SIGKILL: no shutdown, no flush
    server.wait().unwrap();
    drop(clients);
    let acked_until = frames[half - 1]["t"].as_f64().unwrap();

    // Second server on the same data: it replays the log and stores what the first did not.
    let port = free_port();
    let mut server = spawn_server(&app, port);
    let replayed = until("replay", || {
        let st = http_get(port, &format!("/api/v1/sites/{site}/pipeline"))?;
        (st["replayed_frames"].as_u64()? > 0 && st["last_t"].as_f64()? >= acked_until - 0.15).then_some(st)
    })
    .await;
    tokio::time::sleep(Duration::from_millis(1500)).await; // the store commits in batches
    let times = stored_times(&app, &site).await;
    let first = *times.first().unwrap();
    let ticks_until = |t: f64| ((t * 10.0).floor() as i64) * 100_000;
    let missing: Vec<i64> = (0..).map(|k| first + k * 100_000).take_while(|t| *t <= ticks_until(acked_until - 0.2)).filter(|t| !times.contains(t)).collect();
    assert!(missing.is_empty(), "steps of acknowledged frames missing after the restart: {missing:?} (pipeline {replayed})");

    // Ingest resumes: the cameras reconnect, re-send the last few acknowledged frames (duplicates) and go on.
    let mut clients = Vec::new();
    for (name, id) in &cameras {
        clients.push((name.clone(), connect(format!("127.0.0.1:{port}").parse().unwrap(), &format!("/api/v1/cameras/{id}/ingest")).await));
    }
    let resent = 8;
    assert_eq!(send(&mut clients, &frames[half - resent..half]).await, 0, "re-sent frames are duplicates");
    assert_eq!(send(&mut clients, &frames[half..]).await, (frames.len() - half) as u64);
    let t_last = frames.last().unwrap()["t"].as_f64().unwrap();
    until("caught up", || http_get(port, &format!("/api/v1/sites/{site}/pipeline")).and_then(|st| (st["last_t"].as_f64()? >= t_last - 0.15).then_some(()))).await;
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let times = stored_times(&app, &site).await;
    let missing: Vec<i64> = (0..).map(|k| first + k * 100_000).take_while(|t| *t <= ticks_until(t_last - 0.2)).filter(|t| !times.contains(t)).collect();
    assert!(missing.is_empty(), "steps missing after ingest resumed: {missing:?}");
    eprintln!("{backend:?}: {} steps stored across a kill -9; {} frames replayed at restart", times.len(), replayed["replayed_frames"]);
    server.kill().unwrap();
    server.wait().unwrap();
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acknowledged_frames_survive_kill_9_sqlite() {
    crash(Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn acknowledged_frames_survive_kill_9_postgres() {
    crash(Backend::Postgres).await;
}
