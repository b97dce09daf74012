//! `sitetwin calibrate` end to end: which cameras are calibrated or kept, the report, and that a
//! refusal exits 2 naming the camera without writing the output.

use std::path::PathBuf;
use std::process::{Command, Output};

use nalgebra::{Point3, Vector2};
use sitetwin_tracking::calibration::pose_difference;
use sitetwin_tracking::camera::{Camera, CameraRecord, CamerasFile, Correspondence, Distortion, Extrinsics, Intrinsics};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sitetwin-cli-calibrate-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn truth() -> Camera {
    let k = Intrinsics { fx: 1200.0, fy: 1200.0, cx: 959.5, cy: 539.5, distortion: Distortion([-0.1, 0.02, 0.0, 0.0, 0.0]) };
    let e = Extrinsics::look_at(&Point3::new(-10.0, -15.0, 8.0), &Point3::new(5.0, 5.0, 0.0)).unwrap();
    Camera::new(1920, 1080, k, e).unwrap()
}

/// Exact correspondences for a grid of site points (raised every third one unless `flat`).
fn clicks(cam: &Camera, flat: bool) -> Vec<Correspondence> {
    let mut out = Vec::new();
    for i in 0..4 {
        for j in 0..3 {
            let z = if flat || (i + j) % 3 != 0 { 0.0 } else { 2.5 };
            let site = Point3::new(2.0 + 2.5 * i as f64, 3.0 + 3.0 * j as f64, z);
            let p: Vector2<f64> = cam.project(&site).unwrap();
            out.push(Correspondence { pixel: [p.x, p.y], site: [site.x, site.y, site.z] });
        }
    }
    out
}

fn record(id: &str, extrinsics: Option<Extrinsics>, correspondences: Vec<Correspondence>) -> CameraRecord {
    let cam = truth();
    CameraRecord { id: id.into(), width: 1920, height: 1080, intrinsics: cam.intrinsics, extrinsics, correspondences, video: None }
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sitetwin")).arg("calibrate").args(args).output().unwrap()
}

#[test]
fn calibrates_keeps_and_reports() {
    let dir = scratch("ok");
    let cam = truth();
    let mut nudged = cam.extrinsics;
    nudged.translation[0] += 0.5;
    let file = CamerasFile {
        cameras: vec![
            record("with-pose", Some(nudged), clicks(&cam, false)),
            record("pose-only", Some(cam.extrinsics), vec![]),
            record("clicks-only", None, clicks(&cam, true)),
        ],
    };
    let input = dir.join("cameras.json");
    std::fs::write(&input, file.to_json()).unwrap();
    let out = dir.join("calibrated.json");
    let (i, o) = (input.to_str().unwrap(), out.to_str().unwrap());

    let r = run(&["--cameras", i, "--out", o]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let stdout = String::from_utf8(r.stdout).unwrap();
    println!("{stdout}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[0].starts_with("with-pose: calibrated solver=epnp inliers=12/12") && lines[0].contains("centre=0.5000m"), "{}", lines[0]);
    assert_eq!(lines[1], "pose-only: kept");
    assert!(lines[2].starts_with("clicks-only: calibrated solver=planar inliers=12/12") && !lines[2].contains("vs-input"), "{}", lines[2]);
    let written = CamerasFile::parse(&std::fs::read_to_string(&out).unwrap(), o).unwrap();
    for c in [&written.cameras[0], &written.cameras[2]] {
        let (deg, m) = pose_difference(c.extrinsics.as_ref().unwrap(), &cam.extrinsics);
        assert!(deg < 1e-7 && m < 1e-6, "{}: {deg}° {m} m", c.id);
        assert_eq!(c.correspondences.len(), 12);
    }
    // Kept cameras come out as the input reads (serde_json's default float parsing may move the
    // last bit of a written value, so compare with the input as parsed, not as built).
    let as_read = CamerasFile::parse(&file.to_json(), i).unwrap();
    assert_eq!(written.cameras[1], as_read.cameras[1]);

    let r = run(&["--cameras", i, "--out", o, "--keep-existing", "--json", "--refine-focal"]);
    assert!(r.status.success());
    let report: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let statuses: Vec<&str> = report["cameras"].as_array().unwrap().iter().map(|c| c["status"].as_str().unwrap()).collect();
    assert_eq!(statuses, ["kept", "kept", "calibrated"]);
    assert!((report["cameras"][2]["focal_px"][0].as_f64().unwrap() - 1200.0).abs() < 1e-6);
    let written = CamerasFile::parse(&std::fs::read_to_string(&out).unwrap(), o).unwrap();
    assert_eq!(written.cameras[0].extrinsics, as_read.cameras[0].extrinsics);
    assert!(pose_difference(&as_read.cameras[0].extrinsics.unwrap(), &nudged).1 < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn refusals_exit_2_name_the_camera_and_write_nothing() {
    let dir = scratch("bad");
    let cam = truth();
    let line: Vec<Correspondence> = (0..6)
        .map(|i| {
            let site = Point3::new(1.0 + i as f64, 2.0 + i as f64, 0.0);
            let p = cam.project(&site).unwrap();
            Correspondence { pixel: [p.x, p.y], site: [site.x, site.y, site.z] }
        })
        .collect();
    let file = CamerasFile { cameras: vec![record("fine", None, clicks(&cam, false)), record("on-a-line", None, line)] };
    let input = dir.join("cameras.json");
    std::fs::write(&input, file.to_json()).unwrap();
    let out = dir.join("calibrated.json");
    let (i, o) = (input.to_str().unwrap(), out.to_str().unwrap());
    let r = run(&["--cameras", i, "--out", o]);
    let stderr = String::from_utf8(r.stderr).unwrap();
    assert_eq!(r.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("camera \"on-a-line\"") && stderr.contains("off the line"), "{stderr}");
    assert!(!out.exists());

    // Noisy clicks against a tight --max-rmse.
    let mut noisy = clicks(&cam, false);
    for (k, c) in noisy.iter_mut().enumerate() {
        c.pixel[0] += if k % 2 == 0 { 3.0 } else { -3.0 };
    }
    std::fs::write(&input, CamerasFile { cameras: vec![record("shaky", None, noisy)] }.to_json()).unwrap();
    let r = run(&["--cameras", i, "--out", o, "--max-rmse", "0.5"]);
    let stderr = String::from_utf8(r.stderr).unwrap();
    assert_eq!(r.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("camera \"shaky\"") && stderr.contains("exceeds the limit"), "{stderr}");
    assert!(!out.exists());

    for bad in [&["--max-rmse", "nan"][..], &["--max-rmse", "-1"][..]] {
        let mut args = vec!["--cameras", i, "--out", o];
        args.extend_from_slice(bad);
        assert_eq!(run(&args).status.code(), Some(2));
    }
    std::fs::write(&input, "{\"cameras\": [").unwrap();
    assert_eq!(run(&["--cameras", i, "--out", o]).status.code(), Some(2));
    assert_eq!(run(&["--cameras", dir.join("missing.json").to_str().unwrap(), "--out", o]).status.code(), Some(2));
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
