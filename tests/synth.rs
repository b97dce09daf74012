//! The synthetic scenario generator against independent references: ray casts against the
//! analytic terrain, ground-truth transforms against the scene geometry, cameras against their
//! own correspondences, detections against the truth, and byte-for-byte determinism.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::{Matrix4, Point3, Vector2};
use serde_json::Value;
use sitetwin::synth::scene::Scene;
use sitetwin::synth::{generate, Report, Scale, SynthConfig};
use sitetwin_registration::geodesy::{Crs, SiteFrame, Geodetic};
use sitetwin_registration::io::{read_file, CrsInfo};
use sitetwin_registration::search::KdTree;
use sitetwin_tracking::camera::CamerasFile;

fn target_dir(name: &str) -> PathBuf {
    let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    base.join(name)
}

/// The default `small` scenario for seed 1, generated once for all tests.
fn small() -> &'static (PathBuf, Report) {
    static S: OnceLock<(PathBuf, Report)> = OnceLock::new();
    S.get_or_init(|| {
        let dir = target_dir("synth-small-seed1");
        let cfg = SynthConfig::for_scale(Scale::Small);
        let report = generate(&cfg, &dir, true).expect("generate small");
        (dir, report)
    })
}

fn manifest(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap()
}

fn matrix(v: &Value) -> Matrix4<f64> {
    let mut m = Matrix4::zeros();
    for i in 0..4 {
        for j in 0..4 {
            m[(i, j)] = v[i][j].as_f64().unwrap();
        }
    }
    m
}

#[test]
fn vertical_rays_land_on_the_terrain_height() {
    let scene = Scene::new();
    let mut checked = 0;
    for k in 0..400 {
        let x = -74.0 + (k as f64 * 37.3) % 148.0;
        let y = -99.0 + (k as f64 * 53.7) % 198.0;
        let Some(h) = scene.cast_static([x, y, 100.0], [0.0, 0.0, -1.0], 300.0) else { continue };
        if !h.ground {
            continue;
        }
        let z = scene.terrain.height(x, y).unwrap();
        assert!((h.point[2] - z).abs() < 2e-3, "at ({x}, {y}): ray {} vs height {z}", h.point[2]);
        checked += 1;
    }
    assert!(checked > 300);
    // The pit is 4 m below its rim; the ramp climbs in between.
    let floor = scene.terrain.height(35.0, -40.0).unwrap();
    let rim = scene.terrain.height(35.0, -20.0).unwrap();
    let ramp_mid = scene.terrain.height(60.0, -42.5).unwrap();
    assert!((rim - floor - 4.0).abs() < 0.6, "pit depth {}", rim - floor);
    assert!(ramp_mid > floor + 1.0 && ramp_mid < rim, "ramp {ramp_mid} between {floor} and {rim}");
}

#[test]
fn every_cloud_re_reads_and_its_truth_puts_it_on_the_true_map() {
    let (dir, report) = small();
    let m = manifest(dir);
    let gt: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("ground_truth.json")).unwrap()).unwrap();
    let mut clouds = Vec::new();
    let o = &gt["site"]["origin"];
    let site = SiteFrame::new(Geodetic { lat: o["lat"].as_f64().unwrap(), lon: o["lon"].as_f64().unwrap(), h: o["h"].as_f64().unwrap() }).unwrap();
    let mut total = 0;
    for f in m["files"].as_array().unwrap() {
        let name = f["name"].as_str().unwrap();
        if !(name.ends_with(".laz") || name.ends_with(".ply")) {
            continue;
        }
        let (cloud, summary) = read_file(&dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(cloud.len() as u64, f["points"].as_u64().unwrap(), "{name}");
        if name != "map.laz" && name != "uav_utm.laz" {
            total += cloud.len(); // distinct generated points (the UTM copy repeats the UAV cloud)
        }
        // Into the true site frame.
        let pts: Vec<Point3<f64>> = match &summary.crs {
            Some(CrsInfo::Wkt(w)) => site.from_crs(&Crs::from_wkt(w).unwrap(), &cloud.points).unwrap(),
            Some(other) => panic!("{name}: unexpected CRS {other:?}"),
            None => cloud.points.clone(),
        };
        let to_site = if name == "map.laz" { Matrix4::identity() } else { matrix(&gt["clouds"][name]["to_site"]) };
        clouds.push((name.to_string(), pts.iter().map(|p| to_site.transform_point(p)).collect::<Vec<_>>()));
    }
    // map.laz is the union of the true site-frame clouds thinned to 5 cm voxels: every point of a
    // cloud put into the site frame by its truth has a map point in its own voxel (≤ 8.7 cm away).
    // A heading error of a degree or a GPS offset of a metre moves wall and object points far more.
    let map = &clouds.iter().find(|c| c.0 == "map.laz").unwrap().1;
    let tree = KdTree::new(map);
    for (name, pts) in clouds.iter().filter(|c| c.0 != "map.laz") {
        let sample: Vec<_> = pts.iter().step_by(20).collect();
        let near = sample.iter().filter(|p| tree.nearest_within(p, 0.09).is_some()).count();
        let frac = near as f64 / sample.len() as f64;
        assert!(frac > 0.995, "{name}: only {frac:.4} of its points are on the true map");
        // And the wrong truth (identity) would not pass: the check can fail.
        if name.starts_with("tls") {
            let off = sample.iter().filter(|p| {
                let q = Point3::new(p.x + 1.0, p.y, p.z);
                tree.nearest_within(&q, 0.09).is_some()
            });
            assert!((off.count() as f64 / sample.len() as f64) < 0.9, "{name}: a 1 m shift still matches the map");
        }
    }
    assert!(total <= 1_500_000, "small scale has {total} points");
    assert_eq!(report.uav_points + report.tls_points.iter().sum::<usize>(), total);
}

#[test]
fn correspondences_reproject_with_the_click_noise() {
    let (dir, _) = small();
    let file = CamerasFile::parse(&std::fs::read_to_string(dir.join("cameras.json")).unwrap(), "cameras.json").unwrap();
    let (mut s2, mut n) = (0.0, 0);
    for rec in &file.cameras {
        assert!(rec.correspondences.len() >= 6, "{}", rec.id);
        assert_eq!((rec.width, rec.height), (640, 360));
        let cam = rec.camera().unwrap().unwrap();
        for c in &rec.correspondences {
            let p = cam.project(&Point3::from(c.site)).unwrap();
            s2 += (p - Vector2::from(c.pixel)).norm_squared();
            n += 1;
        }
    }
    // Two axes of σ = 1.5 px each: E|e|² = 4.5 px².
    let ms = s2 / n as f64;
    assert!(ms > 2.0 && ms < 8.0, "mean squared click error {ms:.2} px² over {n}");
}

fn truth_at(lines: &[Value], fps: f64, t: f64, id: &str) -> Option<Point3<f64>> {
    let k = (t * fps).floor() as usize;
    let find = |l: &Value| l["objects"].as_array().unwrap().iter().find(|o| o["id"] == id).map(|o| {
        let p = &o["position"];
        Point3::new(p[0].as_f64().unwrap(), p[1].as_f64().unwrap(), p[2].as_f64().unwrap())
    });
    let (a, b) = (find(lines.get(k)?)?, find(lines.get(k + 1)?)?);
    let f = t * fps - k as f64;
    Some(a + (b - a) * f)
}

#[test]
fn true_foot_points_project_onto_the_ankle_midpoints() {
    let (dir, report) = small();
    let fps = manifest(dir)["clock"]["fps"].as_f64().unwrap();
    let file = CamerasFile::parse(&std::fs::read_to_string(dir.join("cameras.json")).unwrap(), "cameras.json").unwrap();
    let truth: Vec<Value> = std::fs::read_to_string(dir.join("truth.jsonl")).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let dets = std::fs::read_to_string(dir.join("detections.jsonl")).unwrap();
    let ids = std::fs::read_to_string(dir.join("detections_truth.jsonl")).unwrap();
    let mut err = Vec::new();
    let (mut fp, mut lines) = (0, 0);
    for (d, t) in dets.lines().zip(ids.lines()) {
        let d: Value = serde_json::from_str(d).unwrap();
        let t: Value = serde_json::from_str(t).unwrap();
        lines += 1;
        assert_eq!(d["camera"], t["camera"]);
        let cam = file.cameras.iter().find(|c| c.id == d["camera"]).unwrap().camera().unwrap().unwrap();
        let t_true = t["t_true"].as_f64().unwrap();
        assert!((d["t"].as_f64().unwrap() - t_true).abs() <= 0.040 + 1e-6, "clock offset beyond 40 ms");
        for (det, id) in d["detections"].as_array().unwrap().iter().zip(t["ids"].as_array().unwrap()) {
            let Some(id) = id.as_str() else {
                fp += 1;
                continue;
            };
            let Some(k) = det["keypoints"].as_array() else { continue };
            let ank = |i: usize| (k[i][0].as_f64().unwrap(), k[i][1].as_f64().unwrap(), k[i][2].as_f64().unwrap());
            let (l, r) = (ank(15), ank(16));
            if l.2 < 0.6 || r.2 < 0.6 {
                continue;
            }
            let Some(foot) = truth_at(&truth, fps, t_true, id) else { continue };
            let p = cam.project(&foot).unwrap();
            err.push((p - Vector2::new(0.5 * (l.0 + r.0), 0.5 * (l.1 + r.1))).norm());
        }
    }
    assert!(err.len() > 200, "only {} detections with both ankles visible", err.len());
    err.sort_by(f64::total_cmp);
    let median = err[err.len() / 2];
    let p95 = err[err.len() * 95 / 100];
    // Midpoint of two keypoints with σ = 3 px per axis: σ = 2.12 px per axis, a Rayleigh distance
    // with median 2.5 px and 95th percentile 5.2 px.
    assert!(median > 1.5 && median < 3.5, "median {median:.2} px");
    assert!(p95 < 7.0, "95th percentile {p95:.2} px");
    let fp_rate = fp as f64 / lines as f64;
    assert!(fp_rate > 0.02 && fp_rate < 0.09, "false positives per camera frame {fp_rate:.3}");
    assert!((report.recall_detectable - 0.9).abs() < 0.04, "recall over detectable {}", report.recall_detectable);
}

#[test]
fn densities_look_like_the_paper() {
    let (_, r) = small();
    // UAV: horizontal ≫ vertical; TLS: dense on the wall; combined wall far denser than UAV alone.
    assert!(r.uav_density.horizontal > 2.0 * r.uav_density.vertical, "{:?}", r.uav_density);
    assert!(r.uav_density.vertical > 0.0, "{:?}", r.uav_density);
    assert!(r.combined_density.vertical > 20.0 * r.uav_density.vertical, "{:?} vs {:?}", r.combined_density, r.uav_density);
    for c in &r.cameras {
        assert!(c.foot_in_image > 0, "{} sees no worker", c.camera);
    }
    assert!(r.cameras.iter().any(|c| c.foot_visible < c.foot_in_image), "no occluded foot anywhere");
}

#[test]
fn same_seed_same_bytes_other_seed_other_bytes() {
    let mut cfg = SynthConfig::for_scale(Scale::Small);
    cfg.uav_points = 40_000;
    cfg.tls_points = 60_000;
    cfg.seconds = 4.0;
    let (a, b, c) = (target_dir("synth-det-a"), target_dir("synth-det-b"), target_dir("synth-det-c"));
    generate(&cfg, &a, true).unwrap();
    generate(&cfg, &b, true).unwrap();
    cfg.seed = 2;
    generate(&cfg, &c, true).unwrap();
    let mut names: Vec<_> = std::fs::read_dir(&a).unwrap().map(|e| e.unwrap().file_name()).collect();
    names.sort();
    assert!(names.len() >= 14, "{names:?}");
    for n in &names {
        let (x, y) = (std::fs::read(a.join(n)).unwrap(), std::fs::read(b.join(n)).unwrap());
        assert!(x == y, "{n:?} differs between two runs with the same seed");
    }
    assert_ne!(std::fs::read(a.join("uav_sfm.ply")).unwrap(), std::fs::read(c.join("uav_sfm.ply")).unwrap());
    assert_ne!(std::fs::read(a.join("detections.jsonl")).unwrap(), std::fs::read(c.join("detections.jsonl")).unwrap());
}

#[test]
fn bad_settings_are_refused() {
    let mut cfg = SynthConfig::for_scale(Scale::Small);
    cfg.cameras = 0;
    assert!(generate(&cfg, &target_dir("synth-bad"), true).is_err());
    let mut cfg = SynthConfig::for_scale(Scale::Small);
    cfg.noise.miss_rate = 1.5;
    assert!(generate(&cfg, &target_dir("synth-bad"), true).is_err());
}
