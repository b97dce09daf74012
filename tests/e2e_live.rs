//! The whole product through its API: create a site, upload the synthetic site's UAV and TLS clouds,
//! register each station to the UAV map as a job (its progress watched on the events websocket), add
//! the cameras by their clicked correspondences, stream the cameras' detections, and check what the
//! live websocket showed and what the history API stored against the synthetic truth — and against
//! the offline `sitetwin fuse` on the same cameras and map. On SQLite and on PostgreSQL.

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use common::ws::{Client, collect, connect, next_json, serve};
use common::{Backend, TestApp, json_request, post_detections, request, upload_request, wait_for};
use futures_util::StreamExt;
use serde_json::{Value, json};
use sitetwin_tracking::io::objects::{self, FusedObject, ObjectsLine};
use sitetwin_tracking::metrics3d::{Eval3dConfig, evaluate};
use tokio_tungstenite::tungstenite::Message;

/// The synthetic clock starts at 0; live cameras send seconds since the Unix epoch.
const EPOCH: f64 = 1_765_000_000.0;

fn scenario() -> &'static PathBuf {
    common::small_synthetic_site("e2e-live-seed1")
}

/// Reads a registration's events websocket to its close: (progress events seen, final state).
async fn watch_job(mut ws: Client) -> (usize, Value) {
    let mut progress = 0;
    let mut last = Value::Null;
    while let Ok(Some(msg)) = tokio::time::timeout(Duration::from_secs(600), ws.next()).await {
        match msg {
            Ok(Message::Text(t)) => {
                let v: Value = serde_json::from_str(&t).unwrap();
                match v["type"].as_str() {
                    Some("progress") => progress += 1,
                    Some("state") => last = v["registration"].clone(),
                    _ => {}
                }
            }
            Ok(Message::Close(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
    (progress, last)
}

fn shifted(lines: Vec<ObjectsLine>, by: f64) -> Vec<ObjectsLine> {
    lines.into_iter().map(|mut l| {
        l.t += by;
        l
    }).collect()
}

fn score(truth: &[ObjectsLine], est: &[ObjectsLine]) -> (f64, f64, f64) {
    let cfg = Eval3dConfig { class: Some("person".into()), ..Eval3dConfig::default() };
    let r = evaluate(truth, est, &cfg).unwrap();
    (r.ate.mean, r.identity.mota, r.identity.idf1)
}

async fn e2e(backend: Backend) {
    let Some(app) = TestApp::start(backend).await else { return };
    let dir = scenario();
    let addr = serve(&app).await;
    let o = sitetwin::synth::frames::ORIGIN;
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "e2e", "origin": {"lat": o.lat, "lon": o.lon, "h": o.h}}))).await;
    assert_eq!(s, 201);
    let site = site["id"].as_str().unwrap().to_string();

    // Clouds, as uploaded by a user.
    let mut ids = BTreeMap::new();
    for (file, kind) in [("uav_utm.laz", "uav"), ("tls0.laz", "tls"), ("tls1.laz", "tls")] {
        let bytes = std::fs::read(dir.join(file)).unwrap();
        let name = file.trim_end_matches(".laz");
        let (s, c) = app.json(upload_request(&format!("/api/v1/sites/{site}/clouds?kind={kind}&name={name}"), bytes)).await;
        assert_eq!(s, 201, "{c}");
        ids.insert(name.to_string(), c["id"].as_str().unwrap().to_string());
    }

    // Registration jobs: each TLS station onto the UAV map; the first one watched live.
    let mut jobs = Vec::new();
    for tls in ["tls0", "tls1"] {
        let body = json!({"source": ids[tls], "target": ids["uav_utm"], "prior": {"rot_deg": 10.0, "trans_m": 10.0}});
        let (s, job) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/registrations"), body)).await;
        assert_eq!(s, 202, "{job}");
        jobs.push(job["id"].as_str().unwrap().to_string());
    }
    let (progress, last) = watch_job(connect(addr, &format!("/api/v1/registrations/{}/events", jobs[0])).await).await;
    assert!(progress > 0, "progress events were seen");
    assert_eq!(last["state"], "succeeded", "{last}");
    for job in &jobs {
        let done = wait_for("registration", Duration::from_secs(600), async || {
            let (_, j) = app.json(request("GET", &format!("/api/v1/registrations/{job}"))).await;
            (j["state"] != "queued" && j["state"] != "running").then_some(j)
        })
        .await;
        assert_eq!(done["state"], "succeeded", "{done}");
    }
    // The map version with every cloud in it.
    wait_for("map with all clouds", Duration::from_secs(300), async || {
        let (_, v) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/versions"))).await;
        let newest = v.as_array()?.first()?.clone();
        (newest["sources"].to_string().matches("cld_").count() >= 3).then_some(newest)
    })
    .await;

    // Cameras by their clicks only: the server calibrates them.
    let file: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("cameras.json")).unwrap()).unwrap();
    let mut cameras = BTreeMap::new();
    let mut calibrated = Vec::new();
    for mut entry in file["cameras"].as_array().unwrap().clone() {
        entry.as_object_mut().unwrap().remove("extrinsics");
        let name = entry["id"].as_str().unwrap().to_string();
        let (s, cam) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry.clone())).await;
        assert_eq!(s, 201, "{cam}");
        cameras.insert(name, cam["id"].as_str().unwrap().to_string());
        entry["extrinsics"] = cam["extrinsics"].clone();
        calibrated.push(entry);
    }

    // A live client, from before the first frame.
    let mut live = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    assert_eq!(next_json(&mut live).await["type"], "snapshot");
    let (seen, collector) = collect(live);

    // Stream the detections in time order, each instant's frames one batch per camera.
    let (frames, t_last) = post_detections(&app, &dir.join("detections.jsonl"), &cameras, EPOCH).await;
    // Caught up and quiet: the last frame fused and no step emitted for a while (the idle flush done).
    let mut previous = Value::Null;
    let status = wait_for("pipeline caught up", Duration::from_secs(120), async || {
        tokio::time::sleep(Duration::from_millis(800)).await;
        let (_, st) = app.json(request("GET", &format!("/api/v1/sites/{site}/pipeline"))).await;
        let quiet = st["last_t"].as_f64().is_some_and(|t| t >= t_last - 0.15)
            && st["steps"] == previous["steps"]
            && st["smoothed_t"] == st["last_t"];
        previous = st.clone();
        quiet.then_some(st)
    })
    .await;
    assert_eq!(status["state"], "running", "{status}");
    // The store commits in batches shortly after the live fan-out: wait for the newest step (and
    // the revisions queued behind it).
    app.state.objects.flush().await.unwrap();
    let t_step = status["last_t"].as_f64().unwrap();
    wait_for("store caught up", Duration::from_secs(30), async || {
        let (_, now) = app.json(request("GET", &format!("/api/v1/sites/{site}/objects?at={t_step}&max_age=0.001"))).await;
        (!now["objects"].as_array()?.is_empty()).then_some(())
    })
    .await;
    // Frames go in time order; a pause on a loaded machine may flush the re-ordering window early.
    assert!(status["late_frames"].as_u64().unwrap() <= frames as u64 / 100, "{status}");
    assert!(status["frames"].as_u64().unwrap() >= frames as u64 - 2, "every frame fused once: {status}");

    // History: every object's trajectory, page by page, back into fusion steps.
    let range = format!("from={}&to={}", EPOCH - 10.0, t_last + 10.0);
    let mut objects_seen = Vec::new();
    let mut cursor: Option<String> = None;
    loop {
        let page = cursor.as_ref().map(|c| format!("&cursor={c}")).unwrap_or_default();
        let (s, list) = app.json(request("GET", &format!("/api/v1/sites/{site}/objects?{range}&limit=50{page}"))).await;
        assert_eq!(s, 200, "{list}");
        objects_seen.extend(list["objects"].as_array().unwrap().iter().map(|o| (o["id"].as_str().unwrap().to_string(), o["class"].as_str().unwrap().to_string())));
        cursor = list["next_cursor"].as_str().map(str::to_string);
        if cursor.is_none() {
            break;
        }
    }
    assert!(!objects_seen.is_empty());
    let mut steps: BTreeMap<i64, Vec<FusedObject>> = BTreeMap::new();
    let mut smoothed = std::collections::HashSet::new();
    for (id, class) in &objects_seen {
        let mut cursor: Option<String> = None;
        loop {
            let page = cursor.as_ref().map(|c| format!("&cursor={c}")).unwrap_or_default();
            let (s, tr) = app.json(request("GET", &format!("/api/v1/objects/{id}/trajectory?{range}&limit=500{page}"))).await;
            assert_eq!(s, 200, "{tr}");
            for p in tr["points"].as_array().unwrap() {
                let t_us = (p["t"].as_f64().unwrap() * 1e6).round() as i64;
                let pos: [f64; 3] = serde_json::from_value(p["position"].clone()).unwrap();
                let method = p["method"].as_str().unwrap();
                steps.entry(t_us).or_default().push(FusedObject::at(id.clone(), class.clone(), pos, method));
                if p["smoothed"] == true {
                    smoothed.insert((t_us, id.clone()));
                }
            }
            cursor = tr["next_cursor"].as_str().map(str::to_string);
            if cursor.is_none() {
                break;
            }
        }
    }
    let stored: Vec<ObjectsLine> = steps.into_iter().map(|(t_us, objects)| ObjectsLine { t: t_us as f64 / 1e6, objects }).collect();

    // What the live client saw is what was stored, until the store revised it with the positions
    // smoothed over the frames after it (`--smoothing-lag`): those moved, but not far.
    // The client may still be catching up on a loaded machine: wait (bounded) for the newest step.
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while std::time::Instant::now() < deadline && seen.lock().unwrap().last().is_none_or(|l| l["seq"] != status["steps"]) {
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    collector.abort();
    let seen = seen.lock().unwrap().clone();
    // Frames go in faster than real time, so a busy client skips steps; it always ends on the newest.
    let last = seen.last().expect("the live client saw steps");
    assert_eq!(last["seq"], status["steps"], "the live client ends on the last step published: {}", last["seq"]);
    let skipped: u64 = seen.iter().filter_map(|s| s["skipped"].as_u64()).sum();
    assert_eq!(seen.iter().filter(|s| s["type"] == "step").count() as u64 + skipped, status["steps"].as_u64().unwrap(), "every step seen or counted as skipped");
    let by_t: BTreeMap<i64, &ObjectsLine> = stored.iter().map(|l| ((l.t * 1e6).round() as i64, l)).collect();
    let mut compared = 0;
    for step in seen.iter().filter(|s| s["type"] == "step") {
        let t_us = (step["t"].as_f64().unwrap() * 1e6).round() as i64;
        let Some(line) = by_t.get(&t_us) else { continue };
        for o in step["objects"].as_array().unwrap() {
            let stored = line.objects.iter().find(|s| s.id == o["id"].as_str().unwrap()).unwrap_or_else(|| panic!("live object {} not stored at {t_us}", o["id"]));
            let p: [f64; 3] = serde_json::from_value(o["position"].clone()).unwrap();
            if smoothed.contains(&(t_us, stored.id.clone())) {
                let d = (0..3).map(|i| (p[i] - stored.position[i]).powi(2)).sum::<f64>().sqrt();
                assert!(d < 1.5, "live {p:?} vs smoothed {:?} at {t_us}", stored.position);
            } else {
                assert!((0..3).all(|i| (p[i] - stored.position[i]).abs() < 1e-6));
            }
            assert!(o["wgs84"][0].as_f64().unwrap().abs() > 1.0, "live positions carry WGS84");
            compared += 1;
        }
    }
    assert!(compared > 0);
    assert_eq!(smoothed.len(), stored.iter().map(|l| l.objects.len()).sum::<usize>(), "the idle pipeline smoothed all the stored history");

    // Against the truth, and against the offline pipeline on the same calibrated cameras and map.
    let truth = objects::parse(&std::fs::read_to_string(dir.join("truth.jsonl")).unwrap(), "truth.jsonl").unwrap();
    let (ate, mota, idf1) = score(&shifted(truth.clone(), EPOCH), &stored);
    let work = app.dir.path().join("offline");
    std::fs::create_dir_all(&work).unwrap();
    std::fs::write(work.join("cameras.json"), json!({"cameras": calibrated}).to_string()).unwrap();
    let (s, _, map) = app.send(request("GET", &format!("/api/v1/sites/{site}/map"))).await;
    assert_eq!(s, 200);
    std::fs::write(work.join("map.laz"), map).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sitetwin"))
        // Like for like: the live server keeps the poses its cameras' clicks give, while offline
        // fusion would refine them from the shared sightings first.
        .args(["fuse", "--no-refine-extrinsics", "--cameras"])
        .arg(work.join("cameras.json"))
        .arg("--map")
        .arg(work.join("map.laz"))
        .arg("--detections")
        .arg(dir.join("detections.jsonl"))
        .arg("--out")
        .arg(work.join("objects.jsonl"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let offline = objects::parse(&std::fs::read_to_string(work.join("objects.jsonl")).unwrap(), "objects.jsonl").unwrap();
    let (ate_off, mota_off, idf1_off) = score(&truth, &offline);
    eprintln!(
        "{backend:?}: live history ATE {ate:.3} m, MOTA {mota:.3}, IDF1 {idf1:.3}; offline fuse ATE {ate_off:.3} m, MOTA {mota_off:.3}, IDF1 {idf1_off:.3}; {} live steps seen, {compared} positions compared",
        seen.len()
    );
    assert!(ate <= ate_off + 0.03, "live ATE {ate} vs offline {ate_off}");
    assert!(idf1 >= idf1_off - 0.05, "live IDF1 {idf1} vs offline {idf1_off}");
    assert!(mota >= mota_off - 0.05, "live MOTA {mota} vs offline {mota_off}");
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn site_to_live_twin_through_the_api_sqlite() {
    e2e(Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn site_to_live_twin_through_the_api_postgres() {
    e2e(Backend::Postgres).await;
}
