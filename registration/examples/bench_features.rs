//! Times the global stage's feature work on a shared registration pair: the shared neighbour search
//! (column grid, and the k-d tree for comparison), normals and FPFH, each the median of `--runs`
//! runs (default 15) on both downsampled clouds, and the process's CPU seconds per run (from
//! /proc/self/stat, summed over all runs): on a machine busy with other work the CPU time moves
//! much less than the wall time. `RAYON_NUM_THREADS=1` gives per-core figures.
//!
//! `cargo run --release -p sitetwin-registration --example bench_features -- --pair 3dmatch_indoor --voxel 0.05`
#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use sitetwin_registration::features::{FpfhParams, compute_fpfh};
use sitetwin_registration::normals::{NormalParams, estimate_normals_with};
use sitetwin_registration::search::{KdTree, Neighbourhoods};
use sitetwin_registration::voxel::voxel_downsample;

fn arg(name: &str, default: &str) -> String {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1).cloned()).unwrap_or_else(|| default.to_string())
}

/// User + system CPU seconds of this process so far (NaN where /proc is not readable).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are the 12th and 13th of them.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest.split_whitespace().skip(11).take(2).filter_map(|x| x.parse().ok()).collect();
    if f.len() == 2 { (f[0] + f[1]) / 100.0 } else { f64::NAN }
}

/// Median wall seconds of `runs` calls of `f`, and CPU seconds per call.
fn median(runs: usize, mut f: impl FnMut()) -> (f64, f64) {
    let cpu = cpu_seconds();
    let mut t: Vec<f64> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], (cpu_seconds() - cpu) / runs as f64)
}

fn main() {
    let name = arg("--pair", "3dmatch_indoor");
    let voxel: f64 = arg("--voxel", "0.05").parse().expect("--voxel: a number");
    let runs: usize = arg("--runs", "15").parse().expect("--runs: a count");
    let Some(pair) = common::pair(&name) else { return };
    let np = NormalParams { radius: 2.0 * voxel, ..NormalParams::default() };
    let fp = FpfhParams { radius: 5.0 * voxel, max_nn: 100 };
    let clouds = [voxel_downsample(&pair.source, voxel).expect("voxel"), voxel_downsample(&pair.target, voxel).expect("voxel")];
    let trees: Vec<KdTree> = clouds.iter().map(|c| KdTree::new(c)).collect();
    let nbs: Vec<Neighbourhoods> = clouds.iter().map(|c| Neighbourhoods::new(c, fp.radius, fp.max_nn).expect("search")).collect();
    let normals: Vec<_> = clouds.iter().zip(&nbs).map(|(c, nb)| estimate_normals_with(c, nb, &np).expect("normals")).collect();
    let pairs: usize = nbs.iter().map(|nb| (0..nb.len()).map(|i| nb.of(i).len().saturating_sub(1)).sum::<usize>()).sum();
    let grid = median(runs, || {
        for c in &clouds {
            std::hint::black_box(Neighbourhoods::new(c, fp.radius, fp.max_nn).expect("search"));
        }
    });
    let tree = median(runs, || {
        for (c, t) in clouds.iter().zip(&trees) {
            std::hint::black_box(Neighbourhoods::from_tree(c, t, fp.radius, fp.max_nn));
        }
    });
    let nrm = median(runs, || {
        for (c, nb) in clouds.iter().zip(&nbs) {
            std::hint::black_box(estimate_normals_with(c, nb, &np).expect("normals"));
        }
    });
    let fpfh = median(runs, || {
        for ((c, nb), n) in clouds.iter().zip(&nbs).zip(&normals) {
            std::hint::black_box(compute_fpfh(c, n, nb, &fp).expect("fpfh"));
        }
    });
    println!("{name} voxel {voxel}: {} + {} points, {pairs} pairs; wall median of {runs} / CPU per run, seconds:", clouds[0].len(), clouds[1].len());
    for (stage, (wall, cpu)) in [("search (grid)", grid), ("search (k-d tree)", tree), ("normals", nrm), ("fpfh", fpfh)] {
        println!("  {stage:18} {wall:.4} / {cpu:.4}");
    }
}
