//! Our camera-motion estimator next to BoT-SORT's `sparseOptFlow` on OpenCV (run by
//! `scripts/gmc_crosscheck.py` in the venv `scripts/pnp_crosscheck.sh` makes), stage by stage on
//! the same synthetic frames: the half-size frame (≤ 1 grey level: OpenCV's `INTER_LINEAR` rounds
//! in fixed point), the `pyrDown` levels (identical), the Shi–Tomasi scores (equal to float
//! rounding), the chosen corners (98 % the same pixels; all of them when written), and the final
//! motion (both within the 0.5 px of the truth, ours no worse than OpenCV's, the two within
//! 0.2 px of each other over the frame).

mod gmc_common;

use std::path::PathBuf;
use std::process::Command;

use gmc_common::*;
use serde_json::{Value, json};
use sitetwin_tracking::Affine2;
use sitetwin_tracking::gmc::corners::{CornerConfig, CornerDetector};
use sitetwin_tracking::gmc::pyramid::pyr_down;
use sitetwin_tracking::gmc::sparse_flow::shrink;
use sitetwin_tracking::gmc::{SparseFlow, SparseFlowConfig};
use sitetwin_tracking::image::GrayImage;

fn empty() -> GrayImage {
    GrayImage::new(0, 0, Vec::new()).unwrap()
}

/// OpenCV's small-image affine in full-resolution pixels, converted as ours is (`SparseFlow`).
fn full_resolution(m: &Value) -> Affine2 {
    let a = |i: usize, j: usize| m[i][j].as_f64().unwrap();
    let c = 0.5; // (factor − 1) / 2 for factor 2
    Affine2([[a(0, 0), a(0, 1), 2.0 * a(0, 2) + c * (1.0 - a(0, 0) - a(0, 1))], [a(1, 0), a(1, 1), 2.0 * a(1, 2) + c * (1.0 - a(1, 0) - a(1, 1))]])
}

#[test]
fn each_stage_and_the_motion_agree_with_opencv() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = root.join("scripts/.venv-pnp/bin/python");
    if !python.exists() {
        println!("NOTICE: {} absent (run scripts/pnp_crosscheck.sh): OpenCV camera-motion cross-check skipped", python.display());
        return;
    }
    let dir = std::env::temp_dir().join(format!("sitetwin-gmc-crosscheck-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("shift", about(0.0, 1.0, (0.0, 0.0), (7.3, -3.6))),
        ("rotation", about(1.5, 1.0, (180.0, 100.0), (3.2, -1.7))),
        ("zoom", about(0.8, 1.012, (400.0, 150.0), (-2.5, 1.25))),
    ];
    let cfg = SparseFlowConfig::default();
    let mut spec = Vec::new();
    for (name, motion) in &cases {
        let (prev, next) = (dir.join(format!("{name}-prev.pgm")), dir.join(format!("{name}-next.pgm")));
        std::fs::write(&prev, to_pgm(&render(&Affine2::IDENTITY, None))).unwrap();
        std::fs::write(&next, to_pgm(&render(motion, None))).unwrap();
        spec.push(json!({"name": name, "prev": prev, "next": next, "downscale": cfg.downscale, "border": cfg.border}));
    }
    let input = dir.join("cases.json");
    std::fs::write(&input, json!({"out_dir": dir, "cases": spec}).to_string()).unwrap();
    let output = Command::new(&python).arg(root.join("scripts/gmc_crosscheck.py")).arg(&input).output().unwrap();
    assert!(output.status.success(), "python failed: {}", String::from_utf8_lossy(&output.stderr));
    let answer: Value = serde_json::from_slice(&output.stdout).unwrap();
    println!("OpenCV {}", answer["opencv"]);

    for ((name, motion), cv) in cases.iter().zip(answer["results"].as_array().unwrap()) {
        let read = |v: &Value| from_pgm(&std::fs::read(v.as_str().unwrap()).unwrap()).unwrap();
        let frame = render(&Affine2::IDENTITY, None);
        // 1. Half size.
        let small = shrink(&frame, 2, empty());
        let cv_small = read(&cv["files"]["small"]);
        assert_eq!((small.width(), small.height()), (cv_small.width(), cv_small.height()));
        let off: Vec<i32> = small.as_bytes().iter().zip(cv_small.as_bytes()).map(|(a, b)| *a as i32 - *b as i32).collect();
        let worst = off.iter().map(|d| d.abs()).max().unwrap();
        let unequal = off.iter().filter(|d| **d != 0).count();
        println!("{name}: half-size frame differs from OpenCV's at {unequal} of {} pixels, by at most {worst}", off.len());
        assert!(worst <= 1, "{name}: half-size frame off by {worst}");
        // The remaining stages run on OpenCV's half-size frame, so each is compared on its own.
        // 2. Pyramid.
        let mut level = cv_small.clone();
        for (k, path) in cv["files"]["pyramid"].as_array().unwrap().iter().enumerate() {
            level = pyr_down(&level, empty());
            assert_eq!(level, read(path), "{name}: pyramid level {}", k + 1);
        }
        // 3. Scores.
        let mut detector = CornerDetector::new();
        let ours = detector.min_eigen_values(&cv_small).to_vec();
        let raw = std::fs::read(cv["files"]["eig"].as_str().unwrap()).unwrap();
        let theirs: Vec<f32> = raw.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        assert_eq!(ours.len(), theirs.len());
        let top = theirs.iter().copied().fold(0.0f32, f32::max);
        let worst = ours.iter().zip(&theirs).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        println!("{name}: Shi–Tomasi scores differ by at most {:.2e} of the best score", worst / top);
        assert!(worst <= 1e-4 * top, "{name}: scores differ by {worst} (best {top})");
        // 4. Corners, with the same border mask.
        let (w, h) = (cv_small.width() as usize, cv_small.height() as usize);
        let (bx, by) = ((cfg.border * w as f32).ceil() as usize, (cfg.border * h as f32).ceil() as usize);
        let mask = GrayImage::new(
            w as u32,
            h as u32,
            (0..h).flat_map(|y| (0..w).map(move |x| if (bx..w - bx).contains(&x) && (by..h - by).contains(&y) { 255 } else { 0 })).collect(),
        )
        .unwrap();
        let mut corners = Vec::new();
        detector.detect(&cv_small, Some(&mask), &CornerConfig::default(), &mut corners).unwrap();
        let cv_corners: Vec<[f32; 2]> =
            cv["corners"].as_array().unwrap().iter().map(|p| [p[0].as_f64().unwrap() as f32, p[1].as_f64().unwrap() as f32]).collect();
        let shared = cv_corners.iter().filter(|p| corners.contains(p)).count();
        println!("{name}: {} corners ours, {} OpenCV's, {shared} the same pixels", corners.len(), cv_corners.len());
        assert_eq!(corners.len(), cv_corners.len());
        assert!(shared as f64 >= 0.98 * cv_corners.len() as f64, "{name}: only {shared} shared corners");
        // 5. The motion, end to end from our own frames.
        let mut flow = SparseFlow::new(cfg);
        flow.estimate(&frame, &[]);
        let est = flow.estimate(&render(motion, None), &[]);
        let cv_est = full_resolution(&cv["affine_small"]);
        let (ours_err, cv_err, between) = (grid_error(&est, motion), grid_error(&cv_est, motion), grid_error(&est, &cv_est));
        println!(
            "{name}: worst grid error ours {ours_err:.3} px, OpenCV {cv_err:.3} px, between {between:.3} px ({} of {} corners tracked by OpenCV, {} inliers)",
            cv["tracked"],
            cv_corners.len(),
            cv["inliers"]
        );
        assert!(ours_err < 0.5 && cv_err < 0.5, "{name}: ours {ours_err}, OpenCV {cv_err}");
        // OpenCV's Lucas–Kanade runs in fixed point (intensities to 1/32, weights to 2⁻¹⁴), ours in
        // float: ours is the closer of the two (0.01–0.03 px against 0.07–0.11 px when written), so
        // the bar is "no worse than OpenCV", and the two within 0.2 px of each other.
        assert!(ours_err <= cv_err + 0.01, "{name}: ours {ours_err} px, worse than OpenCV's {cv_err} px");
        assert!(between < 0.2, "{name}: ours and OpenCV's differ by {between} px");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
