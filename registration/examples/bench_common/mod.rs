//! What the bench examples share: their `--name value` arguments, the process's CPU seconds and
//! medians of repeated runs. On a machine busy with other work the CPU time moves much less than
//! the wall time, so each bench prints both.
#![allow(dead_code)]

use std::time::Instant;

/// The value after `name` on the command line, or `default`.
pub fn arg(name: &str, default: &str) -> String {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1).cloned()).unwrap_or_else(|| default.to_string())
}

/// The pair, voxel and run count every bench takes: `--pair` (default 3DMatch), `--voxel` (default
/// 0.05 m, its voxel) and `--runs`.
pub fn pair_voxel_runs(default_runs: usize) -> (String, f64, usize) {
    let voxel = arg("--voxel", "0.05").parse().expect("--voxel: a number");
    let runs = arg("--runs", &default_runs.to_string()).parse().expect("--runs: a count");
    (arg("--pair", "3dmatch_indoor"), voxel, runs)
}

/// User + system CPU seconds of this process so far (NaN where /proc is not readable).
pub fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the parenthesised command name; utime and stime are the 12th and 13th of them.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<f64> = rest.split_whitespace().skip(11).take(2).filter_map(|x| x.parse().ok()).collect();
    if f.len() == 2 { (f[0] + f[1]) / 100.0 } else { f64::NAN }
}

/// The median of `values` (the upper one of an even count; NaN when there is none).
pub fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Median wall seconds of `runs` calls of `f`, and CPU seconds per call.
pub fn timed(runs: usize, mut f: impl FnMut()) -> (f64, f64) {
    let cpu = cpu_seconds();
    let t: Vec<f64> = (0..runs)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    (median(t), (cpu_seconds() - cpu) / runs.max(1) as f64)
}
