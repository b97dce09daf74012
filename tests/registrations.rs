//! Registration jobs over HTTP and websockets, on SQLite and PostgreSQL: a job run to completion and
//! checked against the pair's ground truth, its progress seen on the websocket, a running job
//! cancelled (its worker process really gone), restart recovery, and the refusals.

mod common;

use std::path::PathBuf;
use std::time::Duration;

use common::ws::serve;
use common::{TestApp, json_request, request};
use futures_util::StreamExt;
use nalgebra::{Matrix4, Point3};
use serde_json::{Value, json};
use sitetwin::storage::registrations::{self as store, JobState};
use tokio_tungstenite::tungstenite::Message;

fn pair(name: &str) -> Option<PathBuf> {
    Some(common::shared_data()?.join("registration").join(name))
}

async fn job(app: &TestApp, rid: &str) -> Value {
    let (s, v) = app.json(request("GET", &format!("/api/v1/registrations/{rid}"))).await;
    assert_eq!(s, 200, "{v}");
    v
}

async fn wait_until(app: &TestApp, rid: &str, what: &str, done: impl Fn(&Value) -> bool) -> Value {
    for _ in 0..1200 {
        let v = job(app, rid).await;
        if done(&v) {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("job {rid} never became {what}: {}", job(app, rid).await);
}

fn matrix(v: &Value) -> Matrix4<f64> {
    Matrix4::from_fn(|r, c| v[r][c].as_f64().unwrap())
}

/// Rotation angle of GT⁻¹·T (degrees) and the distance between where T and GT put `centroid`.
fn pose_error(t: &Matrix4<f64>, gt: &Matrix4<f64>, centroid: &Point3<f64>) -> (f64, f64) {
    let d = gt.try_inverse().unwrap() * t;
    let cos = ((d[(0, 0)] + d[(1, 1)] + d[(2, 2)] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let c = centroid.to_homogeneous();
    ((cos.acos()).to_degrees(), ((t * c) - (gt * c)).xyz().norm())
}

/// The known transform source → target of the moved copy: 10° yaw, 2° tilt, 0.4 / −0.3 / 0.2 m.
fn known_transform() -> Matrix4<f64> {
    let r = nalgebra::Rotation3::from_euler_angles(2f64.to_radians(), 0.0, 10f64.to_radians());
    nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(0.4, -0.3, 0.2), r.into()).to_homogeneous()
}

/// Writes `T⁻¹ · cloud` as LAS, so `T` maps the copy onto the original; returns the copy's centroid.
fn moved_copy(original: &std::path::Path, t: &Matrix4<f64>, out: &std::path::Path) -> Point3<f64> {
    let (mut cloud, _) = sitetwin_registration::io::read_file(original).unwrap();
    let inv = t.try_inverse().unwrap();
    for p in &mut cloud.points {
        *p = Point3::from_homogeneous(inv * p.to_homogeneous()).unwrap();
    }
    sitetwin_registration::io::write_las(out, &cloud, None, false).unwrap();
    let n = cloud.points.len() as f64;
    Point3::from(cloud.points.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / n)
}

/// Processes whose command line mentions `needle` (the worker's spec path holds the job id).
fn processes_mentioning(needle: &str) -> usize {
    let Ok(dir) = std::fs::read_dir("/proc") else { return 0 };
    dir.filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
        .filter(|c| String::from_utf8_lossy(c).contains(needle))
        .count()
}

/// A slow job holds the only worker; a second job is watched on the websocket from `queued`; the
/// slow one is cancelled (its process disappears); the second then runs to a result within the
/// ground truth's tolerance, its progress seen live; restarts re-run or fail interrupted jobs.
async fn job_lifecycle(app: &TestApp) {
    let (Some(kitti), Some(indoor)) = (pair("kitti_velodyne"), pair("3dmatch_indoor")) else { return };
    let site = app.new_site("reg-life").await;
    let k_src = app.upload(&site, "?kind=tls&name=k-src", &kitti.join("source.ply")).await;
    let k_tgt = app.upload(&site, "?kind=tls&name=k-tgt", &kitti.join("target.ply")).await;
    let gt = known_transform();
    let copy = app.dir.path().join("moved.las");
    let c = moved_copy(&indoor.join("target.ply"), &gt, &copy);
    let i_src = app.upload(&site, "?kind=tls&name=i-src", &copy).await;
    let i_tgt = app.upload(&site, "?kind=uav&name=i-tgt", &indoor.join("target.ply")).await;

    // 1. The slow job (a fine voxel on the street scans) takes the only worker.
    let uri = format!("/api/v1/sites/{site}/registrations");
    let (s, headers, body) = app.send(json_request("POST", &uri, json!({"source": k_src, "target": k_tgt, "voxel": 0.08}))).await;
    assert_eq!(s, 202);
    let slow: Value = serde_json::from_slice(&body).unwrap();
    let slow_id = slow["id"].as_str().unwrap().to_string();
    assert!(slow_id.starts_with("reg_"));
    assert_eq!(headers["location"], format!("/api/v1/registrations/{slow_id}").as_str());
    assert_eq!(slow["state"], "queued");
    wait_until(app, &slow_id, "running with a live worker", |v| v["state"] == "running" && v["stage"].is_string()).await;
    assert_eq!(processes_mentioning(&slow_id), 1, "one worker process for the running job");

    // 2. The watched job queues behind it.
    let (s, watched) = app.json(json_request("POST", &uri, json!({"source": i_src, "target": i_tgt, "voxel": "auto", "thresholds": [0.05, 0.1]}))).await;
    assert_eq!(s, 202, "{watched}");
    let rid = watched["id"].as_str().unwrap().to_string();
    let addr = serve(app).await;
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/v1/registrations/{rid}/events")).await.unwrap();
    let first: Value = match ws.next().await.unwrap().unwrap() {
        Message::Text(t) => serde_json::from_str(t.as_str()).unwrap(),
        other => panic!("expected the state first, got {other:?}"),
    };
    assert_eq!(first["type"], "state");
    assert_eq!(first["registration"]["state"], "queued");

    // 3. Cancel the slow job: the answer says cancelled and the worker process goes away.
    let (s, cancelled) = app.json(request("DELETE", &format!("/api/v1/registrations/{slow_id}"))).await;
    assert_eq!(s, 200, "{cancelled}");
    assert_eq!(cancelled["state"], "cancelled");
    let mut gone = false;
    for _ in 0..200 {
        if processes_mentioning(&slow_id) == 0 {
            gone = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(gone, "the cancelled job's worker process is still alive");
    let (s, again) = app.json(request("DELETE", &format!("/api/v1/registrations/{slow_id}"))).await;
    assert_eq!(s, 409, "{again}");

    // 4. The watched job runs: progress events, then the final state, then close.
    let mut progress = Vec::new();
    let mut last = None;
    let mut closed = false;
    while let Some(msg) = tokio::time::timeout(Duration::from_secs(120), ws.next()).await.expect("events stalled") {
        match msg.unwrap() {
            Message::Text(t) => {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                match v["type"].as_str() {
                    Some("progress") => {
                        assert!(last.is_none(), "progress after the final state");
                        progress.push((v["stage"].as_str().unwrap().to_string(), v["progress"].as_f64().unwrap()));
                    }
                    Some("state") => last = Some(v["registration"].clone()),
                    other => panic!("unknown event {other:?}"),
                }
            }
            Message::Close(_) => {
                closed = true;
                break;
            }
            _ => {}
        }
    }
    assert!(closed, "the websocket ends with a close frame");
    assert!(progress.len() >= 3, "progress events: {progress:?}");
    assert!(progress.iter().all(|(_, f)| (0.0..=1.0).contains(f)));
    assert!(progress.iter().any(|(s, _)| s == "icp"), "{progress:?}");
    let last = last.expect("a final state");
    assert_eq!(last["state"], "succeeded", "{last}");
    let done = job(app, &rid).await;
    assert_eq!(done["state"], "succeeded");
    assert_eq!(done["attempts"], 1);
    assert!(done["seconds"].as_f64().unwrap() > 0.0);
    let result = &done["result"];
    assert_eq!(result["converged"], true);
    assert_eq!(result["frame"], "file");
    assert!(result["fitness"]["0.05"].as_f64().unwrap() > 0.95, "the copy lies on its original: {result}");
    assert!(result["stages"].as_array().unwrap().iter().any(|s| s["name"] == "ransac"));
    let (rot, trans) = pose_error(&matrix(&result["transform"]), &gt, &c);
    assert!(rot < 0.5 && trans < 0.1, "pose error {rot:.3}° / {trans:.3} m");
    // The target is in no site frame, so the source is not placed.
    assert!(result["placement"].is_null());
    let (_, list) = app.json(request("GET", &uri)).await;
    let states: Vec<&str> = list.as_array().unwrap().iter().map(|j| j["state"].as_str().unwrap()).collect();
    assert_eq!(states, ["cancelled", "succeeded"]);
    let k = job(app, &slow_id).await;
    assert!(k["result"].is_null(), "a cancelled job stores no result");

    // 5. A restart while the row says running: started again from scratch (attempt 2).
    store::force_state(&app.state.db, &rid, JobState::Running, 1).await.unwrap();
    let restarted = sitetwin::app::build_state((*app.state.config).clone()).await.unwrap();
    let mut row = None;
    for _ in 0..1200 {
        let r = store::get(&restarted.db, &rid).await.unwrap().unwrap();
        if r.state.is_terminal() {
            row = Some(r);
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let row = row.expect("the interrupted job finished after the restart");
    assert_eq!(row.state, JobState::Succeeded, "{row:?}");
    assert_eq!(row.attempts, 2);
    restarted.db.close().await;

    // 6. Interrupted on its last allowed attempt: failed with a reason, never left running.
    store::force_state(&app.state.db, &rid, JobState::Running, 2).await.unwrap();
    let restarted = sitetwin::app::build_state((*app.state.config).clone()).await.unwrap();
    let r = store::get(&restarted.db, &rid).await.unwrap().unwrap();
    assert_eq!(r.state, JobState::Failed);
    assert!(r.error.as_deref().unwrap().contains("interrupted"), "{r:?}");
    restarted.db.close().await;
}
on_both_backends!(lifecycle, job_lifecycle);

async fn expect(app: &TestApp, uri: &str, body: Value, status: u16, needle: &str) {
    let (s, v) = app.json(json_request("POST", uri, body.clone())).await;
    assert_eq!(s.as_u16(), status, "{body} → {v}");
    let detail = v["detail"].as_str().unwrap();
    assert!(detail.contains(needle), "{body}: `{detail}` lacks `{needle}`");
}

/// Everything wrong with a request is a 4xx problem with a detail, and nothing is stored.
async fn refusals(app: &TestApp) {
    let Some(indoor) = pair("3dmatch_indoor") else { return };
    let site = app.new_site("reg-bad").await;
    let other = app.new_site("reg-other").await;
    let a = app.upload(&site, "?name=a", &indoor.join("source.ply")).await;
    let b = app.upload(&site, "?name=b", &indoor.join("target.ply")).await;
    let far = app.upload(&other, "?name=far", &indoor.join("target.ply")).await;
    let geo = app.upload(&site, "?name=geo&crs=EPSG:32618", &indoor.join("target.ply")).await;
    let uri = format!("/api/v1/sites/{site}/registrations");

    expect(app, "/api/v1/sites/site_nope/registrations", json!({"source": a, "target": b}), 404, "site").await;
    expect(app, &uri, json!({"source": a, "target": a}), 422, "itself").await;
    expect(app, &uri, json!({"source": a}), 422, "target").await;
    expect(app, &uri, json!({"source": "cld_nope", "target": b}), 404, "cld_nope").await;
    expect(app, &uri, json!({"source": a, "target": far}), 422, "another site").await;
    expect(app, &uri, json!({"source": a, "target": b, "voxel": -1}), 422, "voxel").await;
    expect(app, &uri, json!({"source": a, "target": b, "voxel": 1e9}), 422, "voxel").await;
    expect(app, &uri, json!({"source": a, "target": b, "voxel": "fine"}), 422, "voxel").await;
    expect(app, &uri, json!({"source": a, "target": b, "prior": {"rot_deg": 400}}), 422, "rot_deg").await;
    expect(app, &uri, json!({"source": a, "target": b, "prior": {"trans_m": -2}}), 422, "trans_m").await;
    let shear = json!([[1, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]);
    expect(app, &uri, json!({"source": a, "target": b, "init": shear}), 422, "rotation").await;
    let projective = json!([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]);
    expect(app, &uri, json!({"source": a, "target": b, "init": projective}), 422, "last row").await;
    expect(app, &uri, json!({"source": a, "target": b, "thresholds": []}), 422, "thresholds").await;
    expect(app, &uri, json!({"source": a, "target": b, "thresholds": [0.1, -1]}), 422, "thresholds").await;
    expect(app, &uri, json!({"source": a, "target": b, "colour": "red"}), 422, "colour").await;
    expect(app, &uri, json!({"source": a, "target": b, "kind": "magic"}), 422, "kind").await;
    expect(app, &uri, json!({"source": a, "kind": "georef"}), 422, "cameras_csv").await;
    expect(app, &uri, json!({"source": a, "kind": "georef", "cameras_csv": "x,y,z,lat,lon,h\n1,2,3,95,5,6\n"}), 422, "line").await;
    expect(app, &uri, json!({"source": geo, "kind": "georef", "cameras_csv": "x,y,z,lat,lon,h\n"}), 422, "georeferenced").await;
    expect(app, &uri, json!({"source": a, "target": b, "kind": "georef", "cameras_csv": "x"}), 422, "target").await;
    let truncated = axum::http::Request::builder()
        .method("POST")
        .uri(&uri)
        .header("content-type", "application/json")
        .body(axum::body::Body::from("{\"source\": "))
        .unwrap();
    let (s, v) = app.json(truncated).await;
    assert_eq!(s, 400, "{v}");
    let csv = "x,y,z,lat,lon,h\n0,0,0,38.88,-76.56,10\n1,0,0,38.8801,-76.56,10\n0,1,0,38.88,-76.5601,10\n";
    // A georef job needs the site frame: this site got its origin from the georeferenced upload,
    // the other one has none.
    let c = app.upload(&other, "?name=sfm", &indoor.join("source.ply")).await;
    expect(app, &format!("/api/v1/sites/{other}/registrations"), json!({"source": c, "kind": "georef", "cameras_csv": csv}), 409, "origin").await;
    let (_, list) = app.json(request("GET", &uri)).await;
    assert_eq!(list, json!([]), "refused requests store nothing");

    let (s, _) = app.json(request("GET", "/api/v1/registrations/reg_nope")).await;
    assert_eq!(s, 404);
    let (s, _) = app.json(request("DELETE", "/api/v1/registrations/reg_nope")).await;
    assert_eq!(s, 404);
    let (s, _) = app.json(request("GET", "/api/v1/registrations/reg_nope/events")).await;
    assert_eq!(s, 400, "a plain GET of the websocket is refused");
}
on_both_backends!(bad_requests, refusals);

/// Shifts a local cloud into UTM 18N coordinates (as a georeferenced survey would deliver it).
const UTM_OFFSET: [f64; 3] = [400_000.0, 4_300_000.0, 30.0];

fn write_shifted(points: &[Point3<f64>], out: &std::path::Path) {
    let shifted: Vec<Point3<f64>> = points.iter().map(|p| Point3::new(p.x + UTM_OFFSET[0], p.y + UTM_OFFSET[1], p.z + UTM_OFFSET[2])).collect();
    sitetwin_registration::io::write_las(out, &sitetwin_registration::PointCloud::from_points(shifted), None, false).unwrap();
}

async fn wait_finished(app: &TestApp, rid: &str) -> Value {
    wait_until(app, rid, "finished", |v| ["succeeded", "failed", "cancelled"].contains(&v["state"].as_str().unwrap())).await
}

/// Two georeferenced clouds are aligned in the site frame: the job's transform maps site-frame
/// source onto site-frame target (checked through the CRS conversion, independently of the job), and
/// the source is placed by it; a georef job places an SfM cloud by the camera-GPS similarity.
async fn site_frame_jobs(app: &TestApp) {
    let Some(indoor) = pair("3dmatch_indoor") else { return };
    let site = app.new_site("reg-geo").await;
    let (original, _) = sitetwin_registration::io::read_file(&indoor.join("target.ply")).unwrap();
    let gt = known_transform();
    let moved: Vec<Point3<f64>> = original.points.iter().map(|p| Point3::from_homogeneous(gt.try_inverse().unwrap() * p.to_homogeneous()).unwrap()).collect();
    let (t_path, s_path) = (app.dir.path().join("t_utm.las"), app.dir.path().join("s_utm.las"));
    write_shifted(&original.points, &t_path);
    write_shifted(&moved, &s_path);
    let target = app.upload(&site, "?kind=uav&name=uav&crs=EPSG:32618", &t_path).await;
    let source = app.upload(&site, "?kind=tls&name=tls&crs=EPSG:32618", &s_path).await;
    let (_, s) = app.json(request("GET", &format!("/api/v1/sites/{site}"))).await;
    let o = &s["origin"];
    let frame = sitetwin_registration::geodesy::SiteFrame::new(sitetwin_registration::geodesy::Geodetic {
        lat: o["lat"].as_f64().unwrap(),
        lon: o["lon"].as_f64().unwrap(),
        h: o["h"].as_f64().unwrap(),
    })
    .unwrap();
    let utm = sitetwin_registration::geodesy::Crs::from_epsg(32618).unwrap();

    let uri = format!("/api/v1/sites/{site}/registrations");
    let (st, v) = app.json(json_request("POST", &uri, json!({"source": source, "target": target, "prior": {"rot_deg": 20, "trans_m": 2}}))).await;
    assert_eq!(st, 202, "{v}");
    let rid = v["id"].as_str().unwrap().to_string();
    let done = wait_finished(app, &rid).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(done["result"]["frame"], "site");
    let t_site = matrix(&done["result"]["transform"]);
    // Where the truth sends sample source points, converted to the site frame independently.
    let samples: Vec<Point3<f64>> = moved.iter().step_by(moved.len() / 7).copied().collect();
    let to_utm = |p: &Point3<f64>| Point3::new(p.x + UTM_OFFSET[0], p.y + UTM_OFFSET[1], p.z + UTM_OFFSET[2]);
    let src_site = frame.from_crs(&utm, &samples.iter().map(to_utm).collect::<Vec<_>>()).unwrap();
    let truth: Vec<Point3<f64>> = samples.iter().map(|p| to_utm(&Point3::from_homogeneous(gt * p.to_homogeneous()).unwrap())).collect();
    let dst_site = frame.from_crs(&utm, &truth).unwrap();
    for (s, d) in src_site.iter().zip(&dst_site) {
        let got = Point3::from_homogeneous(t_site * s.to_homogeneous()).unwrap();
        assert!((got - d).norm() < 0.05, "site-frame transform puts {s} at {got}, truth {d}");
    }
    let (_, src_cloud) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds/{source}"))).await;
    assert_eq!(src_cloud["placement"]["via"], "registration");
    assert_eq!(src_cloud["placement"]["job_id"], rid.as_str());
    assert_eq!(src_cloud["placement"]["by_crs"], true);
    assert_eq!(matrix(&src_cloud["placement"]["transform"]), t_site, "composed with the target's identity placement");
    let (_, tgt_cloud) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds/{target}"))).await;
    assert_eq!(tgt_cloud["placement"]["via"], "crs");

    // A scan in its scanner's own coordinates (no CRS) onto the georeferenced cloud, started from an
    // approximate placement (2° and half a metre off): the job maps scanner coordinates into the
    // site frame, and the scan is placed by that alone.
    let target_site = frame.from_crs(&utm, &original.points.iter().map(to_utm).collect::<Vec<_>>()).unwrap();
    let scanner = nalgebra::Isometry3::new(nalgebra::Vector3::new(120.0, -35.0, 2.0), nalgebra::Vector3::z() * 40f64.to_radians());
    let scan: Vec<Point3<f64>> = target_site.iter().map(|p| scanner * p).collect();
    let scan_path = app.dir.path().join("scan_local.las");
    sitetwin_registration::io::write_las(&scan_path, &sitetwin_registration::PointCloud::from_points(scan), None, false).unwrap();
    let scan_id = app.upload(&site, "?kind=tls&name=scan_local", &scan_path).await;
    let nudge = nalgebra::Isometry3::new(nalgebra::Vector3::new(0.4, -0.3, 0.1), nalgebra::Vector3::z() * 2f64.to_radians());
    let init = (nudge * scanner.inverse()).to_homogeneous();
    let init_rows: Vec<Vec<f64>> = (0..4).map(|r| (0..4).map(|c| init[(r, c)]).collect()).collect();
    let body = json!({"source": scan_id, "target": target, "init": init_rows, "prior": {"rot_deg": 10, "trans_m": 3}});
    let (st, v) = app.json(json_request("POST", &uri, body)).await;
    assert_eq!(st, 202, "a plain scan onto a georeferenced cloud is accepted: {v}");
    let done = wait_finished(app, v["id"].as_str().unwrap()).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(done["result"]["frame"], "file-to-site");
    let (_, placed) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds/{scan_id}"))).await;
    assert_eq!(placed["placement"]["via"], "registration");
    assert_eq!(placed["placement"]["by_crs"], false, "scanner coordinates go into the site frame by the transform alone");
    let placement = matrix(&placed["placement"]["transform"]);
    for q in target_site.iter().step_by(target_site.len() / 7) {
        let got = Point3::from_homogeneous(placement * (scanner * q).to_homogeneous()).unwrap();
        assert!((got - q).norm() < 0.05, "scanner point placed at {got}, truth {q}");
    }

    // A georef job: cameras of an SfM reconstruction (scale 0.5, 30° yaw, offset) with their GPS.
    let sim = nalgebra::Similarity3::new(nalgebra::Vector3::new(3.0, -2.0, 1.0), nalgebra::Vector3::z() * 30f64.to_radians(), 2.0);
    let cams_site: Vec<Point3<f64>> = (0..6).map(|i| Point3::new(-20.0 + 8.0 * i as f64, 5.0 * (i % 3) as f64, 40.0 + i as f64)).collect();
    let mut csv = String::from("name,x,y,z,lat,lon,h\n");
    for (i, c) in cams_site.iter().enumerate() {
        // GPS of a site-frame point: through UTM (site ≈ ENU around the origin) is not exact, so the
        // camera's geodetic position is found by inverting `from_geodetic` with Newton steps.
        let g = geodetic_of(&frame, c);
        let sfm = sim.inverse_transform_point(c);
        csv += &format!("img{i},{},{},{},{:.10},{:.10},{:.4}\n", sfm.x, sfm.y, sfm.z, g.lat, g.lon, g.h);
    }
    let sfm_cloud = app.dir.path().join("sfm.las");
    let sfm_points: Vec<Point3<f64>> = original.points.iter().map(|p| sim.inverse_transform_point(p)).collect();
    sitetwin_registration::io::write_las(&sfm_cloud, &sitetwin_registration::PointCloud::from_points(sfm_points), None, false).unwrap();
    let sfm_id = app.upload(&site, "?kind=uav&name=sfm", &sfm_cloud).await;
    let (st, v) = app.json(json_request("POST", &uri, json!({"kind": "georef", "source": sfm_id, "cameras_csv": csv}))).await;
    assert_eq!(st, 202, "{v}");
    let done = wait_finished(app, v["id"].as_str().unwrap()).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let m = matrix(&done["result"]["transform"]);
    assert!((done["result"]["scale"].as_f64().unwrap() - 2.0).abs() < 1e-3, "{done}");
    for c in &cams_site {
        let got = Point3::from_homogeneous(m * sim.inverse_transform_point(c).to_homogeneous()).unwrap();
        assert!((got - c).norm() < 0.01, "camera {c} placed at {got}");
    }
    let (_, placed) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds/{sfm_id}"))).await;
    assert_eq!(placed["placement"]["via"], "georef");
    assert_eq!(placed["placement"]["by_crs"], false);
}
on_both_backends!(site_frame, site_frame_jobs);

/// The WGS84 position whose site-frame coordinates are `p` (Newton on `from_geodetic`).
fn geodetic_of(frame: &sitetwin_registration::geodesy::SiteFrame, p: &Point3<f64>) -> sitetwin_registration::geodesy::Geodetic {
    let mut g = frame.origin;
    for _ in 0..10 {
        let q = frame.from_geodetic(&g);
        let (dx, dy, dz) = (p.x - q.x, p.y - q.y, p.z - q.z);
        let lat_m = 111_320.0;
        let lon_m = 111_320.0 * g.lat.to_radians().cos();
        g.lat += dy / lat_m;
        g.lon += dx / lon_m;
        g.h += dz;
    }
    g
}

/// Without a worker executable the job runs in-process: same result; a cancel is reported and the
/// result discarded.
async fn in_process_jobs(backend: common::Backend) {
    let Some(app) = TestApp::start_with(backend, |c| {
        c.no_auth = true;
        c.worker_exe = None;
    })
    .await
    else {
        return;
    };
    if let Some(indoor) = pair("3dmatch_indoor") {
        let site = app.new_site("reg-inproc").await;
        let gt = known_transform();
        let copy = app.dir.path().join("moved.las");
        let c = moved_copy(&indoor.join("target.ply"), &gt, &copy);
        let src = app.upload(&site, "?name=src", &copy).await;
        let tgt = app.upload(&site, "?name=tgt", &indoor.join("target.ply")).await;
        let uri = format!("/api/v1/sites/{site}/registrations");
        let (_, v) = app.json(json_request("POST", &uri, json!({"source": src, "target": tgt}))).await;
        let done = wait_finished(&app, v["id"].as_str().unwrap()).await;
        assert_eq!(done["state"], "succeeded", "{done}");
        let (rot, trans) = pose_error(&matrix(&done["result"]["transform"]), &gt, &c);
        assert!(rot < 0.5 && trans < 0.1, "pose error {rot:.3}° / {trans:.3} m");
        let (_, v) = app.json(json_request("POST", &uri, json!({"source": src, "target": tgt}))).await;
        let rid = v["id"].as_str().unwrap().to_string();
        let (s, cancelled) = app.json(request("DELETE", &format!("/api/v1/registrations/{rid}"))).await;
        assert_eq!(s, 200);
        assert!(cancelled["error"].as_str().unwrap().contains("discarded"), "{cancelled}");
        tokio::time::sleep(Duration::from_secs(3)).await;
        let after = job(&app, &rid).await;
        assert_eq!(after["state"], "cancelled");
        assert!(after["result"].is_null(), "{after}");
    }
    app.finish().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn in_process_sqlite() {
    in_process_jobs(common::Backend::Sqlite).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn in_process_postgres() {
    in_process_jobs(common::Backend::Postgres).await;
}
