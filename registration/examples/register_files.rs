//! Registers two cloud files with the pipeline and prints the pose error against a ground-truth
//! matrix, split into its east/north/up parts, with the stage table: the loop for tuning the fine
//! registration on the synthetic site, where the CLI alone cannot say how far off an answer is.
//!
//! `cargo run --release -p sitetwin-registration --example register_files -- SOURCE TARGET GT.txt [VOXEL]`
//!
//! The prior is 10° / 10 m (the synthetic site's GPS-level start); `SITETWIN_FINE=points` or
//! `SITETWIN_FINE=map:CELL` overrides the automatic choice of fine target, `SITETWIN_KERNEL=distance`
//! (the kernel scaled by the correspondence distance) or `SITETWIN_KERNEL=SIGMAS` (adaptive, that many
//! robust σ) the kernel's scale.

use std::path::Path;
use std::time::Instant;

use sitetwin_registration::fine::FineTarget;
use sitetwin_registration::io::read_file;
use sitetwin_registration::metrics::evaluate_thresholds;
use sitetwin_registration::pipeline::{align, centroid, Settings, VoxelSize};
use sitetwin_registration::residual_scale::KernelScale;
use sitetwin_registration::pose::{orthonormalise, parse_matrix4, pose_error, transform_point, Prior};
use sitetwin_registration::search::KdTree;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: register_files SOURCE TARGET GT.txt [VOXEL]");
        std::process::exit(2);
    }
    let t0 = Instant::now();
    let (source, _) = read_file(Path::new(&args[1])).unwrap_or_else(|e| fail(&e.to_string()));
    let (target, _) = read_file(Path::new(&args[2])).unwrap_or_else(|e| fail(&e.to_string()));
    let gt_text = std::fs::read_to_string(&args[3]).unwrap_or_else(|e| fail(&e.to_string()));
    let gt = parse_matrix4(&gt_text).unwrap_or_else(|e| fail(&e.to_string()));
    println!("loaded {} + {} points in {:.1} s", source.len(), target.len(), t0.elapsed().as_secs_f64());
    let mut settings = Settings::default().with_prior(Prior::new(10.0, 10.0));
    if let Some(v) = args.get(4) {
        settings = settings.with_voxel(VoxelSize::Fixed(v.parse().unwrap_or_else(|_| fail("VOXEL must be a number"))));
    }
    match std::env::var("SITETWIN_FINE").as_deref() {
        Ok("points") => settings.fine = FineTarget::Points,
        Ok(v) if v.starts_with("map:") => settings.fine = FineTarget::PlaneMap(v[4..].parse().unwrap_or_else(|_| fail("map:CELL needs a number"))),
        _ => {}
    }
    match std::env::var("SITETWIN_KERNEL").as_deref() {
        Ok("distance") => settings.icp_kernel_scale = KernelScale::Distance,
        Ok(v) => settings.icp_kernel_scale = KernelScale::Adaptive { sigmas: v.parse().unwrap_or_else(|_| fail("SITETWIN_KERNEL must be `distance` or a number")) },
        Err(_) => {}
    }
    let t1 = Instant::now();
    let r = align(&source.points, &target.points, &settings, &mut |_, _| {}).unwrap_or_else(|e| fail(&e.to_string()));
    let secs = t1.elapsed().as_secs_f64();
    let c = centroid(&source.points);
    // A ground truth between two UTM files may carry the grid's scale factor (0.99985 on the
    // synthetic paper site), which no rigid answer has and which the trace-based angle reads as a
    // rotation of ~1.2°: the angle is measured against the truth's nearest rotation.
    let scale = gt.fixed_view::<3, 3>(0, 0).determinant().cbrt();
    // The centroid's displacement is measured with the truth as given (orthonormalising it about
    // the UTM origin would move the centroid by hundreds of metres).
    let (angle, _) = pose_error(&orthonormalise(&gt), &r.transform, &c);
    let (raw_angle, dist) = pose_error(&gt, &r.transform, &c);
    println!("truth's scale {scale:.6}; rotation against the unscaled truth {raw_angle:.4}°");
    println!("transform {:?}", r.transform.row_iter().map(|row| row.iter().copied().collect::<Vec<f64>>()).collect::<Vec<_>>());
    let off = transform_point(&r.transform, &c) - transform_point(&gt, &c);
    println!(
        "voxel {:.3} m  {:?}  start {}  rotation {angle:.5}°  centroid {:.4} m (E {:+.4} N {:+.4} U {:+.4})  {secs:.1} s after loading",
        r.voxel, r.convergence, r.icp_start, dist, off.x, off.y, off.z
    );
    for s in &r.stages {
        println!("  {:<18} {:>9.3} s  {:?}", s.name, s.seconds, s.points);
    }
    for s in &r.icp {
        println!("  icp d={:.3} m: {} it{} fitness {:.4} rmse {:.4}", s.distance, s.iterations, if s.converged { "" } else { " (cap)" }, s.fitness, s.inlier_rmse);
    }
    for e in &r.evaluations {
        println!("  at {:.3} m: fitness {:.4} rmse {:.4}", e.threshold, e.fitness, e.inlier_rmse);
    }
    // The same measure at the ground truth: an answer that fits the data better than the truth
    // does says more about the data (or the truth) than about the registration.
    if std::env::var("SITETWIN_AT_GT").is_ok() {
        let tree = KdTree::new(&target.points);
        let th = [0.05, 0.1, 0.25, r.voxel];
        for (label, t) in [("truth", gt), ("answer", r.transform)] {
            let e = evaluate_thresholds(&source.points, &tree, &t, &th);
            let cells: Vec<String> = e.iter().map(|e| format!("{:.3} m: {:.4} / {:.4}", e.threshold, e.fitness, e.inlier_rmse)).collect();
            println!("  {label:<6} fitness / rmse at {}", cells.join(", "));
        }
    }
}

fn fail(msg: &str) -> ! {
    eprintln!("register_files: {msg}");
    std::process::exit(2);
}
