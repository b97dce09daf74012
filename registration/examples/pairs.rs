//! Runs the pipeline on the shared registration pairs and prints pose errors and stage times.
//!
//! `cargo run --release -p sitetwin-registration --example pairs [-- NAME VOXEL]`
#[path = "../tests/common/mod.rs"]
mod common;

use nalgebra::Vector3;
use sitetwin_registration::pipeline::{align, centroid, Settings, VoxelSize};
use sitetwin_registration::pose::{pose_error, Prior};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let pairs: Vec<(String, f64)> = if args.len() >= 3 {
        vec![(args[1].clone(), args[2].parse().expect("voxel"))]
    } else {
        vec![("kitti_velodyne".into(), 0.5), ("3dmatch_indoor".into(), 0.05), ("bunny".into(), 0.005), ("serc_als_to_uls".into(), 0.5)]
    };
    for (name, voxel) in pairs {
        let Some(p) = common::pair(&name) else { continue };
        let c = centroid(&p.source);
        let starts = [("identity", None), ("perturbed", Some(common::perturbed_start(&p, 10.0, 2.0, Vector3::new(3.0, -4.0, 0.0)))), ("from_gt", Some(p.gt))];
        for (label, init) in starts {
            if label == "from_gt" && std::env::var("FROM_GT").is_err() {
                continue;
            }
            let mut s = Settings::default().with_voxel(VoxelSize::Fixed(voxel));
            if let Ok(v) = std::env::var("ICP_D") {
                s.icp_distances_voxels = v.split(',').map(|x| x.parse().unwrap()).collect();
            }
            if label == "from_gt" {
                s.global = false;
            }
            if let Some(i) = init {
                s = s.with_init(i).with_prior(Prior::new(11.0, 6.0));
            }
            let t0 = std::time::Instant::now();
            let r = align(&p.source, &p.target, &s, &mut |_, _| {});
            let secs = t0.elapsed().as_secs_f64();
            match r {
                Ok(r) => {
                    let (a, d) = pose_error(&p.gt, &r.transform, &c);
                    let st: Vec<String> = r.stages.iter().map(|s| format!("{}={:.3}{:?}", s.name, s.seconds, s.points)).collect();
                    println!(
                        "{name:16} {label:9} rot {a:7.3}° trans {d:8.4} m  {:?} start={} fit@v={:.3} total {secs:.2}s  global={:?}\n    {}",
                        r.convergence,
                        r.icp_start,
                        r.evaluations[0].fitness,
                        r.global.as_ref().map(|g| (g.correspondences, g.iterations, g.inlier_correspondences, (g.fitness * 1000.0).round() / 1000.0)),
                        st.join(" ")
                    );
                    let ic: Vec<String> = r.icp.iter().map(|s| format!("d={:.3}:{}it{} fit {:.3}", s.distance, s.iterations, if s.converged { "" } else { "!" }, s.fitness)).collect();
                    println!("    icp {}  cond {:.2e}", ic.join(" "), r.conditioning);
                    if std::env::var("FROM_GT").is_ok() {
                        let tree = sitetwin_registration::search::KdTree::new(&p.target);
                        let th = [voxel * 0.2, voxel * 0.5, voxel];
                        for (lab, t) in [("gt", p.gt), ("ours", r.transform)] {
                            let e = sitetwin_registration::metrics::evaluate_thresholds(&p.source, &tree, &t, &th);
                            let s: Vec<String> = e.iter().map(|e| format!("d={:.4} fit {:.4} rmse {:.5}", e.threshold, e.fitness, e.inlier_rmse)).collect();
                            println!("    at {lab:4}: {}", s.join(" | "));
                        }
                    }
                }
                Err(e) => println!("{name:16} {label:9} error: {e}"),
            }
        }
    }
}
