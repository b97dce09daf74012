//! Long-running fuzzer of the point-cloud readers: mutates seed files (the small real files plus
//! one generated file of every format) in a loop and runs `scan_file` and `read_file` on each case
//! under `catch_unwind`. A panicking input is saved under the output directory and printed; the
//! process exits non-zero if any case panicked.
//!
//! `cargo run --release -p sitetwin-registration --example fuzz_readers -- --seconds 600 --seed 1`
//! Options: `--seconds N` (default 60), `--seed N` (default 1), `--out DIR`
//! (default `/tmp/sitetwin-fuzz`).

#[path = "../tests/io_common/mutate.rs"]
mod mutate;
#[path = "../tests/io_common/seeds.rs"]
mod seeds;

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use nalgebra::Point3;
use sitetwin_registration::PointCloud;
use sitetwin_registration::io::{IoError, ScanLimits, decoder_panics_caught, read_file, scan_file};

fn arg(name: &str, default: &str) -> String {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1).cloned()).unwrap_or_else(|| default.to_string())
}

fn kind(e: &IoError) -> &'static str {
    match e {
        IoError::Io(_) => "Io",
        IoError::Empty => "Empty",
        IoError::UnknownFormat => "UnknownFormat",
        IoError::Truncated { .. } => "Truncated",
        IoError::Corrupt { .. } => "Corrupt",
        IoError::NonFinite { .. } => "NonFinite",
        IoError::CountMismatch { .. } => "CountMismatch",
        IoError::TooManyPoints { .. } => "TooManyPoints",
        IoError::Unsupported(_) => "Unsupported",
    }
}

fn vm_hwm_kib() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}

fn main() {
    let seconds: u64 = arg("--seconds", "60").parse().expect("--seconds N");
    let seed: u64 = arg("--seed", "1").parse().expect("--seed N");
    let out = PathBuf::from(arg("--out", "/tmp/sitetwin-fuzz"));
    std::fs::create_dir_all(&out).expect("output dir");
    let shared = std::env::var("SITETWIN_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let shared = shared.is_dir().then_some(shared);
    let mut cloud = PointCloud::default();
    for i in 0..2000 {
        let t = i as f64;
        cloud.points.push(Point3::new(500_000.0 + t * 0.1, 4_000_000.0 + (t * 0.7).sin(), t * 0.01));
    }
    cloud.colors = Some((0..2000).map(|i| [(i % 256) as u16 * 257, 0, 65535]).collect());
    cloud.intensity = Some((0..2000).map(|i| i as u16).collect());
    cloud.gps_time = Some((0..2000).map(|i| i as f64).collect());
    let seeds = seeds::seeds(shared.as_deref(), &cloud, &out, 1 << 20);
    println!("fuzz_readers: {} seeds, {seconds} s, seed {seed}, output {}", seeds.len(), out.display());

    // Quiet the default hook: panics inside third-party decoders are caught by the readers and
    // counted; escaped ones are reported below with their message.
    let last_panic = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    {
        let last = last_panic.clone();
        std::panic::set_hook(Box::new(move |info| {
            if let Ok(mut l) = last.lock() {
                *l = format!("{info}");
            }
        }));
    }

    let case_path = out.join(format!("case-{seed}.bin"));
    let mut rng = mutate::Rng::new(seed);
    let start = Instant::now();
    let deadline = Duration::from_secs(seconds);
    let mut cases = 0u64;
    let mut panics = 0u64;
    let mut outcomes: BTreeMap<&'static str, u64> = BTreeMap::new();
    let mut slowest = (Duration::ZERO, String::new());
    let mut last_report = Instant::now();
    while start.elapsed() < deadline {
        let (name, base) = &seeds[rng.below(seeds.len())];
        let mut bytes = base.clone();
        mutate::mutate(&mut bytes, &mut rng);
        std::fs::write(&case_path, &bytes).expect("write case");
        let t0 = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(|| {
            let a = scan_file(&case_path, &ScanLimits::default(), &mut |_, _| {});
            let b = read_file(&case_path);
            (a.map(|s| s.points), b.map(|(c, _)| c.len() as u64))
        }));
        let dt = t0.elapsed();
        if dt > slowest.0 {
            slowest = (dt, name.clone());
        }
        if dt > Duration::from_secs(2) {
            let p = out.join(format!("slow-{seed}-{cases}.bin"));
            let _ = std::fs::write(&p, &bytes);
            println!("SLOW: {:.1} s on a mutation of {name}: saved {}", dt.as_secs_f64(), p.display());
        }
        cases += 1;
        match r {
            Ok((a, b)) => {
                let label = match (&a, &b) {
                    (Ok(n), Ok(m)) => {
                        if n != m {
                            println!("MISMATCH: scan_file says {n} points, read_file {m} (from {name})");
                            let p = out.join(format!("mismatch-{seed}-{cases}.bin"));
                            let _ = std::fs::write(&p, &bytes);
                        }
                        "Ok"
                    }
                    (Err(e), _) => kind(e),
                    (Ok(_), Err(e)) => {
                        println!("MISMATCH: scan_file Ok, read_file Err({e}) (from {name})");
                        kind(e)
                    }
                };
                *outcomes.entry(label).or_default() += 1;
            }
            Err(_) => {
                panics += 1;
                let p = out.join(format!("panic-{seed}-{cases}.bin"));
                let _ = std::fs::write(&p, &bytes);
                let msg = last_panic.lock().map(|m| m.clone()).unwrap_or_default();
                println!("PANIC on a mutation of {name}: saved {}\n  {msg}", p.display());
            }
        }
        if last_report.elapsed() > Duration::from_secs(30) {
            last_report = Instant::now();
            println!("  {:>5.0} s: {cases} cases ({:.0}/s), {panics} panics", start.elapsed().as_secs_f64(), cases as f64 / start.elapsed().as_secs_f64());
        }
    }
    let el = start.elapsed().as_secs_f64();
    println!("cases: {cases} in {el:.0} s ({:.0} cases/s)", cases as f64 / el);
    println!("outcomes: {outcomes:?}");
    println!("panics escaping the readers: {panics}; third-party decoder panics caught inside: {}", decoder_panics_caught());
    println!("slowest case: {:.3} s (a mutation of {})", slowest.0.as_secs_f64(), slowest.1);
    if let Some(h) = vm_hwm_kib() {
        println!("peak RSS (VmHWM): {:.1} MiB", h as f64 / 1024.0);
    }
    let _ = std::fs::remove_file(&case_path);
    if panics > 0 {
        std::process::exit(1);
    }
}
