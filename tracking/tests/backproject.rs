//! Back-projection against closed-form scenes: a flat yard, a truck on it, a person in the open and
//! a person whose legs the truck hides (the paper's failure: the foot ray meets the truck first).

use nalgebra::{Matrix2, Point3, Vector3};
use sitetwin_tracking::backproject::{backproject, BackprojectConfig, Degradation, FootObservation, Ground};
use sitetwin_tracking::camera::{Camera, Distortion, Extrinsics, Intrinsics};
use sitetwin_tracking::foot::FootSource;
use sitetwin_tracking::surface::{SurfaceConfig, SurfaceMap};
use sitetwin_tracking::BBox;

/// Ground z = 0 over x ∈ [−15, 15], y ∈ [0, 45] at 0.1 m, and a truck box x ∈ [−4, 4],
/// y ∈ [18, 20.5], z ∈ [0, 3] (top and the four sides).
fn yard() -> SurfaceMap {
    let mut pts = Vec::new();
    let s = 0.1;
    for i in 0..=300 {
        for j in 0..=450 {
            pts.push(Point3::new(-15.0 + i as f64 * s, j as f64 * s, 0.0));
        }
    }
    let (x0, x1, y0, y1, h) = (-4.0, 4.0, 18.0, 20.5, 3.0);
    let n = |a: f64, b: f64| ((b - a) / s).round() as usize;
    for i in 0..=n(x0, x1) {
        for j in 0..=n(y0, y1) {
            pts.push(Point3::new(x0 + i as f64 * s, y0 + j as f64 * s, h));
        }
        for k in 0..=n(0.0, h) {
            pts.push(Point3::new(x0 + i as f64 * s, y0, k as f64 * s));
            pts.push(Point3::new(x0 + i as f64 * s, y1, k as f64 * s));
        }
    }
    for j in 0..=n(y0, y1) {
        for k in 0..=n(0.0, h) {
            pts.push(Point3::new(x0, y0 + j as f64 * s, k as f64 * s));
            pts.push(Point3::new(x1, y0 + j as f64 * s, k as f64 * s));
        }
    }
    SurfaceMap::build(&pts, SurfaceConfig::default()).unwrap()
}

fn camera() -> Camera {
    let k = Intrinsics { fx: 900.0, fy: 900.0, cx: 639.5, cy: 359.5, distortion: Distortion::none() };
    Camera::new(1280, 720, k, Extrinsics::look_at(&Point3::new(0.0, 0.0, 9.0), &Point3::new(0.0, 22.0, 0.0)).unwrap()).unwrap()
}

/// The box a detector would give for a person of `height` standing at `foot`, cut at the bottom
/// at `visible_from` metres above the ground (0 = fully visible).
fn person_box(cam: &Camera, foot: Point3<f64>, height: f64, visible_from: f64) -> BBox {
    let top = cam.project(&(foot + Vector3::z() * height)).unwrap();
    let bottom = cam.project(&(foot + Vector3::z() * visible_from)).unwrap();
    let centre = cam.project(&foot).unwrap();
    let half = 0.22 * (centre.y - top.y);
    BBox { x1: centre.x - half, y1: top.y, x2: centre.x + half, y2: bottom.y }
}

fn observe(cam: &Camera, map: &SurfaceMap, b: BBox, source: FootSource) -> sitetwin_tracking::backproject::GroundPoint {
    let obs = FootObservation { pixel: b.bottom_centre(), pixel_cov: Matrix2::identity(), source, bbox: b, keypoints: None, class: "person" };
    backproject(cam, Ground::Map(map), &obs, &BackprojectConfig::default()).expect("placed")
}

#[test]
fn a_person_in_the_open_lands_on_their_feet_with_a_covariance_along_the_ray() {
    let (map, cam) = (yard(), camera());
    for foot in [Point3::new(6.0, 12.0, 0.0), Point3::new(-7.0, 30.0, 0.0), Point3::new(9.0, 40.0, 0.0)] {
        let g = observe(&cam, &map, person_box(&cam, foot, 1.75, 0.0), FootSource::BoxBottom);
        assert!((g.position - foot).norm() < 0.05, "{foot:?} → {:?}", g.position);
        assert!(g.degraded.is_none());
        let c = g.covariance;
        // Elongated along the ground track of the ray (mostly +y here), not across it, and thin in z.
        assert!(c[(1, 1)] > c[(0, 0)] && c[(2, 2)] < 0.01, "{c:?}");
    }
    let near = observe(&cam, &map, person_box(&cam, Point3::new(0.0, 10.0, 0.0), 1.75, 0.0), FootSource::BoxBottom);
    let far = observe(&cam, &map, person_box(&cam, Point3::new(0.0, 40.0, 0.0), 1.75, 0.0), FootSource::BoxBottom);
    assert!(far.covariance[(1, 1)] > 10.0 * near.covariance[(1, 1)]);
}

#[test]
fn a_person_behind_the_truck_is_not_put_on_its_roof() {
    let (map, cam) = (yard(), camera());
    // Standing 5.5 m behind the truck: from the 9 m camera the truck hides the legs up to ~1.4 m, so
    // the box's bottom edge is the truck's far top edge and its ray grazes the roof.
    let foot = Point3::new(1.0, 26.0, 0.0);
    let roof_edge = Point3::new(1.0, 20.5, 3.0);
    let hidden_to = {
        // Height on the person's vertical line where the camera's sight line over the roof edge passes.
        let c = cam.centre();
        let s = (foot.y - c.y) / (roof_edge.y - c.y);
        c.z + s * (roof_edge.z - c.z)
    };
    assert!(hidden_to > 0.5 && hidden_to < 1.5, "scene: legs hidden up to {hidden_to}");
    let b = person_box(&cam, foot, 1.75, hidden_to + 0.02);
    let g = observe(&cam, &map, b, FootSource::BoxBottom);
    assert!(g.position.z < 0.3, "placed at {:?}, on the truck", g.position);
    assert!((g.position.xy() - foot.xy()).norm() < 0.8, "{:?} vs {foot:?}", g.position);
    assert_eq!(g.degraded, Some(Degradation::UpperBody));
    // Its covariance owns up to the weaker cue.
    let open = observe(&cam, &map, person_box(&cam, Point3::new(1.0, 27.0, 0.0), 1.75, 0.0), FootSource::BoxBottom);
    assert!(g.covariance.trace() > 3.0 * open.covariance.trace());
}

#[test]
fn a_ray_that_leaves_the_map_places_nobody_without_a_fallback() {
    let (map, cam) = (yard(), camera());
    // A box high in the sky: its foot ray leaves the map and its head is above every DTM crossing.
    let b = BBox { x1: 600.0, y1: 5.0, x2: 620.0, y2: 40.0 };
    let obs = FootObservation { pixel: b.bottom_centre(), pixel_cov: Matrix2::identity(), source: FootSource::BoxBottom, bbox: b, keypoints: None, class: "person" };
    assert!(backproject(&cam, Ground::Map(&map), &obs, &BackprojectConfig::default()).is_none());
}

/// Photogrammetric ground: points about 0.33 m apart, jittered, with 3 cm of height noise, over
/// x ∈ [−20, 20], y ∈ [0, 80] (a fixed-seed generator, so the test is the same every run).
fn sparse_noisy_ground() -> SurfaceMap {
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut normal = move || {
        let (a, b) = (uniform().max(1e-12), uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let s = 0.33;
    let mut pts = Vec::new();
    for i in 0..=(40.0 / s) as usize {
        for j in 0..=(80.0 / s) as usize {
            let (jx, jy, z) = (normal() * 0.08, normal() * 0.08, normal() * 0.03);
            pts.push(Point3::new(-20.0 + i as f64 * s + jx, j as f64 * s + jy, z));
        }
    }
    SurfaceMap::build(&pts, SurfaceConfig::default()).unwrap()
}

#[test]
fn the_terrain_model_is_the_middle_of_noisy_ground_not_its_lowest_points() {
    let map = sparse_noisy_ground();
    let heights: Vec<f64> = (0..400).map(|k| map.ground_height(-15.0 + (k % 20) as f64 * 1.5, 5.0 + (k / 20) as f64 * 3.5).unwrap()).collect();
    let mean = heights.iter().sum::<f64>() / heights.len() as f64;
    // The lowest of the three or four points in a 0.5 m cell sits about 0.03 · 0.9 m under the ground.
    assert!(mean.abs() < 0.008, "mean DTM height {mean:.4} m over flat ground at z = 0");
}

#[test]
fn grazing_foot_rays_on_sparse_ground_land_at_the_feet_not_behind_them() {
    let map = sparse_noisy_ground();
    let k = Intrinsics { fx: 1400.0, fy: 1400.0, cx: 959.5, cy: 539.5, distortion: Distortion::none() };
    let cam = Camera::new(1920, 1080, k, Extrinsics::look_at(&Point3::new(0.0, -2.0, 9.0), &Point3::new(0.0, 45.0, 0.0)).unwrap()).unwrap();
    let (mut errors, mut march_off) = (Vec::new(), 0);
    for i in 0..15 {
        for j in 0..12 {
            let foot = Point3::new(-12.0 + i as f64 * 1.7, 30.0 + j as f64 * 3.3, 0.0);
            let b = person_box(&cam, foot, 1.75, 0.0);
            let (o, d) = cam.pixel_to_ray(&b.bottom_centre().into()).unwrap();
            // The paper's rule alone: a miss, or a hit more than half a metre from the feet.
            if map.march(&o, &d).hit().is_none_or(|h| (h.point - foot).xy().norm() > 0.5) {
                march_off += 1;
            }
            let g = observe(&cam, &map, b, FootSource::BoxBottom);
            assert!(g.degraded.is_none(), "{foot:?}: {:?}", g.degraded);
            errors.push((g.position - foot).xy().norm());
        }
    }
    errors.sort_by(f64::total_cmp);
    let (median, worst) = (errors[errors.len() / 2], errors[errors.len() - 1]);
    // 3 cm of ground noise at a 7–15° ray is 0.1–0.25 m along the ray for one point; the terrain
    // model averages a cell's points.
    assert!(march_off > 10, "the scene should make the march slip: only {march_off} of 180 rays did");
    assert!(median < 0.08 && worst < 0.35, "median {median:.3} m, worst {worst:.3} m ({march_off} of 180 rays slipped)");
}
