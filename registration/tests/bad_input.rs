//! Bad input never panics and never returns a silently wrong "converged".

mod common;

use nalgebra::{Point3, Rotation3, Vector3};
use sitetwin_registration::pipeline::{align, Settings, VoxelSize};
use sitetwin_registration::{Convergence, RegistrationError};

fn run(src: &[Point3<f64>], dst: &[Point3<f64>], s: &Settings) -> Result<Convergence, RegistrationError> {
    align(src, dst, s, &mut |_, _| {}).map(|r| r.convergence)
}

#[test]
fn empty_and_tiny_clouds_are_errors() {
    let s = Settings::default();
    let one = vec![Point3::new(1.0, 2.0, 3.0)];
    assert!(matches!(run(&[], &common::box_scene(), &s), Err(RegistrationError::InvalidInput(_))));
    assert!(matches!(run(&common::box_scene(), &[], &s), Err(RegistrationError::InvalidInput(_))));
    assert!(matches!(run(&one, &common::box_scene(), &s), Err(RegistrationError::InvalidInput(_))));
}

#[test]
fn identical_points_and_nans_are_errors() {
    let s = Settings::default();
    let same = vec![Point3::new(1.0, 2.0, 3.0); 100];
    let e = run(&same, &common::box_scene(), &s).unwrap_err();
    assert!(e.to_string().contains("identical"), "{e}");
    let mut nan = common::box_scene();
    nan[17].y = f64::NAN;
    let e = run(&nan, &common::box_scene(), &s).unwrap_err();
    assert!(e.to_string().contains("non-finite"), "{e}");
}

#[test]
fn a_voxel_larger_than_the_cloud_is_an_error() {
    let s = Settings::default().with_voxel(VoxelSize::Fixed(100.0));
    let e = run(&common::box_scene(), &common::box_scene(), &s).unwrap_err();
    assert!(matches!(e, RegistrationError::InvalidParameter(_)) && e.to_string().contains("smaller voxel"), "{e}");
    for bad in [0.0, -1.0, f64::NAN] {
        assert!(run(&common::box_scene(), &common::box_scene(), &Settings::default().with_voxel(VoxelSize::Fixed(bad))).is_err());
    }
}

#[test]
fn coplanar_clouds_are_not_converged() {
    // A flat, featureless plane: sliding along it changes nothing, so no answer can be trusted.
    let plane: Vec<Point3<f64>> = (0..2500).map(|i| Point3::new((i % 50) as f64 * 0.1, (i / 50) as f64 * 0.1, 0.0)).collect();
    let shifted: Vec<Point3<f64>> = plane.iter().map(|p| p + Vector3::new(0.33, 0.21, 0.0)).collect();
    let c = run(&shifted, &plane, &Settings::default().with_voxel(VoxelSize::Fixed(0.2))).unwrap();
    assert_eq!(c, Convergence::Degenerate);
}

#[test]
fn collinear_clouds_do_not_panic() {
    let line: Vec<Point3<f64>> = (0..500).map(|i| Point3::new(i as f64 * 0.01, 0.0, 0.0)).collect();
    let r = run(&line, &line, &Settings::default().with_voxel(VoxelSize::Fixed(0.05)));
    assert!(!matches!(r, Ok(Convergence::Converged)), "{r:?}");
}

#[test]
fn mismatched_units_are_not_converged() {
    // The same scene in millimetres against metres: nothing overlaps at any sensible threshold.
    let m = common::box_scene();
    let mm: Vec<Point3<f64>> = m.iter().map(|p| Point3::from(p.coords * 1000.0)).collect();
    let r = run(&mm, &m, &Settings::default());
    assert!(!matches!(r, Ok(Convergence::Converged)), "{r:?}");
}

#[test]
fn a_known_small_perturbation_is_undone_by_icp() {
    // ICP alone (no global stage) from a 3° / 0.3 m perturbation of a fully constrained scene.
    let dst = common::box_scene();
    let r = Rotation3::from_euler_angles(0.01, -0.02, 3f64.to_radians());
    let t = Vector3::new(0.2, -0.15, 0.1);
    // Source = inverse-perturbed target, so the true transform is (r, t).
    let src: Vec<Point3<f64>> = dst.iter().map(|p| Point3::from(r.inverse() * (p.coords - t))).collect();
    let s = Settings { global: false, ..Settings::default().with_voxel(VoxelSize::Fixed(0.1)) };
    let res = align(&src, &dst, &s, &mut |_, _| {}).unwrap();
    assert!(res.convergence.is_converged(), "{:?}", res.convergence);
    let rot = res.transform.fixed_view::<3, 3>(0, 0).into_owned();
    let err_rot = sitetwin_registration::pose::rotation_angle(&(r.matrix().transpose() * rot)).to_degrees();
    let err_t = (res.transform.fixed_view::<3, 1>(0, 3) - t).norm();
    assert!(err_rot < 0.01 && err_t < 1e-3, "{err_rot}° {err_t} m");
}
