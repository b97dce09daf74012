//! The cameras API on SQLite and PostgreSQL: create with extrinsics, create by correspondences
//! (a synthetic projection through a known camera with 0.5 px of noise: the pose must come back),
//! the refusals (which store nothing and notify nobody), replacement and deletion.

mod common;

use common::{TestApp, json_request, request};
use nalgebra::Point3;
use serde_json::{Value, json};
use sitetwin::storage::cameras;
use sitetwin_tracking::calibration::pose_difference;
use sitetwin_tracking::camera::{Camera, Extrinsics, Intrinsics};

/// Noise added to every synthetic pixel, pixels (a fixed length in a varying direction).
const NOISE_PX: f64 = 0.5;

fn intrinsics() -> Intrinsics {
    serde_json::from_value(json!({"fx": 900.0, "fy": 900.0, "cx": 639.5, "cy": 359.5, "distortion": [-0.05, 0.01, 0.0, 0.0, 0.0]})).unwrap()
}

/// The true camera: 9 m up at the site's south-west corner, looking across it.
fn truth() -> Camera {
    let e = Extrinsics::look_at(&Point3::new(-8.0, -10.0, 9.0), &Point3::new(6.0, 6.0, 0.0)).unwrap();
    Camera::new(1280, 720, intrinsics(), e).unwrap()
}

/// Site points: a ground grid (z = 0) and a wall (x = 12) up to 4 m; all seen by [`truth`].
fn site_points() -> Vec<[f64; 3]> {
    let mut points = vec![];
    for x in [0.0, 4.0, 8.0, 12.0] {
        for y in [0.0, 5.0, 10.0] {
            points.push([x, y, 0.0]);
        }
    }
    for y in [2.0, 6.0, 9.0] {
        for z in [2.0, 4.0] {
            points.push([12.0, y, z]);
        }
    }
    points
}

/// `(pixel, site)` pairs through the true camera, each pixel moved by `noise` px.
fn correspondences(points: &[[f64; 3]], noise: f64) -> Vec<Value> {
    let cam = truth();
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let px = cam.project(&Point3::from(*p)).expect("the synthetic points are in view");
            assert!(cam.in_image(&px), "{p:?} projects outside the image");
            let a = i as f64 * 2.399_963; // golden angle: directions spread evenly
            json!({"pixel": [px.x + noise * a.cos(), px.y + noise * a.sin()], "site": p})
        })
        .collect()
}

fn entry(name: &str, extrinsics: Option<&Extrinsics>, corr: Vec<Value>) -> Value {
    let mut e = json!({"id": name, "width": 1280, "height": 720, "intrinsics": intrinsics(), "correspondences": corr});
    if let Some(x) = extrinsics {
        e["extrinsics"] = serde_json::to_value(x).unwrap();
    }
    e
}

async fn new_site(app: &TestApp, name: &str) -> String {
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": name}))).await;
    assert_eq!(s, 201);
    site["id"].as_str().unwrap().to_string()
}

fn generation(app: &TestApp, site: &str) -> u64 {
    app.state.changes.watch(site).borrow().cameras
}

async fn create_with_extrinsics(app: &TestApp) {
    let site = new_site(app, "yard").await;
    let cam = truth();
    let points = site_points();
    let (s, body) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry("gate", Some(&cam.extrinsics), correspondences(&points, 0.0)))).await;
    assert_eq!(s, 201, "{body}");
    let id = body["id"].as_str().unwrap().to_string();
    assert!(id.starts_with("cam_"), "{id}");
    assert_eq!((body["name"].as_str(), body["site_id"].as_str()), (Some("gate"), Some(site.as_str())));
    let report = &body["calibration"];
    assert_eq!(report["source"], "extrinsics");
    assert!(report["rmse_px"].as_f64().unwrap() < 1e-6, "{report}");
    assert_eq!(report["inliers"].as_u64(), Some(points.len() as u64));
    assert_eq!(report["residuals_px"].as_array().unwrap().len(), points.len());
    // The ground points are the 12 at z = 0 (the wall's 6 are not), and they fit exactly.
    assert_eq!(report["ground"]["points"].as_u64(), Some(12), "{report}");
    assert!(report["ground"]["rmse_m"].as_f64().unwrap() < 1e-6);
    assert_eq!(generation(app, &site), 1);

    let (s, got) = app.json(request("GET", &format!("/api/v1/cameras/{id}"))).await;
    assert_eq!((s.as_u16(), &got), (200, &body));
    let (s, list) = app.json(request("GET", &format!("/api/v1/sites/{site}/cameras"))).await;
    assert_eq!((s.as_u16(), list.as_array().unwrap().len()), (200, 1));

    // What the live pipeline reads: the calibrated model and the ground homography.
    let rows = cameras::list_for_site(&app.state.db, &site).await.unwrap();
    let row = cameras::get(&app.state.db, &id).await.unwrap().unwrap();
    assert_eq!(rows, vec![row.clone()]);
    assert_eq!(row.record.id, "gate");
    let (deg, metres) = pose_difference(&row.camera().extrinsics, &cam.extrinsics);
    assert!(deg < 1e-9 && metres < 1e-9);
    let h = row.homography().expect("a homography from 12 ground points");
    let ground_pixel = cam.project(&Point3::new(4.0, 5.0, 0.0)).unwrap();
    let on_ground = h.to_ground([ground_pixel.x, ground_pixel.y]).unwrap();
    assert!((on_ground - Point3::new(4.0, 5.0, 0.0)).norm() < 1e-6, "{on_ground}");

    let (s, _) = app.json(request("GET", "/api/v1/cameras/cam_nope")).await;
    assert_eq!(s, 404);
    let (s, _) = app.json(request("GET", "/api/v1/sites/site_nope/cameras")).await;
    assert_eq!(s, 404);
}
on_both_backends!(create_with_extrinsics_is_stored_with_its_report, create_with_extrinsics);

async fn create_by_correspondences(app: &TestApp) {
    let site = new_site(app, "yard").await;
    let points = site_points();
    let (s, body) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), entry("gate", None, correspondences(&points, NOISE_PX)))).await;
    assert_eq!(s, 201, "{body}");
    let report = &body["calibration"];
    assert_eq!(report["source"], "correspondences");
    assert!(report["solver"].is_string());
    assert_eq!(report["inliers"].as_u64(), Some(points.len() as u64), "{report}");
    // Residuals of a 6-dof fit to n points with error length 0.5 px: RMSE ≈ 0.5·√(1 − 6/2n) = 0.46.
    let rmse = report["rmse_px"].as_f64().unwrap();
    assert!((0.3..0.6).contains(&rmse), "RMSE {rmse} px for {NOISE_PX} px of noise");
    let residuals: Vec<f64> = report["residuals_px"].as_array().unwrap().iter().map(|r| r.as_f64().unwrap()).collect();
    assert_eq!(residuals.len(), points.len());
    assert!(residuals.iter().all(|r| *r < 2.0), "{residuals:?}");
    let recovered: Extrinsics = serde_json::from_value(body["extrinsics"].clone()).unwrap();
    let (deg, metres) = pose_difference(&recovered, &truth().extrinsics);
    println!("calibrated from {} points with {NOISE_PX} px noise: pose off by {deg:.4}° and {metres:.4} m, RMSE {rmse:.3} px", points.len());
    assert!(deg < 0.5 && metres < 0.1, "pose off by {deg}° and {metres} m");
    let row = cameras::get(&app.state.db, body["id"].as_str().unwrap()).await.unwrap().unwrap();
    assert_eq!(row.camera().extrinsics, recovered);
    assert!(row.record.extrinsics.is_none(), "the entry is kept as posted");
    assert_eq!(generation(app, &site), 1);
}
on_both_backends!(create_by_correspondences_recovers_the_pose, create_by_correspondences);

async fn duplicates(app: &TestApp) {
    let site = new_site(app, "yard").await;
    let other = new_site(app, "depot").await;
    let e = entry("gate", Some(&truth().extrinsics), vec![]);
    let (s, _) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), e.clone())).await;
    assert_eq!(s, 201);
    let (s, p) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/cameras"), e.clone())).await;
    assert_eq!(s, 409, "{p}");
    assert!(p["detail"].as_str().unwrap().contains("gate"));
    // Names are unique per site, not globally.
    let (s, _) = app.json(json_request("POST", &format!("/api/v1/sites/{other}/cameras"), e)).await;
    assert_eq!(s, 201);
    assert_eq!(cameras::list_for_site(&app.state.db, &site).await.unwrap().len(), 1);
    assert_eq!(generation(app, &site), 1);
}
on_both_backends!(duplicate_names_are_409, duplicates);

async fn refusals(app: &TestApp) {
    let site = new_site(app, "yard").await;
    let uri = format!("/api/v1/sites/{site}/cameras");
    let points = site_points();
    let line: Vec<[f64; 3]> = (0..6).map(|i| [2.0 * i as f64, 1.5 * i as f64, 0.0]).collect();
    // 11 of 18 site points mirrored through the camera centre: the same rays, behind the lens
    // (a wrong pairing or a flipped axis), so the true pose has only 7 in front. (The mirrored
    // ones span two planes, each with fewer than half the points: a mirrored plane alone is a
    // valid scene for another camera.)
    let c = truth().centre();
    let behind: Vec<Value> = correspondences(&points, 0.0)
        .into_iter()
        .enumerate()
        .map(|(i, mut k)| {
            if !(5..12).contains(&i) {
                let p: [f64; 3] = serde_json::from_value(k["site"].clone()).unwrap();
                k["site"] = json!([2.0 * c.x - p[0], 2.0 * c.y - p[1], 2.0 * c.z - p[2]]);
            }
            k
        })
        .collect();
    let mut rotation_not_orthonormal = entry("gate", Some(&truth().extrinsics), vec![]);
    rotation_not_orthonormal["extrinsics"]["rotation"][0][0] = json!(3.0);
    let mut unknown_field = entry("gate", None, correspondences(&points, 0.0));
    unknown_field["lens"] = json!("wide");
    let cases = [
        ("collinear", "", entry("gate", None, correspondences(&line, 0.0)), "line"),
        ("three points", "", entry("gate", None, correspondences(&points[..3], 0.0)), "at least 4"),
        ("behind the camera", "", entry("gate", None, behind), "behind the camera"),
        ("RMSE over the limit", "?max_rmse_px=0.1", entry("gate", None, correspondences(&points, NOISE_PX)), "RMSE"),
        ("bad rotation", "", rotation_not_orthonormal, "gate"),
        ("unknown field", "", unknown_field, "lens"),
        ("blank name", "", entry("  ", Some(&truth().extrinsics), vec![]), "name"),
    ];
    for (what, query, body, needle) in cases {
        let (s, p) = app.json(json_request("POST", &format!("{uri}{query}"), body)).await;
        assert_eq!(s, 422, "{what}: {p}");
        let detail = p["detail"].as_str().unwrap();
        assert!(detail.contains(needle), "{what}: `{detail}` should mention `{needle}`");
    }
    let (s, _) = app.json(json_request("POST", &format!("{uri}?max_rmse_px=-1"), entry("gate", None, correspondences(&points, 0.0)))).await;
    assert_eq!(s, 400);
    let (s, _) = app.json(json_request("POST", &format!("{uri}?max_rmse=1"), entry("gate", None, correspondences(&points, 0.0)))).await;
    assert_eq!(s, 400);
    let (s, _) = app.json(json_request("POST", "/api/v1/sites/site_nope/cameras", entry("gate", Some(&truth().extrinsics), vec![]))).await;
    assert_eq!(s, 404);
    assert!(cameras::list_for_site(&app.state.db, &site).await.unwrap().is_empty(), "a refusal stores nothing");
    assert_eq!(generation(app, &site), 0, "a refusal notifies nobody");
}
on_both_backends!(refused_inputs_are_422_and_store_nothing, refusals);

async fn replace_and_delete(app: &TestApp) {
    let site = new_site(app, "yard").await;
    let uri = format!("/api/v1/sites/{site}/cameras");
    let (_, a) = app.json(json_request("POST", &uri, entry("a", Some(&truth().extrinsics), vec![]))).await;
    let (_, b) = app.json(json_request("POST", &uri, entry("b", Some(&truth().extrinsics), vec![]))).await;
    let (a_id, b_id) = (a["id"].as_str().unwrap(), b["id"].as_str().unwrap());
    assert_eq!(generation(app, &site), 2);
    assert_eq!(a["calibration"]["rmse_px"], Value::Null, "no correspondences, nothing to report");

    // Replace a by an entry without extrinsics under a new name: recalibrated, same id.
    let (s, put) = app.json(json_request("PUT", &format!("/api/v1/cameras/{a_id}"), entry("a2", None, correspondences(&site_points(), NOISE_PX)))).await;
    assert_eq!(s, 200, "{put}");
    assert_eq!((put["id"].as_str(), put["name"].as_str(), put["created_at"].as_str()), (Some(a_id), Some("a2"), a["created_at"].as_str()));
    assert_eq!(put["calibration"]["source"], "correspondences");
    assert_eq!(generation(app, &site), 3);
    let (_, got) = app.json(request("GET", &format!("/api/v1/cameras/{a_id}"))).await;
    assert_eq!(got, put);

    let (s, _) = app.json(json_request("PUT", &format!("/api/v1/cameras/{a_id}"), entry("b", Some(&truth().extrinsics), vec![]))).await;
    assert_eq!(s, 409);
    let (s, _) = app.json(json_request("PUT", &format!("/api/v1/cameras/{a_id}"), entry("a3", None, correspondences(&site_points()[..3], 0.0)))).await;
    assert_eq!(s, 422);
    let (_, still) = app.json(request("GET", &format!("/api/v1/cameras/{a_id}"))).await;
    assert_eq!(still, put, "a refused replacement leaves the camera as it was");
    let (s, _) = app.json(json_request("PUT", "/api/v1/cameras/cam_nope", entry("x", Some(&truth().extrinsics), vec![]))).await;
    assert_eq!(s, 404);
    assert_eq!(generation(app, &site), 3);

    let (s, _) = app.json(request("DELETE", &format!("/api/v1/cameras/{a_id}"))).await;
    assert_eq!(s, 204);
    assert_eq!(generation(app, &site), 4);
    let (s, _) = app.json(request("GET", &format!("/api/v1/cameras/{a_id}"))).await;
    assert_eq!(s, 404);
    let (s, _) = app.json(request("DELETE", &format!("/api/v1/cameras/{a_id}"))).await;
    assert_eq!(s, 404);
    let names: Vec<String> = cameras::list_for_site(&app.state.db, &site).await.unwrap().into_iter().map(|c| c.name).collect();
    assert_eq!(names, ["b"]);

    // Deleting the site takes its cameras with it.
    let (s, _) = app.json(request("DELETE", &format!("/api/v1/sites/{site}"))).await;
    assert_eq!(s, 204);
    assert!(cameras::get(&app.state.db, b_id).await.unwrap().is_none());
    assert_eq!(generation(app, &site), 5);
}
on_both_backends!(put_replaces_and_delete_removes, replace_and_delete);
