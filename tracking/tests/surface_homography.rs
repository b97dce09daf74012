//! `tracking::homography` against closed-form cases: a camera over a plane (where a homography is
//! exact), degenerate input, and uneven ground (where it is biased).

use nalgebra::Point3;
use sitetwin_tracking::camera::{Camera, Correspondence, Distortion, Extrinsics, Intrinsics};
use sitetwin_tracking::homography::GroundHomography;

fn camera(distortion: Distortion) -> Camera {
    let k = Intrinsics { fx: 800.0, fy: 795.0, cx: 641.0, cy: 359.0, distortion };
    let e = Extrinsics::look_at(&Point3::new(-5.0, -8.0, 9.0), &Point3::new(12.0, 10.0, 0.0)).unwrap();
    Camera::new(1280, 720, k, e).unwrap()
}

/// Ground points on a grid seen by the camera, with their exact pixels.
fn observe(cam: &Camera, height: impl Fn(f64, f64) -> f64, offset: f64) -> Vec<Correspondence> {
    let mut out = Vec::new();
    for i in 0..6 {
        for j in 0..6 {
            let (x, y) = (2.0 + 4.0 * i as f64 + offset, 2.0 + 4.0 * j as f64 - offset);
            let p = Point3::new(x, y, height(x, y));
            if let Some(px) = cam.project(&p).filter(|px| cam.in_image(px)) {
                out.push(Correspondence { pixel: [px.x, px.y], site: [p.x, p.y, p.z] });
            }
        }
    }
    out
}

fn worst_relative(h: &GroundHomography, cam: &Camera, test: &[Correspondence]) -> f64 {
    test.iter()
        .map(|c| {
            let g = h.to_ground(c.pixel).expect("in front of the camera");
            (g - Point3::from(c.site)).norm() / (Point3::from(c.site) - cam.centre()).norm()
        })
        .fold(0.0, f64::max)
}

#[test]
fn exact_on_a_plane_to_1e9_relative() {
    let plane = |x: f64, y: f64| 0.05 * x - 0.03 * y + 0.5;
    for (dist, tol) in [(Distortion::none(), 1e-9), (Distortion([-0.2, 0.05, 1e-4, -2e-4, 0.0]), 1e-9)] {
        let cam = camera(dist);
        let fit = observe(&cam, plane, 0.0);
        assert!(fit.len() >= 8, "{} points in view", fit.len());
        let h = GroundHomography::fit(&cam.intrinsics, &fit[..8]).unwrap();
        let test = observe(&cam, plane, 1.3);
        let worst = worst_relative(&h, &cam, &test);
        assert!(worst < tol, "worst relative error {worst:e}");
        assert!(h.rmse_m() < 1e-8, "{}", h.rmse_m());
    }
}

#[test]
fn behind_the_horizon_is_none() {
    let cam = camera(Distortion::none());
    let fit = observe(&cam, |_, _| 0.0, 0.0);
    let h = GroundHomography::fit(&cam.intrinsics, &fit).unwrap();
    // The camera looks down ~20°: the image top row is above the horizon.
    assert!(h.to_ground([640.0, 0.0]).is_none());
    assert!(h.to_ground([f64::NAN, 300.0]).is_none());
}

#[test]
fn too_few_or_collinear_points_are_refused() {
    let cam = camera(Distortion::none());
    let fit = observe(&cam, |_, _| 0.0, 0.0);
    let e = GroundHomography::fit(&cam.intrinsics, &fit[..3]).unwrap_err().to_string();
    assert!(e.contains("at least 4"), "{e}");
    let line: Vec<Correspondence> = (0..6)
        .filter_map(|i| {
            let p = Point3::new(3.0 + 3.0 * i as f64, 2.0 + 2.0 * i as f64, 0.0);
            cam.project(&p).map(|px| Correspondence { pixel: [px.x, px.y], site: [p.x, p.y, p.z] })
        })
        .collect();
    assert!(line.len() >= 4);
    let e = GroundHomography::fit(&cam.intrinsics, &line).unwrap_err().to_string();
    assert!(e.contains("collinear"), "{e}");
    let mut bad = fit.clone();
    bad[2].site[1] = f64::INFINITY;
    assert!(GroundHomography::fit(&cam.intrinsics, &bad).is_err());
}

#[test]
fn biased_on_uneven_ground() {
    let cam = camera(Distortion::none());
    let bumpy = |x: f64, y: f64| 0.6 * (x / 4.0).sin() * (y / 5.0).cos();
    let fit = observe(&cam, bumpy, 0.0);
    let h = GroundHomography::fit(&cam.intrinsics, &fit).unwrap();
    let test = observe(&cam, bumpy, 1.3);
    let mean: f64 = test.iter().map(|c| (h.to_ground(c.pixel).unwrap() - Point3::from(c.site)).norm()).sum::<f64>() / test.len() as f64;
    println!("uneven ground: homography mean error {mean:.3} m, fit RMSE {:.3} m", h.rmse_m());
    assert!(mean > 0.2, "a plane-to-plane map cannot follow 0.6 m bumps: mean error {mean}");
}
