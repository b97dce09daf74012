//! The coarse-first order of `align` (`Settings::coarse_first_pairs`) when the coarse voxel cannot
//! register: the global stage then runs at the requested voxel after all, and the answer is the one
//! the usual order gives. (The order that succeeds is checked on SERC in `pairs`.)

mod common;

use nalgebra::{Point3, Rotation3, Vector3};
use sitetwin_registration::pipeline::{Settings, VoxelSize, align};

#[test]
fn a_coarse_voxel_too_large_for_the_clouds_falls_back_to_the_requested_one() {
    let dst = common::box_scene();
    let r = Rotation3::from_euler_angles(0.0, 0.0, 0.3);
    let t = Vector3::new(0.4, -0.3, 0.0);
    let src: Vec<Point3<f64>> = dst.iter().map(|p| Point3::from(r.inverse() * (p.coords - t))).collect();
    // 0.4 m on a 4 m scene; the coarse voxel (2 m) leaves fewer points than the pipeline needs.
    let usual = Settings { coarse_first_pairs: None, ..Settings::default().with_voxel(VoxelSize::Fixed(0.4)) };
    let coarse_first = Settings { coarse_first_pairs: Some(0), ..usual.clone() };
    let a = align(&src, &dst, &usual, &mut |_, _| {}).expect("registration runs");
    let b = align(&src, &dst, &coarse_first, &mut |_, _| {}).expect("registration runs");
    assert_eq!((b.convergence, b.icp_start, b.voxel), (a.convergence, a.icp_start, a.voxel));
    assert!((b.transform - a.transform).abs().max() < 1e-9, "{} vs {}", b.transform, a.transform);
    let names: Vec<&str> = b.stages.iter().map(|s| s.name).collect();
    // The deferred pass's prepare and voxel, then the whole pass at the requested voxel.
    assert_eq!(&names[..2], ["prepare", "voxel"]);
    assert_eq!(names[2..], a.stages.iter().map(|s| s.name).collect::<Vec<_>>());
    assert!(names.contains(&"match") && !names.iter().any(|n| n.starts_with("coarse_")), "{names:?}");
}

#[test]
fn coarse_first_reports_its_progress_to_the_end() {
    let dst = common::box_scene();
    let src: Vec<Point3<f64>> = dst.iter().map(|p| Point3::new(p.x + 0.05, p.y - 0.03, p.z)).collect();
    // At 0.1 m the coarse voxel (0.5 m) still registers the scene.
    let s = Settings { coarse_first_pairs: Some(0), ..Settings::default().with_voxel(VoxelSize::Fixed(0.1)) };
    let mut seen: Vec<(String, f64)> = Vec::new();
    let r = align(&src, &dst, &s, &mut |stage, f| seen.push((stage.to_string(), f))).expect("registration runs");
    assert_eq!(r.icp_start, "coarse", "{:?}", r.convergence);
    assert!(seen.windows(2).all(|w| w[1].1 >= w[0].1), "progress goes backwards: {seen:?}");
    assert_eq!(seen.last().map(|(s, f)| (s.as_str(), *f)), Some(("done", 1.0)), "{seen:?}");
    assert!(seen.iter().any(|(s, _)| s == "fpfh"), "the coarse pass's stages are reported: {seen:?}");
}
