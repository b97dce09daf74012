//! Calibrating WILDTRACK's seven cameras from annotation-derived correspondences (foot pixel of a
//! person's box ↔ their annotated ground position, z = 0: a planar set) and comparing with the
//! shipped calibration. The annotations themselves are only good to a few centimetres on the ground
//! and a few pixels in the image, so this measures how well a realistic click set pins a pose.

mod calibration_common;

use calibration_common::*;
use nalgebra::{Point3, Vector2};
use sitetwin_tracking::calibration::{calibrate, pose_difference, CalibrationOptions, Solver};
use sitetwin_tracking::camera::Camera;

/// Loose bounds from the measured table (printed by the test), per sample size: (rotation °, centre m).
const BOUNDS: [(usize, f64, f64); 3] = [(6, 2.0, 0.8), (20, 1.5, 0.6), (100, 1.5, 0.5)];

#[test]
fn wildtrack_cameras_from_their_annotations() {
    let Some(dir) = wildtrack_dir() else { return };
    println!("view     n  inliers  rmse_px  shipped_rmse_px  rot_deg  centre_m");
    for (view, name) in WILDTRACK_VIEWS.iter().enumerate() {
        let (k, truth) = wildtrack_camera(&dir, view);
        let pairs = wildtrack_pairs(&dir, view);
        assert!(pairs.len() > 200, "{name}: only {} annotated pairs", pairs.len());
        for (n, max_deg, max_m) in BOUNDS {
            let corr = spread_over_image(&pairs, n);
            let c = calibrate(1920, 1080, &k, &corr, &CalibrationOptions::default().with_ransac_threshold_px(15.0)).unwrap();
            let (deg, m) = pose_difference(&c.extrinsics, &truth);
            // The shipped calibration's own RMSE on these clicks: how well the annotations fit it.
            let shipped = Camera::new(1920, 1080, k, truth).unwrap();
            let sq: f64 = corr.iter().map(|p| (shipped.project(&Point3::from(p.site)).unwrap() - Vector2::from(p.pixel)).norm_squared()).sum();
            let shipped_rmse = (sq / corr.len() as f64).sqrt();
            println!("{name:7} {n:3} {:4}/{n:<3} {:8.2} {shipped_rmse:16.2} {deg:8.3} {m:9.3}", c.inlier_count(), c.rmse_px);
            assert!(c.rmse_px <= shipped_rmse, "our pose fits the clicks at least as well as the shipped one");
            assert_eq!(c.solver, Solver::Planar);
            assert!(deg < max_deg && m < max_m, "{name} with {n} points: {deg:.3}°, {m:.3} m");
        }
    }
}
