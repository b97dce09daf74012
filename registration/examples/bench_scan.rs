//! Throughput benchmark of `scan_file` and `convert_to_laz` on a synthetic uncompressed LAS.
//!
//! Writes `--points N` points (default 60,000,000 ≈ 1.7 GB at point format 1, 28 bytes) of LAS 1.2
//! point format `--format 1|3` to `--dir` (default /tmp), then times `scan_file` three times (the
//! first run also warms the page cache; the median is reported) and `convert_to_laz` once, and
//! prints MB/s and peak RSS (VmHWM). The file is removed unless `--keep`.
//!
//! `cargo run --release -p sitetwin-registration --example bench_scan -- --points 60000000`

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::Instant;

use sitetwin_registration::io::{ScanLimits, convert_to_laz, scan_file};

fn arg(name: &str, default: &str) -> String {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1).cloned()).unwrap_or_else(|| default.to_string())
}

fn vm_hwm_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| s.lines().find_map(|l| l.strip_prefix("VmHWM:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok()))
        .map_or(f64::NAN, |k| k / 1024.0)
}

/// A LAS 1.2 file of `n` points on a 1 km × 1 km UTM-like tile, scale 1 mm.
fn write_las(path: &PathBuf, n: u64, format: u8) -> std::io::Result<()> {
    let rl: u16 = if format == 3 { 34 } else { 28 };
    let mut w = BufWriter::with_capacity(8 << 20, std::fs::File::create(path)?);
    let mut h = vec![0u8; 227];
    h[..4].copy_from_slice(b"LASF");
    h[24] = 1;
    h[25] = 2;
    h[26..34].copy_from_slice(b"sitetwin");
    h[94..96].copy_from_slice(&227u16.to_le_bytes());
    h[96..100].copy_from_slice(&227u32.to_le_bytes());
    h[104] = format;
    h[105..107].copy_from_slice(&rl.to_le_bytes());
    h[107..111].copy_from_slice(&(n.min(u32::MAX as u64) as u32).to_le_bytes());
    let f = |at: usize, v: f64, h: &mut Vec<u8>| h[at..at + 8].copy_from_slice(&v.to_le_bytes());
    for k in 0..3 {
        f(131 + 8 * k, 0.001, &mut h);
    }
    f(155, 500_000.0, &mut h);
    f(163, 4_000_000.0, &mut h);
    f(171, 0.0, &mut h);
    // max x, min x, max y, min y, max z, min z
    for (k, v) in [501_000.0, 500_000.0, 4_001_000.0, 4_000_000.0, 100.0, 0.0].iter().enumerate() {
        f(179 + 8 * k, *v, &mut h);
    }
    w.write_all(&h)?;
    let mut rec = vec![0u8; rl as usize];
    let mut s: u64 = 0x1234_5678;
    for i in 0..n {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let x = (s % 1_000_000) as i32;
        let y = ((s >> 20) % 1_000_000) as i32;
        let z = ((s >> 40) % 100_000) as i32;
        rec[0..4].copy_from_slice(&x.to_le_bytes());
        rec[4..8].copy_from_slice(&y.to_le_bytes());
        rec[8..12].copy_from_slice(&z.to_le_bytes());
        rec[12..14].copy_from_slice(&((i % 4096) as u16).to_le_bytes());
        rec[14] = 0x11;
        rec[20..28].copy_from_slice(&(i as f64 * 1e-4).to_le_bytes());
        if format == 3 {
            rec[28..34].copy_from_slice(&[(i % 256) as u8, 0, 128, 0, 255, 0]);
        }
        w.write_all(&rec)?;
    }
    w.flush()
}

fn main() {
    let n: u64 = arg("--points", "60000000").parse().expect("--points N");
    let format: u8 = arg("--format", "1").parse().expect("--format 1|3");
    let dir = PathBuf::from(arg("--dir", "/tmp"));
    let keep = std::env::args().any(|a| a == "--keep");
    let convert = !std::env::args().any(|a| a == "--no-convert");
    let path = dir.join(format!("sitetwin-bench-{n}-f{format}.las"));
    if !path.exists() {
        let t = Instant::now();
        write_las(&path, n, format).expect("write synthetic LAS");
        println!("wrote {} in {:.1} s", path.display(), t.elapsed().as_secs_f64());
    }
    let bytes = std::fs::metadata(&path).expect("stat").len();
    let mb = bytes as f64 / 1e6;
    println!("file: {n} points, point format {format}, {mb:.0} MB");
    let mut times = Vec::new();
    for run in 0..3 {
        let t = Instant::now();
        let s = scan_file(&path, &ScanLimits::default(), &mut |_, _| {}).expect("scan");
        let dt = t.elapsed().as_secs_f64();
        assert_eq!(s.points, n);
        println!("scan_file run {}: {dt:.3} s, {:.0} MB/s, {:.1} M points/s", run + 1, mb / dt, n as f64 / dt / 1e6);
        times.push(dt);
    }
    times.sort_by(|a, b| a.total_cmp(b));
    let med = times[1];
    println!("scan_file median of 3: {med:.3} s = {:.0} MB/s ({:.2} GB/s), {:.1} M points/s", mb / med, mb / med / 1e3, n as f64 / med / 1e6);
    println!("peak RSS after scans (VmHWM): {:.1} MiB", vm_hwm_mib());
    if convert {
        let dst = dir.join(format!("sitetwin-bench-{n}-f{format}.laz"));
        let t = Instant::now();
        let written = convert_to_laz(&path, &dst, &mut |_, _| {}).expect("convert");
        let dt = t.elapsed().as_secs_f64();
        let out = std::fs::metadata(&dst).map(|m| m.len()).unwrap_or(0) as f64 / 1e6;
        println!(
            "convert_to_laz: {written} points in {dt:.1} s = {:.0} MB/s of input, {:.2} M points/s; output {out:.0} MB ({:.1}% of input)",
            mb / dt,
            n as f64 / dt / 1e6,
            100.0 * out / mb
        );
        println!("peak RSS after convert (VmHWM): {:.1} MiB", vm_hwm_mib());
        let t = Instant::now();
        let s = scan_file(&dst, &ScanLimits::default(), &mut |_, _| {}).expect("scan laz");
        let dt = t.elapsed().as_secs_f64();
        assert_eq!(s.points, n);
        println!("scan_file of that LAZ: {dt:.2} s = {:.0} MB/s of LAZ, {:.1} M points/s", out / dt, n as f64 / dt / 1e6);
        let _ = std::fs::remove_file(&dst);
    }
    if !keep {
        let _ = std::fs::remove_file(&path);
    }
}
