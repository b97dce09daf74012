//! The live websocket against a served router on a loopback port, with a real websocket client:
//! snapshot then steps in order, a client that never reads holding back neither `publish` nor
//! another client, filters, refusals before the upgrade, clean closes, and the `access_token` form
//! of authentication.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::ws::{PATIENCE, close_code, connect, next_json, refused, serve};
use common::{Backend, TestApp, json_request, request};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use sitetwin::live::{LiveHub, SessionTiming};
use sitetwin::storage::tokens::{self, Role};
use sitetwin::twin::{FusedPosition, FusedStep, SourceRef};
use tokio_tungstenite::tungstenite::{Message, client::IntoClientRequest};

async fn new_site(app: &TestApp, name: &str) -> String {
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": name}))).await;
    assert_eq!(s, 201);
    site["id"].as_str().unwrap().to_string()
}

fn object(id: usize, class: &str, x: f64, y: f64) -> FusedPosition {
    FusedPosition {
        id: format!("obj_{id}"),
        class: class.into(),
        position: [x, y, 0.25],
        wgs84: [37.5 + y * 1e-5, 127.0 + x * 1e-5, 40.25],
        covariance: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.04]],
        velocity: [1.0, 0.0, 0.0],
        method: "raymarch".into(),
        predicted: false,
        degraded: false,
        sources: vec![SourceRef { camera_id: "cam_x".into(), camera: "gate".into(), track: id as u64 }],
    }
}

fn step(site: &str, t: f64, objects: Vec<FusedPosition>) -> Arc<FusedStep> {
    Arc::new(FusedStep { site_id: site.into(), t, map_version: Some(1), objects })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn snapshot_then_every_step_in_order() {
    let app = TestApp::start(Backend::Sqlite).await.unwrap();
    let addr = serve(&app).await;
    let site = new_site(&app, "yard").await;
    let mut ws = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    let snap = next_json(&mut ws).await;
    assert_eq!((snap["type"].as_str(), snap["seq"].as_u64(), snap["site_id"].as_str()), (Some("snapshot"), Some(0), Some(site.as_str())));
    assert_eq!(snap["objects"], json!([]));

    for i in 1..=5u64 {
        let s = step(&site, 100.0 + i as f64, vec![object(1, "person", i as f64, 2.0), object(2, "truck", 20.0, 3.0)]);
        app.state.live.publish(s.clone());
        let m = next_json(&mut ws).await;
        assert_eq!((m["type"].as_str(), m["seq"].as_u64(), m["t"].as_f64()), (Some("step"), Some(i), Some(s.t)));
        assert!(m.get("skipped").is_none(), "{m}");
        // Each object as FusedPosition: site frame and WGS84.
        let mut expected = serde_json::to_value(&*s).unwrap();
        expected["type"] = json!("step");
        expected["seq"] = json!(i);
        assert_eq!(m, expected);
        assert_eq!(m["objects"][0]["wgs84"][0].as_f64(), Some(37.5 + 2.0 * 1e-5));
    }
    // A newcomer's snapshot is the latest step.
    let mut late = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    let snap = next_json(&mut late).await;
    assert_eq!((snap["type"].as_str(), snap["seq"].as_u64(), snap["t"].as_f64()), (Some("snapshot"), Some(5), Some(105.0)));
    assert_eq!(snap["objects"].as_array().unwrap().len(), 2);
    // Other sites' steps do not reach this site's clients.
    app.state.live.publish(step("site_other", 1.0, vec![]));
    app.state.live.publish(step(&site, 106.0, vec![]));
    assert_eq!(next_json(&mut late).await["t"].as_f64(), Some(106.0));
    assert_eq!(next_json(&mut ws).await["seq"].as_u64(), Some(6));
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_never_reads_holds_back_no_one() {
    let app = TestApp::start(Backend::Sqlite).await.unwrap();
    let addr = serve(&app).await;
    let site = new_site(&app, "yard").await;
    let path = format!("/api/v1/sites/{site}/live");
    let mut stalled = connect(addr, &path).await;
    assert_eq!(next_json(&mut stalled).await["type"], "snapshot");
    let mut reader = connect(addr, &path).await;
    assert_eq!(next_json(&mut reader).await["type"], "snapshot");

    // ~200 kB a step; 150 steps are several times what loopback socket buffers hold, so the
    // stalled client's connection is blocked long before the end.
    let objects: Vec<FusedPosition> = (0..600).map(|i| object(i, "person", i as f64, 1.0)).collect();
    let steps = 150u64;
    for i in 1..=steps {
        app.state.live.publish(step(&site, i as f64, objects.clone()));
        let m = next_json(&mut reader).await;
        assert_eq!((m["seq"].as_u64(), m.get("skipped")), (Some(i), None), "the reading client gets every step");
    }
    // The stalled client, once it reads, gets what was buffered, then the newest step with the
    // number it missed.
    let mut seen = vec![];
    loop {
        let m = next_json(&mut stalled).await;
        seen.push((m["seq"].as_u64().unwrap(), m["skipped"].as_u64().unwrap_or(0)));
        if m["seq"].as_u64() == Some(steps) {
            break;
        }
    }
    assert!(seen.windows(2).all(|w| w[1].0 > w[0].0), "in order: {seen:?}");
    let skipped: u64 = seen.iter().map(|s| s.1).sum();
    assert!(skipped > 0, "a stalled client skips stale steps: {seen:?}");
    assert_eq!(seen.len() as u64 + skipped, steps, "every step is either delivered or counted as skipped");
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn filters_apply_per_client_and_bad_ones_are_refused_before_the_upgrade() {
    let app = TestApp::start(Backend::Sqlite).await.unwrap();
    let addr = serve(&app).await;
    let site = new_site(&app, "yard").await;
    let mut all = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    let mut people = connect(addr, &format!("/api/v1/sites/{site}/live?class=person")).await;
    let mut boxed = connect(addr, &format!("/api/v1/sites/{site}/live?class=person,truck&bbox=0,0,10,10")).await;
    for ws in [&mut all, &mut people, &mut boxed] {
        next_json(ws).await;
    }
    let objects = vec![object(1, "person", 1.0, 1.0), object(2, "truck", 5.0, 5.0), object(3, "person", 50.0, 1.0), object(4, "equipment", 2.0, 2.0)];
    app.state.live.publish(step(&site, 1.0, objects));
    let ids = |m: Value| -> Vec<String> { m["objects"].as_array().unwrap().iter().map(|o| o["id"].as_str().unwrap().to_string()).collect() };
    assert_eq!(ids(next_json(&mut all).await), ["obj_1", "obj_2", "obj_3", "obj_4"]);
    assert_eq!(ids(next_json(&mut people).await), ["obj_1", "obj_3"]);
    let m = next_json(&mut boxed).await;
    assert_eq!((m["type"].as_str(), m["seq"].as_u64(), m["t"].as_f64()), (Some("step"), Some(1), Some(1.0)));
    assert_eq!(ids(m), ["obj_1", "obj_2"]);

    for bad in ["?bbox=1,2,3", "?bbox=5,0,1,1", "?bbox=a,b,c,d", "?class=", "?class=person,,truck", "?colour=red"] {
        assert_eq!(refused(addr, &format!("/api/v1/sites/{site}/live{bad}")).await, 400, "{bad}");
    }
    assert_eq!(refused(addr, "/api/v1/sites/site_nope/live").await, 404);
    // A plain HTTP GET is told to use a websocket, as a problem document.
    let (s, p) = app.json(request("GET", &format!("/api/v1/sites/{site}/live"))).await;
    assert_eq!(s, 400, "{p}");
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clients_are_closed_cleanly_on_site_deletion_and_shutdown() {
    let app = TestApp::start(Backend::Sqlite).await.unwrap();
    let addr = serve(&app).await;
    let doomed = new_site(&app, "doomed").await;
    let kept = new_site(&app, "kept").await;
    let mut a = connect(addr, &format!("/api/v1/sites/{doomed}/live")).await;
    let mut b = connect(addr, &format!("/api/v1/sites/{kept}/live")).await;
    next_json(&mut a).await;
    next_json(&mut b).await;
    assert_eq!(app.state.live.client_count(), 2);

    let (s, _) = app.json(request("DELETE", &format!("/api/v1/sites/{doomed}"))).await;
    assert_eq!(s, 204);
    assert_eq!(close_code(&mut a).await, 1000);
    app.state.live.publish(step(&kept, 1.0, vec![]));
    assert_eq!(next_json(&mut b).await["seq"].as_u64(), Some(1), "the other site's client carries on");

    // The client answers pings while it reads; a client's own close ends its session too.
    let mut c = connect(addr, &format!("/api/v1/sites/{kept}/live")).await;
    next_json(&mut c).await;
    c.send(Message::Close(None)).await.unwrap();

    app.state.live.shutdown();
    assert_eq!(close_code(&mut b).await, 1001);
    assert!(app.state.live.drained(PATIENCE).await, "every session ended");
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pings_keep_a_reading_client_and_drop_a_silent_one() {
    let mut app = TestApp::start(Backend::Sqlite).await.unwrap();
    let ping_interval = Duration::from_millis(200);
    app.state.live = Arc::new(LiveHub::with_timing(SessionTiming { ping_interval, ..SessionTiming::default() }));
    let addr = serve(&app).await;
    let site = new_site(&app, "yard").await;
    let mut reading = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    let mut silent = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
    next_json(&mut reading).await;
    next_json(&mut silent).await;
    // The reading client answers each ping (the client library pongs as it reads).
    let (mut pings, until) = (0, tokio::time::Instant::now() + 6 * ping_interval);
    while let Ok(msg) = tokio::time::timeout_at(until, reading.next()).await {
        match msg {
            Some(Ok(Message::Ping(_))) => pings += 1,
            other => panic!("expected only pings, got {other:?}"),
        }
    }
    assert!(pings >= 3, "{pings} pings in {:?}", 6 * ping_interval);
    // The silent one answered none for more than two intervals: closed as going away.
    assert_eq!(close_code(&mut silent).await, 1001);
    app.state.live.publish(step(&site, 1.0, vec![]));
    assert_eq!(next_json(&mut reading).await["seq"].as_u64(), Some(1), "the answering client is still served");
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn viewer_token_in_the_header_or_the_access_token_parameter() {
    let app = TestApp::start_with(Backend::Sqlite, |c| c.no_auth = false).await.unwrap();
    let addr = serve(&app).await;
    let (_, viewer) = tokens::create(&app.state.db, Role::Viewer, None).await.unwrap();
    let (_, ingest) = tokens::create(&app.state.db, Role::Ingest, None).await.unwrap();
    let (s, site) = app
        .json(
            axum::http::Request::post("/api/v1/sites")
                .header("authorization", format!("Bearer {ingest}"))
                .header("content-type", "application/json")
                .body(axum::body::Body::from(json!({"name": "yard"}).to_string()))
                .unwrap(),
        )
        .await;
    assert_eq!(s, 201);
    let site = site["id"].as_str().unwrap();
    let path = format!("/api/v1/sites/{site}/live");

    assert_eq!(refused(addr, &path).await, 401);
    assert_eq!(refused(addr, &format!("{path}?access_token=stk_not_a_real_token")).await, 401);
    let mut by_query = connect(addr, &format!("{path}?class=person&access_token={viewer}")).await;
    assert_eq!(next_json(&mut by_query).await["type"], "snapshot");

    let mut req = format!("ws://{addr}{path}").into_client_request().unwrap();
    req.headers_mut().insert("authorization", format!("Bearer {viewer}").parse().unwrap());
    let (mut by_header, _) = tokio_tungstenite::connect_async(req).await.unwrap();
    assert_eq!(next_json(&mut by_header).await["type"], "snapshot");
    // The query form is for websockets only.
    let (s, _) = app.json(request("GET", &format!("/api/v1/sites?access_token={viewer}"))).await;
    assert_eq!(s, 401);
    app.finish().await;
}

/// Figures, not a check: `cargo test -p sitetwin --test live -- --ignored --nocapture` prints the
/// publish → receive latency of 200 clients at 25 steps/s of 64 objects (all on this machine).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore]
async fn fan_out_figures() {
    let app = TestApp::start(Backend::Sqlite).await.unwrap();
    let addr = serve(&app).await;
    let site = new_site(&app, "yard").await;
    let (clients, steps) = (200usize, 100u64);
    let mut tasks = vec![];
    for _ in 0..clients {
        let mut ws = connect(addr, &format!("/api/v1/sites/{site}/live")).await;
        next_json(&mut ws).await;
        tasks.push(tokio::spawn(async move {
            let (mut latencies, mut skipped) = (vec![], 0u64);
            loop {
                // Only the header fields (they come before `objects`): the clients share the
                // server's two cores, and parsing whole steps would measure them, not the server.
                let Some(Ok(Message::Text(text))) = ws.next().await else { panic!("stream ended") };
                let received = sitetwin::timestamps::now_micros() as f64 / 1e6;
                let head = &text[..text.find(r#","objects""#).unwrap()];
                let m: Value = serde_json::from_str(&format!("{head}}}")).unwrap();
                latencies.push(received - m["t"].as_f64().unwrap());
                skipped += m["skipped"].as_u64().unwrap_or(0);
                if m["seq"].as_u64() == Some(steps) {
                    return (latencies, skipped);
                }
            }
        }));
    }
    let objects: Vec<FusedPosition> = (0..64).map(|i| object(i, "person", i as f64, 1.0)).collect();
    let mut publish_us = vec![];
    let mut tick = tokio::time::interval(Duration::from_millis(40));
    for _ in 0..steps {
        tick.tick().await;
        let s = step(&site, sitetwin::timestamps::now_micros() as f64 / 1e6, objects.clone());
        let started = std::time::Instant::now();
        app.state.live.publish(s);
        publish_us.push(started.elapsed().as_secs_f64() * 1e6);
    }
    let (mut all, mut skipped) = (vec![], 0);
    for t in tasks {
        let (l, s) = t.await.unwrap();
        all.extend(l);
        skipped += s;
    }
    let pct = |v: &mut Vec<f64>, p: f64| {
        v.sort_by(f64::total_cmp);
        v[((v.len() - 1) as f64 * p) as usize]
    };
    println!(
        "{clients} clients, {steps} steps of 64 objects at 25/s: latency p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; skipped {skipped}; publish p50 {:.1} µs, p99 {:.1} µs",
        pct(&mut all, 0.5) * 1e3,
        pct(&mut all, 0.99) * 1e3,
        pct(&mut all, 1.0) * 1e3,
        pct(&mut publish_us, 0.5),
        pct(&mut publish_us, 0.99)
    );
    app.finish().await;
}
