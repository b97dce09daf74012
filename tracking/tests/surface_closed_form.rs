//! `tracking::surface` against closed-form geometry: a plane z = 1 of points at 5 cm spacing and a
//! 3 × 2.5 × 3 m box (a truck) standing on it.

use nalgebra::{Point3, Vector3};
use sitetwin_tracking::surface::{RayOutcome, SurfaceConfig, SurfaceMap};

const H: f64 = 1.0;
const S: f64 = 0.05;

fn plane(half: f64) -> Vec<Point3<f64>> {
    let n = (2.0 * half / S).round() as i64;
    let mut pts = Vec::new();
    for i in 0..=n {
        for j in 0..=n {
            pts.push(Point3::new(-half + i as f64 * S, -half + j as f64 * S, H));
        }
    }
    pts
}

/// Box x ∈ [2, 5], y ∈ [−1.25, 1.25], z ∈ [H, H + 3]: top and four walls.
fn truck() -> Vec<Point3<f64>> {
    let (x0, x1, y0, y1, z0, z1) = (2.0, 5.0, -1.25, 1.25, H, H + 3.0);
    let steps = |a: f64, b: f64| -> Vec<f64> { (0..=((b - a) / S).round() as i64).map(|k| a + k as f64 * S).collect() };
    let mut pts = Vec::new();
    for &x in &steps(x0, x1) {
        for &y in &steps(y0, y1) {
            pts.push(Point3::new(x, y, z1));
        }
        for &z in &steps(z0, z1) {
            pts.push(Point3::new(x, y0, z));
            pts.push(Point3::new(x, y1, z));
        }
    }
    for &y in &steps(y0, y1) {
        for &z in &steps(z0, z1) {
            pts.push(Point3::new(x0, y, z));
            pts.push(Point3::new(x1, y, z));
        }
    }
    pts
}

fn site() -> SurfaceMap {
    // The plane under the box is left out, as the map would have it (nobody sees under a truck).
    let mut pts: Vec<Point3<f64>> = plane(10.0).into_iter().filter(|p| !(p.x > 2.01 && p.x < 4.99 && p.y.abs() < 1.24)).collect();
    pts.extend(truck());
    SurfaceMap::build(&pts, SurfaceConfig::default()).unwrap()
}

fn hit(outcome: RayOutcome) -> sitetwin_tracking::surface::RayHit {
    match outcome {
        RayOutcome::Hit(h) => h,
        other => panic!("expected a hit, got {other:?}"),
    }
}

#[test]
fn plane_hits_are_within_a_centimetre_at_every_angle_down_to_grazing() {
    let map = SurfaceMap::build(&plane(10.0), SurfaceConfig::default()).unwrap();
    let mut worst: f64 = 0.0;
    for (k, elev) in [10.0f64, 15.0, 20.0, 30.0, 45.0, 60.0, 75.0, 89.0].iter().enumerate() {
        for az in 0..6 {
            let az = (az as f64 * 60.0 + k as f64 * 7.0).to_radians();
            let e = elev.to_radians();
            let d = Vector3::new(e.cos() * az.cos(), e.cos() * az.sin(), -e.sin());
            let height = 1.0; // metres above the plane: a grazing ray still lands inside the plane
            let o = Point3::new(-0.3 * az.cos(), 0.2 * az.sin(), H + height);
            let expected = o + d * (height / e.sin());
            let h = hit(map.march(&o, &d));
            let err = (h.point - expected).norm();
            worst = worst.max(err);
            assert!(err < 0.01, "elevation {elev}°: hit {:?} expected {expected:?} ({err:.4} m)", h.point);
            assert!(h.normal.z > 0.999 && h.planarity > 0.9, "{:?} {}", h.normal, h.planarity);
            assert!(h.coarse_range <= h.range + 1e-9, "the paper rule stops before the surface");
        }
    }
    eprintln!("plane: worst hit error {worst:.5} m");
}

#[test]
fn truck_top_and_wall_hits_have_the_right_normals() {
    let map = site();
    let top = hit(map.march(&Point3::new(-4.0, 0.5, 9.0), &(Point3::new(3.5, 0.0, H + 3.0) - Point3::new(-4.0, 0.5, 9.0))));
    assert!((top.point.z - (H + 3.0)).abs() < 0.01 && top.normal.z > 0.99, "{top:?}");
    let wall = hit(map.march(&Point3::new(-8.0, 0.3, H + 1.5), &Vector3::new(1.0, 0.0, 0.0)));
    assert!((wall.point.x - 2.0).abs() < 0.01, "{wall:?}");
    assert!(wall.normal.x < -0.99 && wall.normal.z.abs() < 0.05, "{wall:?}");
}

#[test]
fn march_from_looks_past_the_truck_to_the_plane_behind_it() {
    let map = site();
    let o = Point3::new(-8.0, 0.0, H + 2.0);
    let d = (Point3::new(8.0, 0.0, H) - o).normalize();
    let tau = map.config().hit_threshold;
    let first = hit(map.march(&o, &d));
    assert!((first.point.x - 2.0).abs() < 0.02, "first hit is the near wall: {first:?}");
    let mut h = first;
    for _ in 0..4 {
        let from = h.range + 2.0 * tau / h.normal.dot(&d).abs().max(0.05);
        h = hit(map.march_from(&o, &d, from));
        if h.point.x > 5.5 {
            break;
        }
    }
    let expected = Point3::new(8.0, 0.0, H);
    assert!((h.point - expected).norm() < 0.01, "behind the truck: {h:?}");
    assert!(h.normal.z > 0.99);
}

#[test]
fn rays_leaving_entering_and_invalid() {
    let map = site();
    let up = map.march(&Point3::new(0.0, 0.0, H + 2.0), &Vector3::new(0.3, 0.0, 1.0));
    assert!(matches!(up, RayOutcome::LeftMap { range } if range > 0.0), "{up:?}");
    assert_eq!(map.march(&Point3::new(0.0, 0.0, 50.0), &Vector3::new(0.0, 0.0, 1.0)), RayOutcome::StartsOutside);
    // From outside the bounds, entering them: still hits.
    let o = Point3::new(-30.0, 1.0, 10.0);
    let h = hit(map.march(&o, &(Point3::new(0.0, 1.0, H) - o)));
    assert!((h.point - Point3::new(0.0, 1.0, H)).norm() < 0.01, "{h:?}");
    // Range limit.
    let short = SurfaceMap::build(&plane(3.0), SurfaceConfig::default().with_max_range(2.0)).unwrap();
    assert_eq!(short.march(&Point3::new(0.0, 0.0, H + 2.5), &Vector3::new(0.0, 0.0, -1.0)), RayOutcome::OutOfRange);
    for d in [Vector3::zeros(), Vector3::new(f64::NAN, 0.0, -1.0), Vector3::new(f64::INFINITY, 0.0, 0.0)] {
        assert_eq!(map.march(&Point3::new(0.0, 0.0, 3.0), &d), RayOutcome::InvalidRay);
        assert_eq!(map.march_reference(&Point3::new(0.0, 0.0, 3.0), &d), RayOutcome::InvalidRay);
    }
    assert_eq!(map.march(&Point3::new(f64::NAN, 0.0, 3.0), &Vector3::z()), RayOutcome::InvalidRay);
}

#[test]
fn ground_under_the_truck_is_the_plane_not_its_roof() {
    let map = site();
    for (x, y) in [(3.5, 0.0), (2.2, 1.0), (4.8, -1.1), (-5.0, 3.0), (9.0, -9.0)] {
        let g = map.ground_height(x, y).unwrap_or_else(|| panic!("no ground at {x}, {y}"));
        assert!((g - H).abs() < 0.05, "ground at ({x}, {y}) = {g}");
    }
    assert_eq!(map.ground_height(50.0, 0.0), None);
    assert_eq!(map.ground_height(f64::NAN, 0.0), None);
    let (n, planarity) = map.normal_at(&Point3::new(-3.0, 2.0, H)).unwrap();
    assert!(n.z > 0.999 && planarity > 0.9);
    assert!(map.normal_at(&Point3::new(-3.0, 2.0, H + 5.0)).is_none());
}

#[test]
fn bad_input_is_refused_with_a_message() {
    let err = |r: Result<SurfaceMap, sitetwin_tracking::TrackingError>| r.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(err(SurfaceMap::build(&[], SurfaceConfig::default())).contains("no points"));
    let mut pts = plane(1.0);
    pts[7].y = f64::NAN;
    assert!(err(SurfaceMap::build(&pts, SurfaceConfig::default())).contains("not finite"));
    let good = plane(1.0);
    let d = SurfaceConfig::default();
    for bad in [
        d.with_hit_threshold(0.0),
        d.with_hit_threshold(-0.1),
        d.with_hit_threshold(f64::NAN),
        SurfaceConfig { hit_threshold: 1e9, ..d },
        d.with_voxel(f64::INFINITY),
        d.with_voxel(0.001),
        d.with_max_range(-1.0),
        d.with_normal_radius(0.0),
        d.with_ground_cell(1e6),
    ] {
        let e = err(SurfaceMap::build(&good, bad));
        assert!(e.contains("surface config"), "{bad:?}: {e:?}");
    }
    // Bounds far too large for the voxel.
    let far = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1e6, 1e6, 1e3)];
    assert!(err(SurfaceMap::build(&far, d)).contains("too many"));
}

#[test]
fn fast_and_reference_paths_agree() {
    let map = site();
    let origins = [Point3::new(-8.0, -7.0, 9.0), Point3::new(9.0, 8.0, 10.0), Point3::new(-9.0, 6.0, 8.0), Point3::new(0.0, -9.0, 3.0)];
    // Coarse: the paper-rule points (before refinement). Refined: on smooth surfaces (planarity
    // ≥ 0.9 on both paths) — at the box's edges the cube-block planes and the reference's
    // sphere-neighbourhood planes differ (both are fits across an edge), which is the one
    // systematic difference after refinement, reported but not asserted.
    let (mut n, mut coarse_agree, mut hits, mut smooth, mut smooth_agree, mut all_agree) = (0, 0, 0, 0, 0, 0);
    let mut worst_lag: f64 = 0.0;
    for (k, o) in origins.iter().enumerate() {
        for i in 0..15 {
            for j in 0..15 {
                let target = Point3::new(-9.5 + i as f64 * 1.3 + 0.1 * k as f64, -9.5 + j as f64 * 1.3, H + 0.5 * ((i + j) % 3) as f64);
                let d = target - o;
                let (a, b) = (map.march(o, &d), map.march_reference(o, &d));
                n += 1;
                match (a, b) {
                    (RayOutcome::Hit(a), RayOutcome::Hit(b)) => {
                        hits += 1;
                        worst_lag = worst_lag.max(b.coarse_range - a.coarse_range);
                        assert!(b.coarse_range >= a.coarse_range - 1e-6, "the exact first range cannot be after the traced one");
                        coarse_agree += usize::from((b.coarse_range - a.coarse_range).abs() < 0.02);
                        all_agree += usize::from((a.point - b.point).norm() < 0.02);
                        if a.planarity >= 0.9 && b.planarity >= 0.9 {
                            smooth += 1;
                            smooth_agree += usize::from((a.point - b.point).norm() < 0.02);
                        }
                    }
                    (a, b) if std::mem::discriminant(&a) == std::mem::discriminant(&b) => {
                        coarse_agree += 1;
                        all_agree += 1;
                    }
                    _ => {}
                }
            }
        }
    }
    eprintln!("coarse agreement {coarse_agree}/{n} ({hits} hits, worst lag {worst_lag:.4} m); refined {all_agree}/{n}, on smooth hits {smooth_agree}/{smooth}");
    assert!(hits > n / 2);
    assert!(coarse_agree as f64 >= 0.99 * n as f64, "{coarse_agree}/{n}");
    assert!(smooth_agree as f64 >= 0.99 * smooth as f64, "{smooth_agree}/{smooth}");
    assert!(all_agree as f64 >= 0.97 * n as f64, "{all_agree}/{n}");
}
