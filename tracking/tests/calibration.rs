//! Calibration against closed-form truth: synthetic cameras, exact and noisy correspondences,
//! outliers, a wrong focal length, and every degenerate input we refuse.

mod calibration_common;

use calibration_common::*;
use nalgebra::Point3;
use sitetwin_tracking::calibration::{calibrate, calibrate_record, CalibrationOptions, Solver};
use sitetwin_tracking::camera::{CameraRecord, Correspondence, Intrinsics};

fn opts() -> CalibrationOptions {
    CalibrationOptions::default()
}

#[test]
fn exact_correspondences_give_the_exact_pose() {
    for (w, h, k) in [(1920, 1080, hd_intrinsics()), (640, 360, small_intrinsics())] {
        let cam = camera(w, h, k);
        for planar in [false, true] {
            for n in [4, 6, 50] {
                let corr = exact_correspondences(&cam, n, planar, n as u64);
                let c = calibrate(w, h, &k, &corr, &opts()).unwrap();
                let (rot, centre) = errors(&c, &cam.extrinsics);
                println!("{w}x{h} planar={planar} n={n}: {rot:.2e} rad, {centre:.2e} m, {:.2e} px, {} ({} LM iterations)", c.rmse_px, c.solver, c.iterations);
                assert!(rot < 1e-9 && centre < 1e-6, "{w}x{h} planar={planar} n={n}: {rot:e} rad, {centre:e} m");
                assert!(c.rmse_px < 1e-6 && c.inlier_count() == n);
                assert_eq!(c.residuals_px.len(), n);
                if planar {
                    assert_eq!(c.solver, Solver::Planar);
                }
                assert_eq!(c.intrinsics, k, "intrinsics are kept without refine_focal");
            }
        }
    }
}

#[test]
fn noise_and_outliers_are_handled() {
    for (w, h, k) in [(1920, 1080, hd_intrinsics()), (640, 360, small_intrinsics())] {
        let cam = camera(w, h, k);
        for planar in [false, true] {
            let mut corr = exact_correspondences(&cam, 50, planar, 7);
            let outliers = corrupt(&mut corr, 1.0, 0.2, w, h, 11);
            let c = calibrate(w, h, &k, &corr, &opts()).unwrap();
            let (rot, centre) = errors(&c, &cam.extrinsics);
            let flagged: Vec<usize> = (0..corr.len()).filter(|&i| !c.inliers[i]).collect();
            println!("{w}x{h} planar={planar}: {:.4}°, {centre:.3} m, RMSE {:.3} px, outliers {flagged:?} (true {outliers:?})", rot.to_degrees(), c.rmse_px);
            assert_eq!(flagged, outliers, "exactly the corrupted points are flagged");
            assert!(rot.to_degrees() < 0.3 && centre < 0.3, "{w}x{h} planar={planar}: {}°, {centre} m", rot.to_degrees());
            // 40 inliers, 2-D errors of σ = 1 px per axis, 6 parameters: RMSE ≈ σ √2 √(1 − 6/80) = 1.36.
            assert!(c.rmse_px > 1.1 && c.rmse_px < 1.7, "RMSE {}", c.rmse_px);
            for &i in &outliers {
                assert!(c.residuals_px[i] >= 8.0);
            }
        }
    }
}

#[test]
fn a_focal_length_five_percent_off_is_recovered() {
    let k = hd_intrinsics();
    let cam = camera(1920, 1080, k);
    for planar in [false, true] {
        let corr = exact_correspondences(&cam, 50, planar, 3);
        let wrong = Intrinsics { fx: k.fx * 1.05, fy: k.fy * 1.05, ..k };
        let fixed = calibrate(1920, 1080, &wrong, &corr, &opts().with_ransac_threshold_px(50.0)).unwrap();
        let c = calibrate(1920, 1080, &wrong, &corr, &opts().with_refine_focal(true).with_ransac_threshold_px(50.0)).unwrap();
        let (rot, centre) = errors(&c, &cam.extrinsics);
        println!("planar={planar}: fx {:.6} (true {}), {rot:.1e} rad, {centre:.1e} m; without refinement RMSE {:.2} px", c.intrinsics.fx, k.fx, fixed.rmse_px);
        assert!((c.intrinsics.fx / k.fx - 1.0).abs() < 1e-9 && (c.intrinsics.fy / k.fy - 1.0).abs() < 1e-9);
        assert_eq!((c.intrinsics.cx, c.intrinsics.cy, c.intrinsics.distortion), (k.cx, k.cy, k.distortion));
        assert!(rot < 1e-9 && centre < 1e-6 && c.rmse_px < 1e-6);
        assert!(fixed.rmse_px > 1.0, "the wrong focal must show without refinement");
    }
}

#[test]
fn same_input_same_result() {
    let k = hd_intrinsics();
    let cam = camera(1920, 1080, k);
    let mut corr = exact_correspondences(&cam, 30, false, 5);
    corrupt(&mut corr, 1.0, 0.3, 1920, 1080, 6);
    let a = calibrate(1920, 1080, &k, &corr, &opts()).unwrap();
    let b = calibrate(1920, 1080, &k, &corr, &opts()).unwrap();
    assert_eq!(a, b);
}

fn refusal(corr: &[Correspondence], options: &CalibrationOptions) -> String {
    let k = hd_intrinsics();
    calibrate(1920, 1080, &k, corr, options).unwrap_err().to_string()
}

#[test]
fn degenerate_input_is_refused_with_a_reason() {
    let k = hd_intrinsics();
    let cam = camera(1920, 1080, k);
    let good = exact_correspondences(&cam, 20, false, 9);

    let e = refusal(&good[..3], &opts());
    assert!(e.contains("at least 4"), "{e}");

    // Ten points on one line across the view.
    let line: Vec<Correspondence> = (0..10)
        .map(|i| {
            let site = Point3::new(i as f64, 2.0 * i as f64, 0.0);
            let p = cam.project(&site).unwrap();
            Correspondence { pixel: [p.x, p.y], site: [site.x, site.y, site.z] }
        })
        .collect();
    let e = refusal(&line, &opts());
    assert!(e.contains("one line") && e.contains("off the line"), "{e}");

    let mut same = good.clone();
    same.iter_mut().for_each(|c| c.site = [3.0, 4.0, 0.5]);
    let e = refusal(&same, &opts());
    assert!(e.contains("same place"), "{e}");

    for bad in [f64::NAN, f64::INFINITY] {
        let mut nan = good.clone();
        nan[4].site[1] = bad;
        assert!(refusal(&nan, &opts()).contains("non-finite"));
        let mut nan = good.clone();
        nan[2].pixel[0] = bad;
        assert!(refusal(&nan, &opts()).contains("non-finite"));
    }

    // 12 of 20 site points mirrored through the camera centre: same rays, behind the lens.
    let centre = cam.centre();
    let mut mirrored = good.clone();
    for c in mirrored.iter_mut().take(12) {
        let s = Point3::from(c.site);
        let m = centre + (centre - s);
        c.site = [m.x, m.y, m.z];
    }
    let e = refusal(&mirrored, &opts());
    assert!(e.contains("behind the camera") && e.contains("12 of 20"), "{e}");

    // 12 of 20 pixels scrambled: no pose has half of them.
    let mut scrambled = good.clone();
    corrupt(&mut scrambled, 0.0, 0.6, 1920, 1080, 4);
    let e = refusal(&scrambled, &opts());
    assert!(e.contains("agree on one pose") && e.contains("need 10"), "{e}");

    let mut noisy = good.clone();
    corrupt(&mut noisy, 2.0, 0.0, 1920, 1080, 8);
    let e = refusal(&noisy, &opts().with_max_rmse_px(Some(0.5)));
    assert!(e.contains("exceeds the limit of 0.5 px"), "{e}");
    assert!(calibrate(1920, 1080, &k, &noisy, &opts().with_max_rmse_px(Some(5.0))).is_ok());

    for bad in [opts().with_ransac_threshold_px(f64::NAN), opts().with_ransac_threshold_px(-1.0), opts().with_ransac_iterations(0), opts().with_max_rmse_px(Some(0.0))] {
        assert!(calibrate(1920, 1080, &k, &good, &bad).is_err());
    }
    let mut bad_k = k;
    bad_k.fx = f64::NAN;
    assert!(calibrate(1920, 1080, &bad_k, &good, &opts()).is_err());
}

#[test]
fn extreme_numbers_never_panic() {
    let k = hd_intrinsics();
    let cam = camera(1920, 1080, k);
    let good = exact_correspondences(&cam, 12, false, 2);
    for value in [1e300, -1e300, 1e154, 1e20, 0.0] {
        let mut huge = good.clone();
        for (i, c) in huge.iter_mut().enumerate().take(6) {
            c.site[i % 3] = value;
            c.pixel[(i + 1) % 2] = value;
        }
        // Refused or solved, but answered.
        let _ = calibrate(1920, 1080, &k, &huge, &opts());
        let mut far = good.clone();
        far.iter_mut().for_each(|c| c.site[0] += value);
        let _ = calibrate(1920, 1080, &k, &far, &opts());
    }
}

#[test]
fn record_errors_name_the_camera() {
    let k = hd_intrinsics();
    let cam = camera(1920, 1080, k);
    let corr = exact_correspondences(&cam, 3, true, 1);
    let record = CameraRecord { id: "north-pole".into(), width: 1920, height: 1080, intrinsics: k, extrinsics: None, correspondences: corr, video: None };
    let e = calibrate_record(&record, &opts()).unwrap_err().to_string();
    assert!(e.starts_with("camera \"north-pole\": "), "{e}");
}
