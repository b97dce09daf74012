//! Our calibration next to OpenCV's `solvePnP` (ITERATIVE, EPNP / IPPE) and `solvePnPRansac` on the
//! same inputs, run by `scripts/pnp_crosscheck.py` in the venv `scripts/pnp_crosscheck.sh` makes.
//! Exact data: the same pose to 1e-6 (radians and metres) as ITERATIVE, and as EPnP / IPPE on
//! undistorted data (OpenCV undistorts for those with a fixed 5-step iteration, inexact otherwise). Noisy data: our RMSE no higher than OpenCV's on the same
//! points (OpenCV's ITERATIVE is also Levenberg–Marquardt on pixel reprojection error).

mod calibration_common;

use std::path::PathBuf;
use std::process::Command;

use calibration_common::*;
use nalgebra::{Matrix3, Vector3};
use serde_json::{json, Value};
use sitetwin_tracking::calibration::{calibrate, pose_difference, Calibration, CalibrationOptions};
use sitetwin_tracking::camera::{Correspondence, Distortion, Extrinsics, Intrinsics};

struct Case {
    name: &'static str,
    width: u32,
    height: u32,
    intrinsics: Intrinsics,
    correspondences: Vec<Correspondence>,
    planar: bool,
    exact: bool,
    threshold_px: f64,
}

fn ours(case: &Case) -> Calibration {
    let options = CalibrationOptions::default().with_ransac_threshold_px(case.threshold_px);
    calibrate(case.width, case.height, &case.intrinsics, &case.correspondences, &options).unwrap()
}

fn case_json(case: &Case, ours: &Calibration) -> Value {
    let k = &case.intrinsics;
    let subset: Vec<usize> = (0..ours.inliers.len()).filter(|&i| ours.inliers[i]).collect();
    json!({
        "name": case.name,
        "camera_matrix": [[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]],
        "distortion": k.distortion.0,
        "object_points": case.correspondences.iter().map(|c| c.site).collect::<Vec<_>>(),
        "image_points": case.correspondences.iter().map(|c| c.pixel).collect::<Vec<_>>(),
        "planar": case.planar,
        "ransac_threshold": case.threshold_px,
        "subset": subset,
    })
}

fn extrinsics(pose: &Value) -> Extrinsics {
    let r = &pose["rotation"];
    let m = Matrix3::from_fn(|i, j| r[i][j].as_f64().unwrap());
    let t = Vector3::from_fn(|i, _| pose["translation"][i].as_f64().unwrap());
    Extrinsics::new(&m, &t)
}

fn cases() -> Vec<Case> {
    let (hd, small) = (hd_intrinsics(), small_intrinsics());
    let (hd_cam, small_cam) = (camera(1920, 1080, hd), camera(640, 360, small));
    let mut noisy_3d = exact_correspondences(&hd_cam, 40, false, 21);
    corrupt(&mut noisy_3d, 1.0, 0.0, 1920, 1080, 22);
    let mut noisy_planar = exact_correspondences(&small_cam, 50, true, 23);
    corrupt(&mut noisy_planar, 1.0, 0.2, 640, 360, 24);
    let mut noisy_3d_outliers = exact_correspondences(&hd_cam, 60, false, 25);
    corrupt(&mut noisy_3d_outliers, 1.0, 0.2, 1920, 1080, 26);
    let undistorted = Intrinsics { distortion: Distortion::none(), ..hd };
    let undistorted_cam = camera(1920, 1080, undistorted);
    let mut out = vec![
        Case { name: "exact 3D, HD, no distortion", width: 1920, height: 1080, intrinsics: undistorted, correspondences: exact_correspondences(&undistorted_cam, 10, false, 5), planar: false, exact: true, threshold_px: 8.0 },
        Case { name: "exact planar, HD, no distortion", width: 1920, height: 1080, intrinsics: undistorted, correspondences: exact_correspondences(&undistorted_cam, 6, true, 6), planar: true, exact: true, threshold_px: 8.0 },
        Case { name: "exact 3D, HD", width: 1920, height: 1080, intrinsics: hd, correspondences: exact_correspondences(&hd_cam, 20, false, 1), planar: false, exact: true, threshold_px: 8.0 },
        Case { name: "exact 3D, 640x360", width: 640, height: 360, intrinsics: small, correspondences: exact_correspondences(&small_cam, 8, false, 2), planar: false, exact: true, threshold_px: 8.0 },
        Case { name: "exact planar, HD", width: 1920, height: 1080, intrinsics: hd, correspondences: exact_correspondences(&hd_cam, 12, true, 3), planar: true, exact: true, threshold_px: 8.0 },
        Case { name: "exact planar, 640x360 (4 points)", width: 640, height: 360, intrinsics: small, correspondences: exact_correspondences(&small_cam, 4, true, 4), planar: true, exact: true, threshold_px: 8.0 },
        Case { name: "noisy 3D", width: 1920, height: 1080, intrinsics: hd, correspondences: noisy_3d, planar: false, exact: false, threshold_px: 8.0 },
        Case { name: "noisy 3D, 20% outliers", width: 1920, height: 1080, intrinsics: hd, correspondences: noisy_3d_outliers, planar: false, exact: false, threshold_px: 8.0 },
        Case { name: "noisy planar, 20% outliers", width: 640, height: 360, intrinsics: small, correspondences: noisy_planar, planar: true, exact: false, threshold_px: 8.0 },
    ];
    if let Some(dir) = wildtrack_dir() {
        let (k, _) = wildtrack_camera(&dir, 0);
        let corr = spread_over_image(&wildtrack_pairs(&dir, 0), 100);
        out.push(Case { name: "WILDTRACK CVLab1, 100 annotations", width: 1920, height: 1080, intrinsics: k, correspondences: corr, planar: true, exact: false, threshold_px: 15.0 });
    }
    out
}

#[test]
fn same_pose_as_opencv_on_exact_data_and_no_worse_rmse_on_noisy_data() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = root.join("scripts/.venv-pnp/bin/python");
    if !python.exists() {
        println!("NOTICE: {} absent (run scripts/pnp_crosscheck.sh): OpenCV cross-check skipped", python.display());
        return;
    }
    let cases = cases();
    let results: Vec<Calibration> = cases.iter().map(ours).collect();
    let doc = json!({ "cases": cases.iter().zip(&results).map(|(c, r)| case_json(c, r)).collect::<Vec<_>>() });
    let input = std::env::temp_dir().join(format!("pnp-cases-{}.json", std::process::id()));
    std::fs::write(&input, doc.to_string()).unwrap();
    let output = Command::new(&python).arg(root.join("scripts/pnp_crosscheck.py")).arg(&input).output().unwrap();
    let _ = std::fs::remove_file(&input);
    assert!(output.status.success(), "python failed: {}", String::from_utf8_lossy(&output.stderr));
    let theirs: Value = serde_json::from_slice(&output.stdout).unwrap();
    println!("OpenCV {}", theirs["opencv"]);
    println!("{:36} {:>10} {:>12} {:>12}  {:>10} {:>10}", "case", "ours px", "ITERATIVE px", "minimal px", "Δrot °", "Δcentre m");
    for ((case, ours), cv) in cases.iter().zip(&results).zip(theirs["cases"].as_array().unwrap()) {
        let iterative = &cv["iterative"];
        let (deg, m) = pose_difference(&ours.extrinsics, &extrinsics(iterative));
        let (cv_rmse, minimal_rmse) = (iterative["rmse_px"].as_f64().unwrap(), cv["minimal"]["rmse_px"].as_f64().unwrap_or(f64::NAN));
        println!("{:36} {:10.6} {:12.6} {:12.6}  {deg:10.2e} {m:10.2e}", case.name, ours.rmse_px, cv_rmse, minimal_rmse);
        if let Some(ransac) = cv.get("ransac") {
            let cv_inliers: Vec<usize> = ransac["inliers"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
            let mine: Vec<usize> = (0..ours.inliers.len()).filter(|&i| ours.inliers[i]).collect();
            let (rdeg, rm) = pose_difference(&ours.extrinsics, &extrinsics(ransac));
            println!("{:36} solvePnPRansac: {} inliers (ours {}, {} shared), RMSE {:.6} px, Δ {rdeg:.2e}° {rm:.2e} m",
                "", cv_inliers.len(), mine.len(), cv_inliers.iter().filter(|i| mine.contains(i)).count(), ransac["rmse_px"].as_f64().unwrap());
        }
        if case.exact {
            assert!(deg.to_radians() < 1e-6 && m < 1e-6, "{}: {deg:e}°, {m:e} m from OpenCV ITERATIVE", case.name);
            // OpenCV's EPnP and IPPE undistort with a fixed 5-step iteration, so they are exact only on
            // undistorted data.
            if let Some(minimal) = cv.get("minimal").filter(|_| case.intrinsics.distortion == Distortion::none()) {
                let (deg, m) = pose_difference(&ours.extrinsics, &extrinsics(minimal));
                assert!(deg.to_radians() < 1e-6 && m < 1e-6, "{}: {deg:e}°, {m:e} m from OpenCV's minimal solver", case.name);
            }
        } else {
            // Both solved on our inliers: the same cost, so ours must be at least as low.
            assert!(ours.rmse_px <= cv_rmse + 1e-9, "{}: ours {} px, OpenCV {} px", case.name, ours.rmse_px, cv_rmse);
        }
    }
}
