//! A surface only the source holds must not tilt fine registration.
//!
//! The scene is the synthetic site's failure in miniature: a dense "terrestrial" source and a
//! sparse, noisier "UAV" target share a floor and two walls, and the source also holds a wall the
//! target never saw. Its lowest half metre finds the target's floor within the last stage's
//! distance, and with the kernel scaled by that distance those pairs pull one side of the source
//! down. With the kernel scaled from the residuals they are many σ out and drop.

use nalgebra::{Point3, Vector3};
use sitetwin_registration::pipeline::{Settings, VoxelSize, align};
use sitetwin_registration::pose::rotation_angle;
use sitetwin_registration::residual_scale::KernelScale;
use sitetwin_registration::rng::SplitMix64;

/// Points on a jittered grid of `step` over a `w` × `h` rectangle from `origin` along `u` and `v`,
/// with Gaussian noise of `sigma` along every axis.
fn surface(
    origin: Point3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    (w, h): (f64, f64),
    step: f64,
    sigma: f64,
    rng: &mut SplitMix64,
) -> Vec<Point3<f64>> {
    let mut normal = || {
        let a = rng.unit().max(1e-300);
        let b = rng.unit();
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    };
    let mut out = Vec::new();
    let (nu, nv) = ((w / step) as usize, (h / step) as usize);
    for i in 0..nu {
        for j in 0..nv {
            let (a, b) = ((i as f64 + 0.5) * step, (j as f64 + 0.5) * step);
            let p = origin + u * a + v * b;
            out.push(p + Vector3::new(normal(), normal(), normal()) * sigma);
        }
    }
    out
}

/// Floor 12 × 12 m and two walls 3 m high along x = 0 and y = 0; the source alone has a third
/// wall along x = 12.
fn clouds() -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
    let shared = |step: f64, sigma: f64, rng: &mut SplitMix64| {
        let mut v = surface(Point3::origin(), x, y, (12.0, 12.0), step, sigma, rng);
        v.extend(surface(Point3::origin(), y, z, (12.0, 3.0), step, sigma, rng));
        v.extend(surface(Point3::origin(), x, z, (12.0, 3.0), step, sigma, rng));
        v
    };
    let mut rng = SplitMix64(11);
    let mut source = shared(0.06, 0.003, &mut rng);
    source.extend(surface(Point3::new(12.0, 0.0, 0.0), y, z, (12.0, 3.0), 0.06, 0.003, &mut rng));
    let target = shared(0.25, 0.02, &mut rng);
    (source, target)
}

/// Rotation error (degrees) of ICP alone from the true pose, the schedule 4 → ½ voxel of 1 m.
fn tilt_after_icp(kernel: KernelScale) -> f64 {
    let (source, target) = clouds();
    let settings = Settings { global: false, icp_kernel_scale: kernel, ..Settings::default().with_voxel(VoxelSize::Fixed(1.0)) };
    let r = align(&source, &target, &settings, &mut |_, _| {}).expect("the scene registers");
    rotation_angle(&r.transform.fixed_view::<3, 3>(0, 0).into_owned()).to_degrees()
}

#[test]
fn a_wall_only_the_source_holds_does_not_tilt_it() {
    let fixed = tilt_after_icp(KernelScale::Distance);
    let adaptive = tilt_after_icp(KernelScale::default());
    eprintln!("tilt after ICP: distance-scaled kernel {fixed:.4}°, adaptive {adaptive:.4}°");
    // The scene does show the effect: the distance-scaled kernel leaves the source tilted (0.121°
    // when this was written) ...
    assert!(fixed > 0.08, "distance-scaled kernel: {fixed}°");
    // ... and the residual-scaled one does not (0.021°: 4 mm across the floor, the target's noise).
    assert!(adaptive < 0.05 && adaptive < fixed / 2.0, "adaptive kernel: {adaptive}° (distance-scaled: {fixed}°)");
}

#[test]
fn a_kernel_of_no_sigmas_is_refused() {
    let (source, target) = clouds();
    for sigmas in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let settings = Settings { global: false, icp_kernel_scale: KernelScale::Adaptive { sigmas }, ..Settings::default().with_voxel(VoxelSize::Fixed(1.0)) };
        let r = align(&source, &target, &settings, &mut |_, _| {});
        assert!(matches!(r, Err(sitetwin_registration::RegistrationError::InvalidParameter(_))), "sigmas {sigmas}: {:?}", r.map(|r| r.convergence));
    }
}
