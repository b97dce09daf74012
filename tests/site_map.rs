//! The site map on SQLite and PostgreSQL: a version built from a georeferenced UAV cloud and a
//! denser TLS cloud covering part of it, its LAZ compared point by point with the placed clouds
//! (converted to the site frame here, independently), its report, levels of detail, the cached
//! ray-marching surface, and a map rebuilt after a registration places a cloud.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{TestApp, json_request, request};
use nalgebra::Point3;
use serde_json::{Value, json};
use sitetwin_registration::PointCloud;
use sitetwin_registration::geodesy::{Crs, Geodetic, SiteFrame};
use sitetwin_registration::search::KdTree;

const UTM_OFFSET: [f64; 3] = [400_000.0, 4_300_000.0, 30.0];

fn to_utm(points: &[Point3<f64>]) -> Vec<Point3<f64>> {
    points.iter().map(|p| Point3::new(p.x + UTM_OFFSET[0], p.y + UTM_OFFSET[1], p.z + UTM_OFFSET[2])).collect()
}

async fn wait_build(app: &TestApp, location: &str) -> Value {
    for _ in 0..1200 {
        let (_, b) = app.json(request("GET", location)).await;
        if b["state"] == "succeeded" || b["state"] == "failed" {
            return b;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("map build {location} did not finish");
}

async fn post_build(app: &TestApp, site: &str) -> Value {
    let (s, headers, body) = app.send(request("POST", &format!("/api/v1/sites/{site}/map"))).await;
    assert_eq!(s, 202);
    let b: Value = serde_json::from_slice(&body).unwrap();
    assert!(b["id"].as_str().unwrap().starts_with("map_"));
    wait_build(app, headers["location"].to_str().unwrap()).await
}

struct Placed {
    site: String,
    uav: Vec<Point3<f64>>,
    tls: Vec<Point3<f64>>,
    split_x: f64,
}

/// UAV: every 4th point of the indoor scan; TLS: every point with x below the median; both in UTM.
async fn placed_site(app: &TestApp, name: &str) -> Option<Placed> {
    let data = common::shared_data()?.join("registration/3dmatch_indoor/target.ply");
    let (cloud, _) = sitetwin_registration::io::read_file(&data).unwrap();
    let mut xs: Vec<f64> = cloud.points.iter().map(|p| p.x).collect();
    xs.sort_by(f64::total_cmp);
    let split_x = xs[xs.len() / 2];
    let uav_local: Vec<Point3<f64>> = cloud.points.iter().step_by(4).copied().collect();
    let tls_local: Vec<Point3<f64>> = cloud.points.iter().filter(|p| p.x < split_x).copied().collect();
    let site = app.new_site(name).await;
    let (u, t) = (app.dir.path().join(format!("{name}-uav.las")), app.dir.path().join(format!("{name}-tls.las")));
    sitetwin_registration::io::write_las(&u, &PointCloud::from_points(to_utm(&uav_local)), None, false).unwrap();
    sitetwin_registration::io::write_las(&t, &PointCloud::from_points(to_utm(&tls_local)), None, false).unwrap();
    app.upload(&site, "?kind=uav&name=uav&crs=EPSG:32618", &u).await;
    app.upload(&site, "?kind=tls&name=tls&crs=EPSG:32618", &t).await;
    let (_, s) = app.json(request("GET", &format!("/api/v1/sites/{site}"))).await;
    let frame = SiteFrame::new(Geodetic { lat: s["origin"]["lat"].as_f64().unwrap(), lon: s["origin"]["lon"].as_f64().unwrap(), h: s["origin"]["h"].as_f64().unwrap() }).unwrap();
    let utm = Crs::from_epsg(32618).unwrap();
    // The files hold millimetre-quantised UTM: read them back so the comparison starts from the same values.
    let (uq, _) = sitetwin_registration::io::read_file(&u).unwrap();
    let (tq, _) = sitetwin_registration::io::read_file(&t).unwrap();
    Some(Placed {
        site,
        uav: frame.from_crs(&utm, &uq.points).unwrap(),
        tls: frame.from_crs(&utm, &tq.points).unwrap(),
        split_x: frame.from_crs(&utm, &to_utm(&[Point3::new(split_x, 0.0, 0.0)])).unwrap()[0].x,
    })
}

async fn map_versions(app: &TestApp) {
    let Some(p) = placed_site(app, "map-a").await else { return };
    let site = &p.site;
    let (s, none) = app.json(request("GET", &format!("/api/v1/sites/{site}/map"))).await;
    assert_eq!(s, 404, "{none}");
    assert!(app.state.maps.surface(&app.state.db, site).await.unwrap().is_none());
    let mut watch = app.state.changes.watch(site);

    let build = post_build(app, site).await;
    assert_eq!(build["state"], "succeeded", "{build}");
    assert_eq!(build["version"], 1);
    assert!(watch.has_changed().unwrap(), "a new version is announced");
    assert_eq!(watch.borrow_and_update().map, 1);

    let (_, versions) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/versions"))).await;
    let v1 = &versions[0];
    let sources = v1["sources"].as_array().unwrap();
    assert_eq!(sources.len(), 2);
    let kept = |kind: &str| sources.iter().find(|s| s["kind"] == kind).unwrap()["points_kept"].as_u64().unwrap() as usize;
    let (uav_kept, tls_kept) = (kept("uav"), kept("tls"));
    assert_eq!(uav_kept + tls_kept, v1["points"].as_u64().unwrap() as usize);
    // The TLS (4× denser) wins the cubes it covers: nearly all its points stay; the UAV keeps the
    // other half of the room.
    assert!(tls_kept as f64 > 0.95 * p.tls.len() as f64, "{tls_kept} of {}", p.tls.len());
    let uav_beyond = p.uav.iter().filter(|q| q.x > p.split_x + 0.5).count();
    assert!(uav_kept >= uav_beyond && uav_kept < p.uav.len() * 3 / 4, "{uav_kept} vs {uav_beyond} / {}", p.uav.len());
    let report = &v1["report"];
    eprintln!("map v1: {} points, sources {}, report {report}", v1["points"], v1["sources"]);
    assert!(report["vertical_cells"].as_u64().unwrap() > 0, "{report}");
    assert!(report["vertical_density_after"].as_f64().unwrap() > report["vertical_density_before"].as_f64().unwrap(), "{report}");

    // The LAZ: site-frame points, each one of the placed clouds' points (to quantisation), as many
    // as the version says; all points beyond the TLS's reach are the UAV's.
    let (s, headers, laz) = app.send(request("GET", &format!("/api/v1/sites/{site}/map"))).await;
    assert_eq!(s, 200);
    assert_eq!(headers["content-type"], "application/vnd.laszip");
    let file = app.dir.path().join("map.laz");
    std::fs::write(&file, &laz).unwrap();
    let (map, _) = sitetwin_registration::io::read_file(&file).unwrap();
    assert_eq!(map.points.len(), uav_kept + tls_kept);
    let all: Vec<Point3<f64>> = p.uav.iter().chain(&p.tls).copied().collect();
    let tree = KdTree::new(&all);
    for q in &map.points {
        let n = tree.nearest(q).unwrap();
        assert!(n.dist_sq.sqrt() < 0.002, "map point {q} is {} m from every placed point", n.dist_sq.sqrt());
    }
    let map_tree = KdTree::new(&map.points);
    for q in p.uav.iter().filter(|q| q.x > p.split_x + 0.5) {
        assert!(map_tree.nearest(q).unwrap().dist_sq.sqrt() < 0.002, "UAV point {q} beyond the TLS is missing");
    }

    // Levels of detail: coarse first, finer levels hold more points, records decode inside the bounds.
    let (_, lod) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/lod"))).await;
    assert_eq!(lod["version"], 1);
    assert!(lod["origin"]["lat"].is_number());
    let levels = lod["levels"].as_array().unwrap();
    assert!(levels.len() >= 2, "{lod}");
    for w in levels.windows(2) {
        assert!(w[0]["voxel_m"].as_f64() > w[1]["voxel_m"].as_f64() && w[0]["points"].as_u64() < w[1]["points"].as_u64(), "{lod}");
    }
    let (s, _, bin) = app.send(request("GET", &format!("/api/v1/sites/{site}/map/lod/0"))).await;
    assert_eq!(s, 200);
    assert_eq!(bin.len() as u64, levels[0]["points"].as_u64().unwrap() * 16);
    let (min, max) = (&lod["min"], &lod["max"]);
    for rec in bin.chunks(16) {
        for k in 0..3 {
            let v = f32::from_le_bytes(rec[4 * k..4 * k + 4].try_into().unwrap()) as f64;
            assert!(v >= min[k].as_f64().unwrap() - 1e-3 && v <= max[k].as_f64().unwrap() + 1e-3);
        }
        assert!((rec[15] as usize) < 2, "source index");
    }
    let (s, _) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/lod/99"))).await;
    assert_eq!(s, 404);

    // The surface: built once per version and cached.
    let a = app.state.maps.surface(&app.state.db, site).await.unwrap().unwrap();
    let b = app.state.maps.surface(&app.state.db, site).await.unwrap().unwrap();
    assert_eq!(a.version, 1);
    assert!(Arc::ptr_eq(&a.surface, &b.surface), "the second call is served from the cache");
    let again = post_build(app, site).await;
    assert_eq!(again["version"], 2);
    let c = app.state.maps.surface(&app.state.db, site).await.unwrap().unwrap();
    assert_eq!(c.version, 2);
    assert!(!Arc::ptr_eq(&a.surface, &c.surface), "a new version gets a new surface");
    let (s, h, _) = app.send(request("GET", &format!("/api/v1/sites/{site}/map?version=1"))).await;
    assert_eq!((s.as_u16(), h["x-map-version"].to_str().unwrap()), (200, "1"));
    let (s, _) = app.json(request("GET", &format!("/api/v1/sites/{site}/map?version=0"))).await;
    assert_eq!(s, 400);
    let (s, _) = app.json(request("GET", &format!("/api/v1/sites/{site}/map?version=7"))).await;
    assert_eq!(s, 404);

    // Deleting a placed cloud makes a version without it.
    let (_, clouds) = app.json(request("GET", &format!("/api/v1/sites/{site}/clouds"))).await;
    let tls = clouds.as_array().unwrap().iter().find(|c| c["kind"] == "tls").unwrap()["id"].as_str().unwrap().to_string();
    let (s, _) = app.json(request("DELETE", &format!("/api/v1/sites/{site}/clouds/{tls}"))).await;
    assert_eq!(s, 204);
    let mut v3 = Value::Null;
    for _ in 0..1200 {
        let (_, v) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/versions"))).await;
        if v.as_array().unwrap().len() == 3 {
            v3 = v[2].clone();
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(v3["sources"].as_array().map(Vec::len), Some(1), "version 3 has only the UAV: {v3}");
    assert_eq!(v3["points"].as_u64().unwrap() as usize, p.uav.len());

    // A site with nothing placed: the build fails with a reason, and no version appears.
    let empty = app.new_site("map-empty").await;
    let b = post_build(app, &empty).await;
    assert_eq!(b["state"], "failed");
    assert!(b["error"].as_str().unwrap().contains("placed"), "{b}");
    let (_, v) = app.json(request("GET", &format!("/api/v1/sites/{empty}/map/versions"))).await;
    assert_eq!(v, json!([]));
    let (s, _) = app.json(request("POST", "/api/v1/sites/site_nope/map")).await;
    assert_eq!(s, 404);
}
on_both_backends!(versions, map_versions);

/// A registration that places a cloud queues a map build by itself.
async fn rebuilt_after_registration(app: &TestApp) {
    let Some(p) = placed_site(app, "map-reg").await else { return };
    let (_, clouds) = app.json(request("GET", &format!("/api/v1/sites/{}/clouds", p.site))).await;
    let id = |kind: &str| clouds.as_array().unwrap().iter().find(|c| c["kind"] == kind).unwrap()["id"].as_str().unwrap().to_string();
    let body = json!({"source": id("tls"), "target": id("uav"), "prior": {"rot_deg": 5, "trans_m": 0.5}});
    let (s, job) = app.json(json_request("POST", &format!("/api/v1/sites/{}/registrations", p.site), body)).await;
    assert_eq!(s, 202, "{job}");
    for _ in 0..1200 {
        let (_, v) = app.json(request("GET", &format!("/api/v1/sites/{}/map/versions", p.site))).await;
        if let Some(v) = v.as_array().and_then(|a| a.first()) {
            let (_, j) = app.json(request("GET", &format!("/api/v1/registrations/{}", job["id"].as_str().unwrap()))).await;
            assert_eq!(j["state"], "succeeded", "{j}");
            assert_eq!(v["version"], 1);
            return;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("no map version after the registration");
}
on_both_backends!(after_registration, rebuilt_after_registration);

fn read_matrix(path: &std::path::Path) -> nalgebra::Matrix4<f64> {
    let n: Vec<f64> = std::fs::read_to_string(path).unwrap().split_whitespace().map(|x| x.parse().unwrap()).collect();
    nalgebra::Matrix4::from_fn(|r, c| n[r * 4 + c])
}

/// The synthetic site (small scale): a georeferenced UAV cloud and a TLS station whose compass and
/// GPS leave it metres and degrees off. The station's registration job is checked against the true
/// transform in the site frame, and the map it triggers against the clouds placed by the truth; the
/// report shows the TLS raising the point density on vertical surfaces.
async fn synthetic_site(app: &TestApp) {
    let dir = app.dir.path().join("synth");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_sitetwin"))
        .args(["synth", "--seed", "1", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let manifest: Value = serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    let origin = &manifest["site"]["origin"];
    let (s, site) = app.json(json_request("POST", "/api/v1/sites", json!({"name": "synthetic", "origin": origin}))).await;
    assert_eq!(s, 201, "{site}");
    let site = site["id"].as_str().unwrap().to_string();
    let uav = app.upload(&site, "?kind=uav&name=uav", &dir.join("uav_utm.laz")).await;
    let tls = app.upload(&site, "?kind=tls&name=tls0", &dir.join("tls0.laz")).await;

    let body = json!({"source": tls, "target": uav, "prior": {"rot_deg": 10, "trans_m": 5}});
    let (s, job) = app.json(json_request("POST", &format!("/api/v1/sites/{site}/registrations"), body)).await;
    assert_eq!(s, 202, "{job}");
    let rid = job["id"].as_str().unwrap();
    let mut done = Value::Null;
    for _ in 0..2400 {
        let (_, j) = app.json(request("GET", &format!("/api/v1/registrations/{rid}"))).await;
        if ["succeeded", "failed", "cancelled"].contains(&j["state"].as_str().unwrap()) {
            done = j;
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(done["result"]["frame"], "site");
    let t_site = nalgebra::Matrix4::from_fn(|r, c| done["result"]["transform"][r][c].as_f64().unwrap());

    // Truth in the site frame: F(T_gt · q) for the station's points q (F: UTM → site frame).
    let frame = SiteFrame::new(Geodetic { lat: origin["lat"].as_f64().unwrap(), lon: origin["lon"].as_f64().unwrap(), h: origin["h"].as_f64().unwrap() }).unwrap();
    let utm = Crs::from_epsg(32652).unwrap();
    let gt = read_matrix(&dir.join("gt_tls0_to_uav_utm.txt"));
    let (tls_cloud, _) = sitetwin_registration::io::read_file(&dir.join("tls0.laz")).unwrap();
    let (uav_cloud, _) = sitetwin_registration::io::read_file(&dir.join("uav_utm.laz")).unwrap();
    let tls_site = frame.from_crs(&utm, &tls_cloud.points).unwrap();
    let moved: Vec<Point3<f64>> = tls_cloud.points.iter().map(|p| Point3::from_homogeneous(gt * p.to_homogeneous()).unwrap()).collect();
    let tls_true = frame.from_crs(&utm, &moved).unwrap();
    let errors = |t: &nalgebra::Matrix4<f64>| -> Vec<f64> {
        let mut e: Vec<f64> = tls_site
            .iter()
            .zip(&tls_true)
            .step_by(997)
            .map(|(q, want)| (Point3::from_homogeneous(t * q.to_homogeneous()).unwrap() - want).norm())
            .collect();
        e.sort_by(f64::total_cmp);
        e
    };
    let (before, after) = (errors(&nalgebra::Matrix4::identity()), errors(&t_site));
    let median = |e: &[f64]| e[e.len() / 2];
    eprintln!(
        "synthetic tls0 → uav (site frame): median / worst sample error {:.3} / {:.3} m from the CRS alone, {:.3} / {:.3} m after the job",
        median(&before),
        before[before.len() - 1],
        median(&after),
        after[after.len() - 1]
    );
    // The bound is the registration library's accuracy on this pair (`sitetwin register` on the UTM
    // files lands 0.3 m off at the scan's centre at this voxel), not the server's: what is checked
    // here is that the site-frame conversion and the job hand that accuracy through unchanged.
    assert!(median(&after) < 0.4 && median(&after) * 3.0 < median(&before), "median error {:.3} m (from {:.3})", median(&after), median(&before));

    // The registration queued a map build; its points are the UAV's (by CRS) and the station's
    // (by the truth) to within the registration error and the LAS millimetre.
    let mut version = Value::Null;
    for _ in 0..2400 {
        let (_, v) = app.json(request("GET", &format!("/api/v1/sites/{site}/map/versions"))).await;
        if let Some(v) = v.as_array().and_then(|a| a.first()) {
            version = v.clone();
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(version["version"], 1, "no map after the registration");
    let report = &version["report"];
    eprintln!("synthetic map v1: {} points, sources {}, report {report}", version["points"], version["sources"]);
    assert!(report["vertical_density_after"].as_f64().unwrap() > 2.0 * report["vertical_density_before"].as_f64().unwrap(), "{report}");
    let (s, _, laz) = app.send(request("GET", &format!("/api/v1/sites/{site}/map"))).await;
    assert_eq!(s, 200);
    let file = app.dir.path().join("synthetic-map.laz");
    std::fs::write(&file, &laz).unwrap();
    let (map, _) = sitetwin_registration::io::read_file(&file).unwrap();
    assert_eq!(map.points.len() as u64, version["points"].as_u64().unwrap());
    let placed: Vec<Point3<f64>> = frame.from_crs(&utm, &uav_cloud.points).unwrap().into_iter().chain(tls_true).collect();
    let tree = KdTree::new(&placed);
    // Within the registration's error of the truly placed clouds (UAV points exactly, by CRS).
    let far = map.points.iter().step_by(101).filter(|q| tree.nearest(q).unwrap().dist_sq.sqrt() > 1.0).count();
    assert_eq!(far, 0, "map points more than 1 m from every truly placed point");
    let uav_tree = KdTree::new(&frame.from_crs(&utm, &uav_cloud.points).unwrap());
    let exact = map.points.iter().step_by(101).filter(|q| uav_tree.nearest(q).unwrap().dist_sq.sqrt() < 0.002).count();
    assert!(exact > 0, "the UAV's points are in the map as placed by their CRS");
    // The live pipeline's surface builds on this map.
    let t0 = std::time::Instant::now();
    let surface = app.state.maps.surface(&app.state.db, &site).await.unwrap().expect("a surface");
    eprintln!("synthetic map surface built in {:.2} s", t0.elapsed().as_secs_f64());
    assert_eq!(surface.version, 1);
}
on_both_backends!(synthetic, synthetic_site);
