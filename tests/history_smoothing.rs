//! The stored history is smoothed, the live view is not: a short synthetic scene is posted to a
//! served site, and once its pipeline has gone idle every stored position says `smoothed` (the last
//! seconds' too, from the idle flush) in JSON, GeoJSON and MF-JSON, and the stored positions are
//! closer to the truth than the live steps the websocket gave for the same times. On SQLite and on
//! PostgreSQL.

mod common;

use std::collections::{BTreeMap, HashSet};
use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Duration;

use common::ws::{collect, connect, next_json, serve};
use common::{Backend, TestApp, json_request, post_detections, request, site_with_uav_map, wait_for};
use serde_json::{Value, json};
use sitetwin::synth::{Scale, SynthConfig, generate};
use sitetwin_tracking::io::objects::{self, FusedObject, ObjectsLine};
use sitetwin_tracking::metrics3d::{Eval3dConfig, evaluate};

/// The synthetic clock starts at 0; live cameras send seconds since the Unix epoch.
const EPOCH: f64 = 1_765_000_000.0;

fn scenario() -> &'static PathBuf {
    static S: OnceLock<PathBuf> = OnceLock::new();
    S.get_or_init(|| {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("history-smoothing-seed1");
        let mut cfg = SynthConfig::for_scale(Scale::Small);
        cfg.seconds = 12.0;
        generate(&cfg, &dir, true).expect("generate");
        dir
    })
}

/// Mean ATE of `est` against the truth, persons only.
fn ate(truth: &[ObjectsLine], est: &[ObjectsLine]) -> f64 {
    let cfg = Eval3dConfig { class: Some("person".into()), ..Eval3dConfig::default() };
    evaluate(truth, est, &cfg).unwrap().ate.mean
}

async fn get(app: &TestApp, uri: &str) -> Value {
    let (s, v) = app.json(request("GET", uri)).await;
    assert_eq!(s, 200, "{uri}: {v}");
    v
}

async fn smoothed_history(backend: Backend) {
    let Some(app) = TestApp::start(backend).await else { return };
    let dir = scenario();
    let addr = serve(&app).await;
    // The site, a map from the UAV cloud (placed by its CRS) and the calibrated cameras.
    let o = sitetwin::synth::frames::ORIGIN;
    let site = site_with_uav_map(&app, "history", json!({"lat": o.lat, "lon": o.lon, "h": o.h}), &dir.join("uav_utm.laz")).await;
    let file: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("cameras.json")).unwrap()).unwrap();
    let mut cameras = BTreeMap::new();
    for entry in file["cameras"].as_array().unwrap() {
        let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry.clone())).await;
        assert_eq!(s, 201, "{cam}");
        cameras.insert(entry["id"].as_str().unwrap().to_string(), cam["id"].as_str().unwrap().to_string());
    }

    // A live client from before the first frame.
    let mut live = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    assert_eq!(next_json(&mut live).await["type"], "snapshot");
    let (seen, collector) = collect(live);
    let (_, t_last) = post_detections(&app, &dir.join("detections.jsonl"), &cameras, EPOCH).await;
    // Caught up and idle: the last frame fused, and neither steps nor revisions coming any more.
    let mut previous = Value::Null;
    let status = wait_for("pipeline idle", Duration::from_secs(120), async || {
        tokio::time::sleep(Duration::from_millis(800)).await;
        let st = get(&app, &format!("/api/v1/sites/{site}/pipeline")).await;
        let quiet = st["last_t"].as_f64().is_some_and(|t| t >= t_last - 0.15) && st["steps"] == previous["steps"] && st["smoothed_t"] == st["last_t"];
        previous = st.clone();
        quiet.then_some(st)
    })
    .await;
    assert!(status["smoothed_steps"].as_u64().unwrap() > 0, "{status}");
    app.state.objects.flush().await.unwrap();

    // The stored history, every point of every object.
    let range = format!("from={}&to={}", EPOCH - 10.0, t_last + 10.0);
    let list = get(&app, &format!("/api/v1/sites/{site}/objects?{range}&limit=1000")).await;
    let objects_seen: Vec<(String, String)> = list["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| (o["id"].as_str().unwrap().to_string(), o["class"].as_str().unwrap().to_string()))
        .collect();
    assert!(!objects_seen.is_empty());
    let mut stored: BTreeMap<i64, Vec<FusedObject>> = BTreeMap::new();
    let mut points = 0;
    for (id, class) in &objects_seen {
        let tr = get(&app, &format!("/api/v1/objects/{id}/trajectory?{range}&limit=10000")).await;
        assert!(tr["next_cursor"].is_null());
        for p in tr["points"].as_array().unwrap() {
            assert_eq!(p["smoothed"], true, "every stored position is smoothed once the pipeline idles: {p}");
            let t_us = (p["t"].as_f64().unwrap() * 1e6).round() as i64;
            let pos: [f64; 3] = serde_json::from_value(p["position"].clone()).unwrap();
            stored.entry(t_us).or_default().push(FusedObject::at(id.clone(), class.clone(), pos, p["method"].as_str().unwrap()));
            points += 1;
        }
        let geo = get(&app, &format!("/api/v1/objects/{id}/trajectory?{range}&limit=10000&format=geojson")).await;
        let flags = geo["properties"]["smoothed"].as_array().unwrap();
        assert_eq!(flags.len(), geo["properties"]["t"].as_array().unwrap().len());
        assert!(flags.iter().all(|f| f == true), "GeoJSON: {}", geo["properties"]);
        let mf = get(&app, &format!("/api/v1/objects/{id}/trajectory?{range}&limit=10000&format=mfjson")).await;
        let prop = &mf["temporalProperties"][0];
        assert_eq!(prop["datetimes"], mf["temporalGeometry"]["datetimes"]);
        assert!(prop["smoothed"]["values"].as_array().unwrap().iter().all(|v| v == "true"), "MF-JSON: {prop}");
    }

    // The live steps the websocket gave, at the times it gave them.
    collector.abort();
    let seen = seen.lock().unwrap().clone();
    let mut live_lines = Vec::new();
    for step in seen.iter().filter(|s| s["type"] == "step") {
        let objects = step["objects"]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| {
                let pos: [f64; 3] = serde_json::from_value(o["position"].clone()).unwrap();
                FusedObject::at(o["id"].as_str().unwrap().to_string(), o["class"].as_str().unwrap().to_string(), pos, o["method"].as_str().unwrap())
            })
            .collect();
        live_lines.push(ObjectsLine { t: step["t"].as_f64().unwrap(), objects });
    }
    let live_times: HashSet<i64> = live_lines.iter().map(|l| (l.t * 1e6).round() as i64).collect();
    let stored_lines: Vec<ObjectsLine> =
        stored.into_iter().filter(|(t, _)| live_times.contains(t)).map(|(t_us, objects)| ObjectsLine { t: t_us as f64 / 1e6, objects }).collect();
    assert!(stored_lines.len() > 20, "{} steps both seen live and stored", stored_lines.len());
    let stored_times: HashSet<i64> = stored_lines.iter().map(|l| (l.t * 1e6).round() as i64).collect();
    let live_lines: Vec<ObjectsLine> = live_lines.into_iter().filter(|l| stored_times.contains(&((l.t * 1e6).round() as i64))).collect();
    assert_eq!(live_lines.len(), stored_lines.len());

    let truth: Vec<ObjectsLine> = objects::parse(&std::fs::read_to_string(dir.join("truth.jsonl")).unwrap(), "truth.jsonl")
        .unwrap()
        .into_iter()
        .map(|mut l| {
            l.t += EPOCH;
            l
        })
        .collect();
    // The revisions really replaced the live positions: moved by centimetres, not metres.
    let mut moved = Vec::new();
    for (l, s) in live_lines.iter().zip(&stored_lines) {
        for o in &l.objects {
            if let Some(p) = s.objects.iter().find(|p| p.id == o.id) {
                moved.push((0..3).map(|i| (p.position[i] - o.position[i]).powi(2)).sum::<f64>().sqrt());
            }
        }
    }
    let mean_moved = moved.iter().sum::<f64>() / moved.len().max(1) as f64;
    assert!(
        moved.len() > 50 && mean_moved > 0.005 && mean_moved < 0.5,
        "{} live positions stored, moved {mean_moved} m on average by smoothing",
        moved.len()
    );
    let (ate_stored, ate_live) = (ate(&truth, &stored_lines), ate(&truth, &live_lines));
    eprintln!(
        "{backend:?}: {points} stored positions, all smoothed; on the {} steps seen live: stored ATE {ate_stored:.3} m, live ATE {ate_live:.3} m; smoothing moved them {mean_moved:.3} m on average",
        stored_lines.len()
    );
    // The map here is the UAV cloud alone: its bias, which no smoother removes, dominates the ATE.
    assert!(ate_stored < ate_live, "stored (smoothed) ATE {ate_stored} vs live {ate_live}");
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stored_history_is_smoothed_and_closer_to_the_truth_than_the_live_view_sqlite() {
    smoothed_history(Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stored_history_is_smoothed_and_closer_to_the_truth_than_the_live_view_postgres() {
    smoothed_history(Backend::Postgres).await;
}
