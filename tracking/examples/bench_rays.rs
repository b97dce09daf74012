//! Rays benchmark: `cargo run --release -p sitetwin-tracking --example bench_rays -- MAP [--rays N]
//! [--threads T] [--reference-rays M] [--outcomes FILE]`.
//!
//! Loads MAP (any format `read_file` reads, site frame), builds the [`SurfaceMap`], casts N rays
//! (default 1 M) from eight CCTV-like origins 8–10 m above the map's ground at targets spread over
//! the map, and prints: build time and memory, `march` rays/s (median of 5 runs, rayon over T
//! threads), `march_reference` rays/s on the first M rays (default 10 000), their ratio, outcome
//! counts, and how often the two paths agree (both hit within 2 cm, or the same kind of miss).
//! `march` takes the rays one at a time in the order generated (random), each ray a fresh set of
//! cache misses; `march_batch` takes them all at once and marches them ordered by where they land
//! (see `surface::batch`), and the bench checks that it returns the same outcomes bit for bit.
//!
//! With `--outcomes FILE` it also checks `march` against an earlier build of itself on the same
//! rays: the first run writes every outcome to FILE, a later run (same MAP and N) reads FILE and
//! counts the outcomes that differ, so a speed-up can show it changed no answer.

use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use sitetwin_tracking::surface::{RayOutcome, SurfaceConfig, SurfaceMap};

struct Args {
    map: PathBuf,
    rays: usize,
    threads: usize,
    reference_rays: usize,
    outcomes: Option<PathBuf>,
}

fn parse() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let mut args = Args { map: PathBuf::new(), rays: 1_000_000, threads: 0, reference_rays: 10_000, outcomes: None };
    let mut map = None;
    while let Some(a) = it.next() {
        let mut num = |name: &str| -> Result<usize, String> {
            it.next().and_then(|v| v.parse().ok()).ok_or_else(|| format!("{name} needs a non-negative integer"))
        };
        match a.as_str() {
            "--rays" => args.rays = num("--rays")?.max(1),
            "--threads" => args.threads = num("--threads")?,
            "--reference-rays" => args.reference_rays = num("--reference-rays")?,
            "--outcomes" => args.outcomes = Some(it.next().ok_or("--outcomes needs a file")?.into()),
            _ if map.is_none() && !a.starts_with("--") => map = Some(PathBuf::from(a)),
            _ => return Err(format!("unexpected argument {a:?}")),
        }
    }
    args.map = map.ok_or("usage: bench_rays MAP [--rays N] [--threads T] [--reference-rays M] [--outcomes FILE]")?;
    Ok(args)
}

/// Eight camera-like origins over the map and N rays from them at targets on its ground.
fn rays(map: &SurfaceMap, n: usize) -> Vec<(Point3<f64>, Vector3<f64>)> {
    let (lo, hi) = map.bounds();
    let at = |fx: f64, fy: f64| (lo[0] + fx * (hi[0] - lo[0]), lo[1] + fy * (hi[1] - lo[1]));
    let ground = |x: f64, y: f64| map.ground_height(x, y).unwrap_or(lo[2]);
    let spots = [(0.2, 0.2), (0.5, 0.15), (0.8, 0.2), (0.85, 0.5), (0.8, 0.8), (0.5, 0.85), (0.2, 0.8), (0.15, 0.5)];
    let origins: Vec<Point3<f64>> = spots
        .iter()
        .enumerate()
        .map(|(k, &(fx, fy))| {
            let (x, y) = at(fx, fy);
            Point3::new(x, y, ground(x, y) + 8.0 + (k % 3) as f64)
        })
        .collect();
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut rnd = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|i| {
            let o = origins[i % origins.len()];
            // Targets within 60 m of the camera, inside the map: where CCTV looks.
            let (x, y) = loop {
                let (x, y) = (o.x + (rnd() - 0.5) * 120.0, o.y + (rnd() - 0.5) * 120.0);
                if x > lo[0] && x < hi[0] && y > lo[1] && y < hi[1] && ((x - o.x).hypot(y - o.y) > 3.0) {
                    break (x, y);
                }
            };
            (o, Point3::new(x, y, ground(x, y)) - o)
        })
        .collect()
}

/// This process's CPU seconds (user + system) from `/proc/self/stat`, if readable: on a machine
/// shared with other jobs, rays per CPU-second is steadier than rays per wall second.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn count(outcomes: &[RayOutcome]) -> String {
    let hits = outcomes.iter().filter(|o| matches!(o, RayOutcome::Hit(_))).count();
    let left = outcomes.iter().filter(|o| matches!(o, RayOutcome::LeftMap { .. })).count();
    format!("hit {hits}, left map {left}, other {}", outcomes.len() - hits - left)
}

fn main() {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(args.threads).build().expect("thread pool");
    pool.install(|| run(&args));
}

fn run(args: &Args) {
    let t = Instant::now();
    let (cloud, _) = match sitetwin_registration::io::read_file(&args.map) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{}: {e}", args.map.display());
            std::process::exit(2);
        }
    };
    println!("map {}: {} points, read in {:.2} s", args.map.display(), cloud.points.len(), t.elapsed().as_secs_f64());
    let t = Instant::now();
    let map = match SurfaceMap::build(&cloud.points, SurfaceConfig::default()) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let bytes = map.memory_bytes();
    println!(
        "build {:.2} s on {} threads; memory {:.1} MB = {:.1} bytes/point ({} plane cells)",
        t.elapsed().as_secs_f64(),
        rayon::current_num_threads(),
        bytes as f64 / 1e6,
        bytes as f64 / map.len() as f64,
        map.plane_cells()
    );
    drop(cloud);
    let rays = rays(&map, args.rays);
    let (fast, per_cpu, outcomes) = five_runs(rays.len(), || rays.par_iter().map(|(o, d)| map.march(o, d)).collect());
    println!("march: {:.0} rays/s (median of 5 runs over {} rays); {}", fast, rays.len(), count(&outcomes));
    if let Some(r) = per_cpu {
        println!("march: {r:.0} rays per CPU-second (all 5 runs; ×{} threads would be the unloaded rate)", rayon::current_num_threads());
    }

    if let Some(path) = &args.outcomes {
        compare_with_file(path, &outcomes);
    }

    let (batched, per_cpu, batch) = five_runs(rays.len(), || map.march_batch(&rays));
    let differ = batch.iter().zip(&outcomes).filter(|(a, b)| record(a) != record(b)).count();
    println!("march_batch: {batched:.0} rays/s (median of 5 runs, ordering included); {differ} outcomes differ from march's");
    if let Some(r) = per_cpu {
        println!("march_batch: {r:.0} rays per CPU-second; ×{:.2} march's wall rate", batched / fast);
    }

    let m = args.reference_rays.min(rays.len());
    if m == 0 {
        return;
    }
    let _ = map.march_reference(&rays[0].0, &rays[0].1); // builds the k-d tree outside the timing
    let t = Instant::now();
    let reference: Vec<RayOutcome> = rays[..m].par_iter().map(|(o, d)| map.march_reference(o, d)).collect();
    let slow = m as f64 / t.elapsed().as_secs_f64();
    println!("march_reference: {:.0} rays/s over {m} rays; {}", slow, count(&reference));
    println!("ratio march / reference: {:.1}×", fast / slow);
    let mut agree = 0;
    let mut range_gap = Vec::new();
    for (a, b) in outcomes[..m].iter().zip(&reference) {
        match (a, b) {
            (RayOutcome::Hit(a), RayOutcome::Hit(b)) => {
                range_gap.push(b.coarse_range - a.coarse_range);
                agree += usize::from((a.point - b.point).norm() < 0.02);
            }
            (a, b) => agree += usize::from(std::mem::discriminant(a) == std::mem::discriminant(b)),
        }
    }
    range_gap.sort_by(f64::total_cmp);
    let q = |f: f64| range_gap.get(((range_gap.len() as f64 - 1.0) * f) as usize).copied().unwrap_or(f64::NAN);
    println!(
        "agreement: {agree}/{m} = {:.2} % (hit points within 2 cm or same miss); coarse range lag reference − march: median {:.4} m, p99 {:.4} m",
        100.0 * agree as f64 / m as f64,
        q(0.5),
        q(0.99)
    );
}

/// Runs `march` 5 times: the median rate in rays per wall second, rays per CPU-second over all
/// runs (where the process's CPU time is readable), and the last run's outcomes.
fn five_runs(n: usize, march: impl Fn() -> Vec<RayOutcome>) -> (f64, Option<f64>, Vec<RayOutcome>) {
    let mut times = Vec::new();
    let mut outcomes = Vec::new();
    let cpu_before = cpu_seconds();
    for _ in 0..5 {
        let t = Instant::now();
        outcomes = march();
        times.push(t.elapsed().as_secs_f64());
    }
    let per_cpu = cpu_before.zip(cpu_seconds()).map(|(a, b)| 5.0 * n as f64 / (b - a));
    times.sort_by(f64::total_cmp);
    (n as f64 / times[2], per_cpu, outcomes)
}

/// An outcome as a fixed-size record: kind, range, hit point and normal (bits of the f64s).
fn record(o: &RayOutcome) -> [u64; 8] {
    let mut r = [0u64; 8];
    match o {
        RayOutcome::Hit(h) => {
            r[0] = 1;
            r[1] = h.range.to_bits();
            for a in 0..3 {
                r[2 + a] = h.point[a].to_bits();
                r[5 + a] = h.normal[a].to_bits();
            }
        }
        RayOutcome::LeftMap { range } => (r[0], r[1]) = (2, range.to_bits()),
        RayOutcome::OutOfRange => r[0] = 3,
        RayOutcome::StartsOutside => r[0] = 4,
        RayOutcome::InvalidRay => r[0] = 5,
    }
    r
}

/// Writes the outcomes to `path` when it does not exist yet; otherwise compares them with it.
fn compare_with_file(path: &std::path::Path, outcomes: &[RayOutcome]) {
    let records: Vec<[u64; 8]> = outcomes.iter().map(record).collect();
    let Ok(bytes) = std::fs::read(path) else {
        let bytes: Vec<u8> = records.iter().flatten().flat_map(|w| w.to_le_bytes()).collect();
        match std::fs::write(path, bytes) {
            Ok(()) => println!("outcomes: {} written to {}", records.len(), path.display()),
            Err(e) => eprintln!("{}: {e}", path.display()),
        }
        return;
    };
    if bytes.len() != records.len() * 64 {
        eprintln!("{}: holds {} bytes, not the {} of {} outcomes (another map or ray count?)", path.display(), bytes.len(), records.len() * 64, records.len());
        return;
    }
    let earlier = bytes.chunks_exact(64).map(|c| std::array::from_fn::<u64, 8, _>(|w| u64::from_le_bytes(c[8 * w..8 * w + 8].try_into().unwrap_or_default())));
    let (mut differ, mut kind, mut worst) = (0usize, 0usize, 0.0f64);
    for (a, b) in records.iter().zip(earlier) {
        if *a == b {
            continue;
        }
        differ += 1;
        if a[0] != b[0] {
            kind += 1;
        } else if a[0] == 1 {
            let gap = (0..3).map(|i| (f64::from_bits(a[2 + i]) - f64::from_bits(b[2 + i])).powi(2)).sum::<f64>().sqrt();
            worst = worst.max(gap);
        }
    }
    println!(
        "outcomes vs {}: {differ} of {} differ ({kind} in kind; largest hit-point gap {worst:.2e} m)",
        path.display(),
        records.len()
    );
}
