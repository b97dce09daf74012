//! Times the global stage's feature work on a shared registration pair: the shared neighbour search
//! (column grid, and the k-d tree for comparison), normals and FPFH, each the median of `--runs`
//! runs (default 15) on both downsampled clouds, and the process's CPU seconds per run (from
//! /proc/self/stat, summed over all runs): on a machine busy with other work the CPU time moves
//! much less than the wall time. `RAYON_NUM_THREADS=1` gives per-core figures.
//!
//! `cargo run --release -p sitetwin-registration --example bench_features -- --pair 3dmatch_indoor --voxel 0.05`
#[path = "bench_common/mod.rs"]
mod bench_common;
#[path = "../tests/common/mod.rs"]
mod common;

use bench_common::{pair_voxel_runs, timed};
use sitetwin_registration::features::{FpfhParams, compute_fpfh};
use sitetwin_registration::normals::{NormalParams, estimate_normals_with};
use sitetwin_registration::search::{KdTree, Neighbourhoods};
use sitetwin_registration::voxel::voxel_downsample;

fn main() {
    let (name, voxel, runs) = pair_voxel_runs(15);
    let Some(pair) = common::pair(&name) else { return };
    let np = NormalParams { radius: 2.0 * voxel, ..NormalParams::default() };
    let fp = FpfhParams { radius: 5.0 * voxel, max_nn: 100 };
    let clouds = [voxel_downsample(&pair.source, voxel).expect("voxel"), voxel_downsample(&pair.target, voxel).expect("voxel")];
    let trees: Vec<KdTree> = clouds.iter().map(|c| KdTree::new(c)).collect();
    let nbs: Vec<Neighbourhoods> = clouds.iter().map(|c| Neighbourhoods::new(c, fp.radius, fp.max_nn).expect("search")).collect();
    let normals: Vec<_> = clouds.iter().zip(&nbs).map(|(c, nb)| estimate_normals_with(c, nb, &np).expect("normals")).collect();
    let pairs: usize = nbs.iter().map(|nb| (0..nb.len()).map(|i| nb.of(i).len().saturating_sub(1)).sum::<usize>()).sum();
    let grid = timed(runs, || {
        for c in &clouds {
            std::hint::black_box(Neighbourhoods::new(c, fp.radius, fp.max_nn).expect("search"));
        }
    });
    let tree = timed(runs, || {
        for (c, t) in clouds.iter().zip(&trees) {
            std::hint::black_box(Neighbourhoods::from_tree(c, t, fp.radius, fp.max_nn));
        }
    });
    let nrm = timed(runs, || {
        for (c, nb) in clouds.iter().zip(&nbs) {
            std::hint::black_box(estimate_normals_with(c, nb, &np).expect("normals"));
        }
    });
    let fpfh = timed(runs, || {
        for ((c, nb), n) in clouds.iter().zip(&nbs).zip(&normals) {
            std::hint::black_box(compute_fpfh(c, n, nb, &fp).expect("fpfh"));
        }
    });
    println!("{name} voxel {voxel}: {} + {} points, {pairs} pairs; wall median of {runs} / CPU per run, seconds:", clouds[0].len(), clouds[1].len());
    for (stage, (wall, cpu)) in [("search (grid)", grid), ("search (k-d tree)", tree), ("normals", nrm), ("fpfh", fpfh)] {
        println!("  {stage:18} {wall:.4} / {cpu:.4}");
    }
}
