//! Times feature matching (the pipeline's `match` stage) on a shared registration pair, ungated and
//! gated by the perturbed start's prior as `pairs` sets it up, each the median of `--runs` runs
//! (default 15), with the process's CPU seconds per run, the number of correspondences and a hash
//! of them: a faster matcher must print the same count and hash; and how many of them are true
//! (within 1.5 voxels under the ground truth: RANSAC has nothing to build on when none are). `--start identity` matches from
//! the pair's own coordinates instead (the synthetic stations, whose truth is not exactly rigid);
//! `SITETWIN_SHARED_DATA=DIR` reads the pair from `DIR/registration/NAME`.
//!
//! `cargo run --release -p sitetwin-registration --example bench_match -- --pair 3dmatch_indoor --voxel 0.05`
//!
//! The large case, a synthetic TLS station against the UAV cloud at 0.1 m (`sitetwin synth --seed 1
//! --scale small`, then `DIR/registration/synth_tls0/{source,target}.laz` linked to `tls0.laz` and
//! `uav_utm.laz`, `gt_source_to_target.txt` to `gt_tls0_to_uav_utm.txt`):
//! `... --example bench_match -- --pair synth_tls0 --voxel 0.1 --start identity --runs 3`
#[path = "bench_common/mod.rs"]
mod bench_common;
#[path = "../tests/common/mod.rs"]
mod common;

use bench_common::{arg, pair_voxel_runs, timed};
use nalgebra::{Matrix4, Point3, Vector3};
use sitetwin_registration::correspondence::matching::Gate;
use sitetwin_registration::correspondence::{MatchParams, match_features};
use sitetwin_registration::features::{FpfhParams, compute_fpfh};
use sitetwin_registration::normals::{NormalParams, Orientation, estimate_normals_with};
use sitetwin_registration::pipeline::centroid;
use sitetwin_registration::pose::{Prior, transform_point};
use sitetwin_registration::search::Neighbourhoods;
use sitetwin_registration::voxel::voxel_downsample;
use std::hash::{DefaultHasher, Hash, Hasher};

fn main() {
    let (name, voxel, runs) = pair_voxel_runs(15);
    let Some(pair) = common::pair(&name) else { return };
    let init = match arg("--start", "perturbed").as_str() {
        "identity" => Matrix4::identity(),
        "perturbed" => common::perturbed_start(&pair, 10.0, 2.0, Vector3::new(3.0, -4.0, 0.0)),
        other => panic!("--start {other}: identity or perturbed"),
    };
    let origin = centroid(&pair.target);
    let src: Vec<Point3<f64>> = pair.source.iter().map(|p| Point3::from(transform_point(&init, p) - origin)).collect();
    let dst: Vec<Point3<f64>> = pair.target.iter().map(|p| Point3::from(p - origin)).collect();
    let np = NormalParams { radius: 2.0 * voxel, max_nn: 30, orientation: Orientation::AboveCentroid };
    let fp = FpfhParams { radius: 5.0 * voxel, max_nn: 100 };
    let features = |cloud: &[Point3<f64>]| {
        let down = voxel_downsample(cloud, voxel).expect("voxel");
        let nb = Neighbourhoods::new(&down, fp.radius, fp.max_nn).expect("search");
        let normals = estimate_normals_with(&down, &nb, &np).expect("normals");
        let f = compute_fpfh(&down, &normals, &nb, &fp).expect("fpfh");
        (down, f)
    };
    let ((src_down, src_f), (dst_down, dst_f)) = (features(&src), features(&dst));
    let prior = Prior::new(10.5, 5.5);
    let gate = Gate { prior: &prior, source: &src_down, target: &dst_down, centroid: centroid(&src) };
    let mp = MatchParams { gate_margin: 2.0 * voxel, ..MatchParams::default() };
    // The truth in the local frame, to count the correspondences RANSAC could build on (within its
    // inlier distance, 1.5 voxels, of each other once the source is where the truth puts it).
    let truth = pair.gt * init.try_inverse().expect("invertible start");
    let true_match = |&(s, t): &(usize, usize)| (transform_point(&truth, &(src_down[s] + origin.coords)) - origin.coords - dst_down[t]).norm() <= 1.5 * voxel;
    println!("{name} voxel {voxel}: {} x {} descriptors; wall median of {runs} / CPU per run, seconds:", src_f.len(), dst_f.len());
    for (label, gate) in [("ungated", None), ("gated", Some(&gate))] {
        let corr = match_features(&src_f, &dst_f, &mp, gate);
        let mut h = DefaultHasher::new();
        corr.hash(&mut h);
        let (wall, cpu) = timed(runs, || {
            std::hint::black_box(match_features(&src_f, &dst_f, &mp, gate));
        });
        let right = corr.iter().filter(|c| true_match(c)).count();
        println!("  {label:8} {wall:.4} / {cpu:.4}  {} correspondences ({right} true), hash {:016x}", corr.len(), h.finish());
    }
}
