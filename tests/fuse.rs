//! The pixels-to-map pipeline as a user runs it on the synthetic site: `calibrate` the cameras from
//! their noisy clicks (not the true extrinsics), `fuse` their detections into the map, score with
//! `eval-3d` against the truth; ray marching against the homography baseline; no person on top of a
//! machine or a wall; cameras without extrinsics calibrated on the way; bad input refused with exit 2.
//!
//! The bounds are regression floors at the figures measured when this was written (seed 2: see the
//! issue notes), not the targets, which the pipeline does not reach yet.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use serde_json::Value;
use sitetwin::synth::{generate, Scale, SynthConfig};
use sitetwin_registration::io::read_file;
use sitetwin_tracking::io::objects;
use sitetwin_tracking::surface::{SurfaceConfig, SurfaceMap};

fn sitetwin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sitetwin"))
}

fn dir(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name)
}

/// Small scenario, seed 2, calibrated once.
fn scenario() -> &'static PathBuf {
    static S: OnceLock<PathBuf> = OnceLock::new();
    S.get_or_init(|| {
        let d = dir("fuse-small-seed2");
        let mut cfg = SynthConfig::for_scale(Scale::Small);
        cfg.seed = 2;
        generate(&cfg, &d, true).expect("generate");
        let out = sitetwin().args(["calibrate", "--cameras"]).arg(d.join("cameras.json")).arg("--out").arg(d.join("calibrated.json")).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        d
    })
}

fn fuse(d: &Path, method: &str) -> PathBuf {
    let out_path = d.join(format!("objects-{method}.jsonl"));
    let out = sitetwin()
        .args(["fuse", "--method", method, "--cameras"])
        .arg(d.join("calibrated.json"))
        .arg("--map")
        .arg(d.join("map.laz"))
        .arg("--detections")
        .arg(d.join("detections.jsonl"))
        .arg("--out")
        .arg(&out_path)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    out_path
}

fn eval(d: &Path, objects: &Path) -> Value {
    let out = sitetwin().args(["eval-3d", "--json", "--class", "person", "--truth"]).arg(d.join("truth.jsonl")).arg("--objects").arg(objects).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn ray_marching_tracks_the_workers_and_beats_the_homography() {
    let d = scenario();
    let ray = eval(d, &fuse(d, "raymarch"));
    let hom = eval(d, &fuse(d, "homography"));
    let (ate, idf1, mota) = (ray["ate"]["mean"].as_f64().unwrap(), ray["identity"]["idf1"].as_f64().unwrap(), ray["identity"]["mota"].as_f64().unwrap());
    let ate_h = hom["ate"]["mean"].as_f64().unwrap();
    eprintln!("raymarch: ATE {ate:.3} m, IDF1 {idf1:.3}, MOTA {mota:.3}; homography: ATE {ate_h:.3} m, IDF1 {:.3}", hom["identity"]["idf1"]);
    assert!(ate < 0.4, "ATE {ate}");
    assert!(idf1 > 0.6, "IDF1 {idf1}");
    assert!(mota > 0.35, "MOTA {mota}");
    assert!(ate < ate_h, "ray marching {ate} vs homography {ate_h}");
    assert!(ray["identity"]["idf1"].as_f64().unwrap() > hom["identity"]["idf1"].as_f64().unwrap());
}

#[test]
fn nobody_is_placed_on_a_machine_or_a_wall() {
    let d = scenario();
    let path = fuse(d, "raymarch");
    let (cloud, _) = read_file(&d.join("map.laz")).unwrap();
    let map = SurfaceMap::build(&cloud.points, SurfaceConfig::default()).unwrap();
    let lines = objects::parse(&std::fs::read_to_string(&path).unwrap(), "objects").unwrap();
    let mut heights = Vec::new();
    for l in &lines {
        for o in l.objects.iter().filter(|o| o.class == "person") {
            if let Some(g) = map.ground_height(o.position[0], o.position[1]) {
                heights.push((o.position[2] - g, l.t, o.id.clone(), o.position, o.method.clone(), o.predicted));
            }
        }
    }
    heights.sort_by(|a, b| b.0.total_cmp(&a.0));
    eprintln!("highest above the DTM: {:?}", &heights[..5.min(heights.len())]);
    assert!(heights.len() > 1000, "{} person positions", heights.len());
    assert!(heights[0].0 < 0.6, "a person {:.2} m above the terrain", heights[0].0);
}

#[test]
fn bad_input_is_refused_with_exit_2_and_no_output() {
    let d = scenario();
    let t = tempfile_dir("fuse-bad");
    let run = |cameras: &Path, detections: &Path, extra: &[&str]| {
        let out_path = t.join("out.jsonl");
        let _ = std::fs::remove_file(&out_path);
        let out = sitetwin().arg("fuse").args(extra).arg("--cameras").arg(cameras).arg("--map").arg(d.join("map.laz")).arg("--detections").arg(detections).arg("--out").arg(&out_path).output().unwrap();
        (out.status.code(), String::from_utf8_lossy(&out.stderr).to_string(), out_path.exists())
    };
    let good_cams = d.join("calibrated.json");
    let good_det = d.join("detections.jsonl");
    // Cameras without extrinsics are calibrated from their clicks on the way, as `calibrate` does;
    // cameras with too few clicks to calibrate are refused, naming the camera.
    let raw: Value = serde_json::from_str(&std::fs::read_to_string(d.join("cameras.json")).unwrap()).unwrap();
    let mut stripped = raw.clone();
    for c in stripped["cameras"].as_array_mut().unwrap() {
        c.as_object_mut().unwrap().remove("extrinsics");
    }
    let uncal = t.join("uncalibrated.json");
    std::fs::write(&uncal, stripped.to_string()).unwrap();
    let (code, err, wrote) = run(&uncal, &good_det, &[]);
    assert!(code == Some(0) && wrote && err.contains("calibrated from"), "{err}");
    let mut collinear = stripped.clone();
    let c0 = &mut collinear["cameras"][0];
    for (k, c) in c0["correspondences"].as_array_mut().unwrap().iter_mut().enumerate() {
        c["site"] = serde_json::json!([k as f64, 2.0 * k as f64, 0.0]);
    }
    let bad_cal = t.join("collinear.json");
    std::fs::write(&bad_cal, collinear.to_string()).unwrap();
    let (code, err, wrote) = run(&bad_cal, &good_det, &[]);
    assert!(code == Some(2) && err.contains("cam0") && !wrote, "{err}");
    // A camera the cameras file does not know, a malformed line, a bad method.
    let unknown = t.join("unknown.jsonl");
    std::fs::write(&unknown, "{\"camera\":\"camX\",\"frame\":0,\"t\":0.0,\"detections\":[]}\n").unwrap();
    let (code, err, wrote) = run(&good_cams, &unknown, &[]);
    assert!(code == Some(2) && err.contains("camX") && !wrote, "{err}");
    let broken = t.join("broken.jsonl");
    std::fs::write(&broken, "{\"camera\":\"cam0\",\"frame\":0,\"t\":0.0,\"detections\":[{\"bbox\":[1,2,3]}]}\n").unwrap();
    let (code, err, _) = run(&good_cams, &broken, &[]);
    assert!(code == Some(2) && err.contains("broken.jsonl:1"), "{err}");
    let (code, err, _) = run(&good_cams, &good_det, &["--method", "guess"]);
    assert!(code == Some(2) && err.contains("raymarch"), "{err}");
    let (code, _, _) = run(&good_cams, &good_det, &["--fps", "-3"]);
    assert_eq!(code, Some(2));
    let (code, err, _) = run(&good_cams, &t.join("missing.jsonl"), &[]);
    assert!(code == Some(2) && err.contains("missing.jsonl"), "{err}");
    // Parameter files: a typo or an out-of-range value is refused, naming the file.
    let typo = t.join("typo.toml");
    std::fs::write(&typo, "person_gat = 1.5\n").unwrap();
    let (code, err, wrote) = run(&good_cams, &good_det, &["--no-refine-extrinsics", "--fusion-config", typo.to_str().unwrap()]);
    assert!(code == Some(2) && err.contains("typo.toml") && err.contains("person_gat") && !wrote, "{err}");
    let negative = t.join("negative.toml");
    std::fs::write(&negative, "merge_time = -1.0\n").unwrap();
    let (code, err, _) = run(&good_cams, &good_det, &["--no-refine-extrinsics", "--fusion-config", negative.to_str().unwrap()]);
    assert!(code == Some(2) && err.contains("merge_time"), "{err}");
    let (code, err, _) = run(&good_cams, &good_det, &["--no-refine-extrinsics", "--tracker-config", typo.to_str().unwrap()]);
    assert!(code == Some(2) && err.contains("typo.toml"), "{err}");
}

#[test]
fn the_refined_cameras_can_be_written_and_reused() {
    let d = scenario();
    let t = tempfile_dir("fuse-write-cameras");
    let fuse_with = |cameras: &Path, out: &Path, extra: &[&str]| {
        let o = sitetwin().arg("fuse").args(extra).arg("--cameras").arg(cameras).arg("--map").arg(d.join("map.laz")).arg("--detections").arg(d.join("detections.jsonl")).arg("--out").arg(out).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(out).unwrap()
    };
    let refined = t.join("refined.json");
    let first = fuse_with(&d.join("calibrated.json"), &t.join("first.jsonl"), &["--write-cameras", refined.to_str().unwrap()]);
    let given: Value = serde_json::from_str(&std::fs::read_to_string(d.join("calibrated.json")).unwrap()).unwrap();
    let written: Value = serde_json::from_str(&std::fs::read_to_string(&refined).unwrap()).unwrap();
    let (given, written) = (given["cameras"].as_array().unwrap(), written["cameras"].as_array().unwrap());
    assert_eq!(given.len(), written.len());
    assert!(given.iter().zip(written).any(|(g, w)| g["extrinsics"] != w["extrinsics"]), "the refinement moved no camera");
    for (g, w) in given.iter().zip(written) {
        assert_eq!((&g["id"], &g["intrinsics"], &g["correspondences"]), (&w["id"], &w["intrinsics"], &w["correspondences"]));
    }
    // The refined cameras, kept as given, reproduce the refined run exactly.
    let again = fuse_with(&refined, &t.join("again.jsonl"), &["--no-refine-extrinsics"]);
    assert_eq!(first, again);
}

fn tempfile_dir(name: &str) -> PathBuf {
    let d = dir(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}
