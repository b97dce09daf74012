//! `POST /api/v1/sites/{id}/cameras/refine` on the synthetic site: a camera posted with a
//! deliberately wrong pose is moved towards its true pose by the people the cameras saw together,
//! through the API; the stored camera says it was refined and the live pipeline takes it up; a dry
//! run stores nothing; two refinements at once are one too many; a pose write against a camera
//! edited meanwhile is refused; and the refusals (no cameras, no map, empty window, too few shared
//! sightings, a bad window) say what is missing. On SQLite and on PostgreSQL; the periodic mode
//! (`serve --refine-extrinsics-every`) on SQLite.

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use axum::body::Body;
use axum::http::Request;
use common::{Backend, TestApp, json_request, request, wait_for};
use nalgebra::{Rotation3, Vector3};
use serde_json::{Value, json};
use sitetwin_tracking::calibration::pose_difference;
use sitetwin_tracking::camera::Extrinsics;

/// The synthetic clock starts at 0; live cameras send seconds since the Unix epoch.
const EPOCH: f64 = 1_765_000_000.0;
/// The camera posted with a wrong pose.
const PERTURBED: &str = "cam1";

fn scenario() -> &'static PathBuf {
    common::small_synthetic_site("camera-refinement-seed1")
}

/// `e` tilted by 0.5° about an oblique axis through its centre: a camera knocked on its pole, whose
/// clicks no longer fit (tens of pixels off).
fn perturbed(e: &Extrinsics) -> Extrinsics {
    let turn = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::new(1.0, 0.4, -0.3)), 0.5f64.to_radians());
    let rotation = turn.matrix() * e.rotation_matrix();
    Extrinsics::new(&rotation, &-(rotation * e.centre().coords))
}

fn extrinsics(v: &Value) -> Extrinsics {
    serde_json::from_value(v.clone()).unwrap()
}

fn refine(site: &str, query: &str) -> Request<Body> {
    request("POST", &format!("/api/v1/sites/{site}/cameras/refine{query}"))
}

async fn refused(app: &TestApp, req: Request<Body>, status: u16, needle: &str) {
    let (s, p) = app.json(req).await;
    assert_eq!(s, status, "{p}");
    assert!(p["detail"].as_str().unwrap().contains(needle), "{needle:?} not in {p}");
}

/// Posts the scenario's detections of `cameras` (name → id) with synthetic time in `[from, to)`,
/// two seconds of one camera per request.
async fn stream(app: &TestApp, frames: &[Value], cameras: &BTreeMap<String, String>, from: f64, to: f64) {
    let mut start = from;
    while start < to {
        let end = (start + 2.0).min(to);
        for (name, id) in cameras {
            let lines: Vec<String> = frames
                .iter()
                .filter(|f| f["camera"] == name.as_str() && (start..end).contains(&f["t"].as_f64().unwrap()))
                .map(|f| {
                    let mut f = f.clone();
                    f["t"] = json!(f["t"].as_f64().unwrap() + EPOCH);
                    f.to_string()
                })
                .collect();
            if lines.is_empty() {
                continue;
            }
            let req = Request::post(format!("/api/v1/cameras/{id}/detections")).body(Body::from(lines.join("\n"))).unwrap();
            let (s, ack) = app.json(req).await;
            assert_eq!(s, 200, "{ack}");
        }
        start = end;
    }
}

fn camera_entries() -> Vec<Value> {
    let file: Value = serde_json::from_str(&std::fs::read_to_string(scenario().join("cameras.json")).unwrap()).unwrap();
    file["cameras"].as_array().unwrap().clone()
}

fn detections() -> Vec<Value> {
    let text = std::fs::read_to_string(scenario().join("detections.jsonl")).unwrap();
    text.lines().filter(|l| !l.trim().is_empty()).map(|l| serde_json::from_str(l).unwrap()).collect()
}

/// A site with a map from the scenario's UAV cloud and its cameras, all at their true poses but
/// [`PERTURBED`]: (site id, camera ids by name, true poses by name).
async fn site_with_cameras(app: &TestApp) -> (String, BTreeMap<String, String>, BTreeMap<String, Extrinsics>) {
    let dir = scenario();
    let site = common::site_with_uav_map(app, "refine", common::synthetic_origin(), &dir.join("uav_utm.laz")).await;
    let mut cameras = BTreeMap::new();
    let mut truth = BTreeMap::new();
    for entry in camera_entries() {
        let name = entry["id"].as_str().unwrap().to_string();
        let true_pose = extrinsics(&entry["extrinsics"]);
        let mut entry = entry.clone();
        if name == PERTURBED {
            entry["extrinsics"] = serde_json::to_value(perturbed(&true_pose)).unwrap();
        }
        let (s, c) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry)).await;
        assert_eq!(s, 201, "{c}");
        cameras.insert(name.clone(), c["id"].as_str().unwrap().to_string());
        truth.insert(name, true_pose);
    }
    (site, cameras, truth)
}

async fn refinement(app: &TestApp) {
    let entries = camera_entries();
    let origin = common::synthetic_origin();

    // A site without cameras, then without a map.
    let (_, bare) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "bare", "origin": origin}))).await;
    let bare = bare["id"].as_str().unwrap().to_string();
    refused(app, refine(&bare, ""), 409, "has 0").await;
    for entry in &entries[..2] {
        let (s, c) = app.json(json_request("POST", &format!("/api/v1/sites/{bare}/cameras"), entry.clone())).await;
        assert_eq!(s, 201, "{c}");
    }
    refused(app, refine(&bare, ""), 409, "no map").await;
    refused(app, refine("site_nosuchsite000000", ""), 404, "no site").await;

    let (site, cameras, truth) = site_with_cameras(app).await;
    refused(app, refine(&site, ""), 422, "no logged frames").await;
    refused(app, refine(&site, "?window_s=0"), 400, "window_s").await;
    refused(app, refine(&site, "?window_s=7200"), 400, "window_s").await;
    refused(app, refine(&site, "?window=5"), 400, "window").await;

    let frames = detections();
    let t_end = frames.iter().map(|f| f["t"].as_f64().unwrap()).fold(0.0, f64::max) + 1e-3;
    stream(app, &frames, &cameras, 0.0, t_end).await;
    // Half a second holds at most two sightings of each of the 12 workers: fewer than a camera needs.
    refused(app, refine(&site, "?window_s=0.5"), 422, "shared sightings").await;

    let cam = &cameras[PERTURBED];
    let (_, before) = app.json(request("GET", &format!("/api/v1/cameras/{cam}"))).await;
    let (rot0, centre0) = pose_difference(&extrinsics(&before["extrinsics"]), &truth[PERTURBED]);

    // A dry run reports and stores nothing. Two at once: the second is refused as busy, unless the
    // first was already done when it came.
    let (first, second) = tokio::join!(app.json(refine(&site, "?dry_run=true")), app.json(refine(&site, "?dry_run=true")));
    let [dry, other] = if first.0 == 200 { [first, second] } else { [second, first] };
    assert_eq!(dry.0, 200, "{}", dry.1);
    assert!(other.0 == 200 || (other.0 == 409 && other.1["detail"].as_str().unwrap().contains("already running")), "{other:?}");
    eprintln!("two refinements at once: {} and {}", dry.0, other.0);
    let dry = dry.1;
    assert_eq!(dry["dry_run"], true);
    assert!(dry["sightings"].as_u64().unwrap() >= dry["needed_sightings"].as_u64().unwrap(), "{dry}");
    let report = |r: &Value, name: &str| r["cameras"].as_array().unwrap().iter().find(|c| c["name"] == name).unwrap().clone();
    let dry_cam = report(&dry, PERTURBED);
    assert_eq!((dry_cam["refined"].as_bool(), dry_cam["stored"].as_bool()), (Some(true), Some(false)), "{dry}");
    let (_, unchanged) = app.json(request("GET", &format!("/api/v1/cameras/{cam}"))).await;
    assert_eq!(unchanged["updated_at"], before["updated_at"], "a dry run stores nothing");

    // The real thing.
    let started = std::time::Instant::now();
    let (s, done) = app.json(refine(&site, "")).await;
    let took = started.elapsed();
    assert_eq!(s, 200, "{done}");
    let moved = report(&done, PERTURBED);
    assert_eq!((moved["refined"].as_bool(), moved["stored"].as_bool()), (Some(true), Some(true)), "{done}");
    let foot = &moved["foot_rmse_px"];
    assert!(foot[1].as_f64().unwrap() < foot[0].as_f64().unwrap(), "{moved}");
    let (_, after) = app.json(request("GET", &format!("/api/v1/cameras/{cam}"))).await;
    assert_eq!(after["updated_at"], moved["updated_at"]);
    assert_eq!(after["calibration"]["source"], "refinement", "{after}");
    assert_eq!(after["calibration"]["refinement"]["previous_source"], before["calibration"]["source"], "{after}");
    assert_eq!(after["entry"], before["entry"], "the entry and its clicks stay");
    assert_eq!(after["intrinsics"], before["intrinsics"]);
    let (rot1, centre1) = pose_difference(&extrinsics(&after["extrinsics"]), &truth[PERTURBED]);
    eprintln!(
        "{PERTURBED} against its true pose: {rot0:.3}° / {centre0:.3} m posted, {rot1:.3}° / {centre1:.3} m refined; {} sightings in {} frames, {took:.2?}; cameras: {}",
        done["sightings"],
        done["frames"],
        done["cameras"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| format!("{}: refined {} moved {:.3}°", c["name"], c["refined"], c["moved_deg"].as_f64().unwrap()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    assert!(rot1 < 0.75 * rot0, "rotation error {rot0:.3}° → {rot1:.3}°");
    assert!(centre1 < 0.1, "centre error {centre0:.3} m → {centre1:.3} m");
    for (name, c) in &truth {
        let id = &cameras[name];
        let (_, now) = app.json(request("GET", &format!("/api/v1/cameras/{id}"))).await;
        let (rot, centre) = pose_difference(&extrinsics(&now["extrinsics"]), c);
        // Measured, not asserted: the adjustment also moves the cameras posted at their true poses
        // (by up to a few tenths of a degree on this site; see the report of issue #6).
        eprintln!("{name}: {rot:.3}° / {centre:.3} m from its true pose after the refinement");
    }

    // The live pipeline takes the refined pose up, as it takes any recalibration.
    wait_for("the pipeline uses the refined camera", Duration::from_secs(20), async || {
        let (_, st) = app.json(request("GET", &format!("/api/v1/sites/{site}/pipeline"))).await;
        st["cameras"].as_array()?.iter().any(|c| c["id"] == cam.as_str() && c["updated_at"] == after["updated_at"]).then_some(())
    })
    .await;

    // A pose computed from an older revision is not written over a newer one.
    let row = sitetwin::storage::cameras::get(&app.state.db, cam).await.unwrap().unwrap();
    let stale = sitetwin::storage::cameras::replace_pose(&app.state.db, cam, row.updated_us - 1, &truth[PERTURBED], &row.report, row.updated_us + 5)
        .await
        .unwrap();
    assert!(!stale, "a stale revision must not be written");
    let (_, still) = app.json(request("GET", &format!("/api/v1/cameras/{cam}"))).await;
    assert_eq!((&still["extrinsics"], &still["updated_at"]), (&after["extrinsics"], &after["updated_at"]));
}

on_both_backends!(refines_a_perturbed_camera_through_the_api, refinement);

/// `serve --refine-extrinsics-every`: the same refinement, unasked, once the site has the frames.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refines_periodically_when_asked_to() {
    let app = TestApp::start_with(Backend::Sqlite, |c| {
        c.no_auth = true;
        c.refine_extrinsics_every = Some(Duration::from_secs(1));
    })
    .await
    .unwrap();
    let (site, cameras, truth) = site_with_cameras(&app).await;
    let frames = detections();
    let t_last = frames.iter().map(|f| f["t"].as_f64().unwrap()).fold(0.0, f64::max);
    stream(&app, &frames, &cameras, 0.0, t_last + 1e-3).await;
    let cam = &cameras[PERTURBED];
    let refined = wait_for("a periodic refinement", Duration::from_secs(30), async || {
        let (_, c) = app.json(request("GET", &format!("/api/v1/cameras/{cam}"))).await;
        // Refined from a window that ends at the last frame (earlier turns may have seen fewer).
        let until = c["calibration"]["refinement"]["window"][1].as_f64()?;
        (until >= EPOCH + t_last - 1e-3).then_some(c)
    })
    .await;
    let (rot, _) = pose_difference(&extrinsics(&refined["extrinsics"]), &truth[PERTURBED]);
    eprintln!("{site}: {PERTURBED} refined periodically to {rot:.3}° from its true pose");
    assert!(rot < 0.45, "the periodic refinement moved {PERTURBED} towards its true pose: {rot:.3}°");
    app.finish().await;
}
