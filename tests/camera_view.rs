//! `GET /api/v1/cameras/{cid}/view` on the synthetic site: each sample's point lies on its pixel's
//! ray (it projects back to the pixel, at the stated range from the camera centre), the grid has
//! the size asked for, ground and things standing on it are told apart, and the refusals (no map
//! yet, an unknown camera, a grid too large or empty, an unknown parameter) say what is wrong. On
//! SQLite and on PostgreSQL.

mod common;

use std::path::PathBuf;

use common::{TestApp, json_request, request};
use nalgebra::{Point3, Vector2};
use serde_json::{Value, json};
use sitetwin_tracking::camera::CameraRecord;

fn scenario() -> &'static PathBuf {
    common::small_synthetic_site("camera-view-seed1")
}

fn first_camera() -> Value {
    let file: Value = serde_json::from_str(&std::fs::read_to_string(scenario().join("cameras.json")).unwrap()).unwrap();
    file["cameras"][0].clone()
}

async fn refused(app: &TestApp, uri: &str, status: u16, needle: &str) {
    let (s, p) = app.json(request("GET", uri)).await;
    assert_eq!(s, status, "{uri}: {p}");
    assert!(p["detail"].as_str().unwrap().contains(needle), "{needle:?} not in {p}");
}

async fn views(app: &TestApp) {
    let entry = first_camera();
    let record: CameraRecord = serde_json::from_value(entry.clone()).unwrap();
    let camera = record.camera().unwrap().expect("synthetic cameras carry their true extrinsics");

    // A camera on a site without a map.
    let (_, bare) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "bare", "origin": common::synthetic_origin()}))).await;
    let bare = bare["id"].as_str().unwrap();
    let (s, c) = app.json(json_request("POST", &format!("/api/v1/sites/{bare}/cameras"), entry.clone())).await;
    assert_eq!(s, 201, "{c}");
    refused(app, &format!("/api/v1/cameras/{}/view", c["id"].as_str().unwrap()), 409, "no map").await;
    refused(app, "/api/v1/cameras/cam_nosuchcamera00000/view", 404, "no camera").await;

    let site = common::site_with_uav_map(app, "view", common::synthetic_origin(), &scenario().join("uav_utm.laz")).await;
    let (s, c) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry.clone())).await;
    assert_eq!(s, 201, "{c}");
    let cam = c["id"].as_str().unwrap().to_string();
    for (query, needle) in [
        ("cols=0", "cols and rows"),
        ("rows=257", "cols and rows"),
        ("cols=1&corners=true", "with corners"),
        ("cols=-3", "bad query"),
        ("colz=8", "bad query"),
    ] {
        refused(app, &format!("/api/v1/cameras/{cam}/view?{query}"), 400, needle).await;
    }

    let (s, view) = app.json(request("GET", &format!("/api/v1/cameras/{cam}/view?cols=48&rows=27"))).await;
    assert_eq!(s, 200, "{view}");
    let (_, versions) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/versions"))).await;
    assert_eq!(view["map_version"], versions[0]["version"], "{versions}");
    let samples = view["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 48 * 27);
    let centre = camera.centre();
    let (mut hits, mut ground, mut standing) = (0usize, 0usize, 0usize);
    for s in samples {
        let pixel = Vector2::new(s["pixel"][0].as_f64().unwrap(), s["pixel"][1].as_f64().unwrap());
        assert!(pixel.x > -0.5 && pixel.x < record.width as f64 - 0.5 && pixel.y > -0.5 && pixel.y < record.height as f64 - 0.5, "{s}");
        if s["outcome"] != "hit" {
            assert!(s["point"].is_null() && s["range"].is_null(), "{s}");
            continue;
        }
        hits += 1;
        let p: Vec<f64> = s["point"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let point = Point3::new(p[0], p[1], p[2]);
        let back = camera.project(&point).expect("a point the camera sees is in front of it");
        assert!((back - pixel).norm() < 0.05, "{s}: projects to {back:?}");
        assert!(((point - centre).norm() - s["range"].as_f64().unwrap()).abs() < 1e-6, "{s}");
        match s["ground"].as_bool() {
            Some(true) => ground += 1,
            Some(false) => standing += 1,
            None => {}
        }
    }
    assert_eq!((view["hits"].as_u64(), view["ground_hits"].as_u64()), (Some(hits as u64), Some(ground as u64)));
    eprintln!("{cam}: {hits} of {} samples hit the map, {ground} on ground, {standing} on things standing on it", samples.len());
    assert!(hits > samples.len() / 3, "{hits} hits");
    assert!(ground > hits / 4 && standing > 0, "ground {ground}, standing {standing} of {hits}");

    // The nodes from corner to corner: the first and last samples are the image's corners; a
    // single cell's centre is the image's centre.
    let (s, nodes) = app.json(request("GET", &format!("/api/v1/cameras/{cam}/view?cols=49&rows=28&corners=true"))).await;
    assert_eq!(s, 200, "{nodes}");
    assert_eq!(nodes["corners"], true);
    let nodes = nodes["samples"].as_array().unwrap();
    assert_eq!(nodes.len(), 49 * 28);
    assert_eq!(nodes[0]["pixel"], json!([-0.5, -0.5]));
    assert_eq!(nodes[nodes.len() - 1]["pixel"], json!([record.width as f64 - 0.5, record.height as f64 - 0.5]));
    let (_, one) = app.json(request("GET", &format!("/api/v1/cameras/{cam}/view?cols=1&rows=1"))).await;
    assert_eq!(one["samples"][0]["pixel"], json!([record.width as f64 / 2.0 - 0.5, record.height as f64 / 2.0 - 0.5]));
}

on_both_backends!(a_camera_view_is_its_pixels_marched_into_the_map, views);
