//! Times the whole pipeline ([`align`]) on a shared registration pair from the identity and the
//! perturbed start (as `pairs` and `scripts/reg_compare.py` set them up: 10° yaw, 2° tilt, 5 m,
//! prior 10.5° / 5.5 m), `--runs` times each (default 9): per start the pose error, the median wall
//! seconds of each stage and of the whole run, and the process's CPU seconds per run (from
//! /proc/self/stat; on a machine busy with other work it moves much less than the wall time). A
//! hash of the transform's bits says whether a change kept the answer bit for bit.
//!
//! `cargo run --release -p sitetwin-registration --example bench_align -- --pair 3dmatch_indoor --voxel 0.05`
#[path = "bench_common/mod.rs"]
mod bench_common;
#[path = "../tests/common/mod.rs"]
mod common;

use std::collections::BTreeMap;
use std::hash::{DefaultHasher, Hash, Hasher};
use std::time::Instant;

use bench_common::{cpu_seconds, median, pair_voxel_runs};
use nalgebra::Vector3;
use sitetwin_registration::pipeline::{Settings, VoxelSize, align, centroid};
use sitetwin_registration::pose::{Prior, pose_error};

fn main() {
    let (name, voxel, runs) = pair_voxel_runs(9);
    let Some(pair) = common::pair(&name) else { return };
    let c = centroid(&pair.source);
    let perturbed = common::perturbed_start(&pair, 10.0, 2.0, Vector3::new(3.0, -4.0, 0.0));
    for (label, init) in [("identity", None), ("perturbed", Some(perturbed))] {
        let mut settings = Settings::default().with_voxel(VoxelSize::Fixed(voxel));
        if let Some(init) = init {
            settings = settings.with_init(init).with_prior(Prior::new(10.5, 5.5));
        }
        let mut stages: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
        let mut totals = Vec::new();
        let mut outcome = String::new();
        let cpu = cpu_seconds();
        for _ in 0..runs {
            let start = Instant::now();
            let r = match align(&pair.source, &pair.target, &settings, &mut |_, _| {}) {
                Ok(r) => r,
                Err(e) => {
                    println!("{name} {label}: {e}");
                    return;
                }
            };
            totals.push(start.elapsed().as_secs_f64());
            let mut run: BTreeMap<&'static str, f64> = BTreeMap::new();
            for s in &r.stages {
                *run.entry(s.name).or_default() += s.seconds;
            }
            for (stage, secs) in run {
                stages.entry(stage).or_default().push(secs);
            }
            let (deg, m) = pose_error(&pair.gt, &r.transform, &c);
            let iterations: Vec<String> = r.icp.iter().map(|s| s.iterations.to_string()).collect();
            let mut bits = DefaultHasher::new();
            r.transform.iter().for_each(|v| v.to_bits().hash(&mut bits));
            outcome = format!(
                "{:?} {deg:.3}° {m:.4} m, start {}, ICP iterations {}, transform hash {:016x}",
                r.convergence,
                r.icp_start,
                iterations.join("+"),
                bits.finish()
            );
        }
        let cpu = (cpu_seconds() - cpu) / runs as f64;
        let per_stage: Vec<String> = stages.into_iter().map(|(s, v)| format!("{s}={:.4}", median(v))).collect();
        println!("{name} {voxel} {label:9} {outcome}");
        println!("    wall median {:.4} s, CPU {cpu:.4} s per run of {runs}; stages {}", median(totals), per_stage.join(" "));
    }
}
