//! Registers two cloud files with the pipeline and prints the pose error against a ground-truth
//! matrix, split into its east/north/up parts, with the stage table: the loop for tuning the fine
//! registration on the synthetic site, where the CLI alone cannot say how far off an answer is.
//!
//! `cargo run --release -p sitetwin-registration --example register_files -- SOURCE TARGET GT.txt [VOXEL]`
//!
//! The prior is 10° / 10 m (the synthetic site's GPS-level start); `SITETWIN_FINE=points` or
//! `SITETWIN_FINE=map:CELL` overrides the automatic choice of fine target.

use std::path::Path;
use std::time::Instant;

use sitetwin_registration::fine::FineTarget;
use sitetwin_registration::io::read_file;
use sitetwin_registration::pipeline::{align, centroid, Settings, VoxelSize};
use sitetwin_registration::pose::{parse_matrix4, pose_error, transform_point, Prior};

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
    let t1 = Instant::now();
    let r = align(&source.points, &target.points, &settings, &mut |_, _| {}).unwrap_or_else(|e| fail(&e.to_string()));
    let secs = t1.elapsed().as_secs_f64();
    let c = centroid(&source.points);
    let (angle, dist) = pose_error(&gt, &r.transform, &c);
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
}

fn fail(msg: &str) -> ! {
    eprintln!("register_files: {msg}");
    std::process::exit(2);
}
