//! Speed of image-based camera-motion estimation (`gmc::SparseFlow::estimate`) on 1920×1080 grey
//! frames, single-threaded, default settings (downscale 2, 1000 corners, LK 21×21 × 4 levels):
//! `cargo run --release -p sitetwin-tracking --example bench_gmc [frames]`. Prints the median and
//! the slowest ms/frame, wall clock and — on Linux, from `/proc/thread-self/schedstat` — time this
//! thread actually ran (on a shared build machine the wall clock mostly measures the neighbours),
//! and the estimated shift (the frames pan 3.4 px right, 1.3 px up per frame) so a fast but wrong
//! run is visible.

use std::time::Instant;

use sitetwin_tracking::gmc::SparseFlow;
use sitetwin_tracking::image::GrayImage;

// The camera-motion tests' value noise, so the benchmark's scene is theirs at another scale.
#[path = "../tests/gmc_common/mod.rs"]
mod gmc_common;
use gmc_common::noise;

/// The textured scene seen with the camera shifted by `(dx, dy)`.
fn frame(dx: f64, dy: f64) -> GrayImage {
    let (w, h) = (1920u32, 1080u32);
    let px = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x as f64 - dx, y as f64 - dy)))
        .map(|(x, y)| (40.0 + 120.0 * noise(x, y, 40.0, 1) + 60.0 * noise(x, y, 14.0, 2) + 25.0 * noise(x, y, 6.0, 3)).round() as u8)
        .collect();
    GrayImage::new(w, h, px).expect("sized for 1920×1080")
}

/// Nanoseconds this thread has run on a CPU, when the kernel says.
fn cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat").ok()?.split_whitespace().next()?.parse().ok()
}

fn median_and_max(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[v.len() - 1])
}

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(40);
    let frames: Vec<GrayImage> = (0..8).map(|k| frame(3.4 * k as f64, -1.3 * k as f64)).collect();
    let mut flow = SparseFlow::default();
    flow.estimate(&frames[0], &[]);
    let mut times = Vec::with_capacity(n);
    let mut cpu_times = Vec::with_capacity(n);
    let mut last = None;
    for k in 1..=n {
        // Back and forth through the frames so consecutive ones always differ by one pan step.
        let i = {
            let p = k % 14;
            if p < 8 { p } else { 14 - p }
        };
        let (t0, c0) = (Instant::now(), cpu_ns());
        let m = flow.estimate(&frames[i], &[]);
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        if let (Some(a), Some(b)) = (c0, cpu_ns()) {
            cpu_times.push((b - a) as f64 / 1e6);
        }
        last = Some(m);
    }
    let (median, slowest) = median_and_max(times);
    let cpu = if cpu_times.len() == n {
        let (m, s) = median_and_max(cpu_times);
        format!("; on-CPU median {m:.2} ms, slowest {s:.2} ms")
    } else {
        String::new()
    };
    println!("SparseFlow::estimate 1920×1080, {n} frames: wall median {median:.2} ms/frame, slowest {slowest:.2} ms{cpu}");
    println!("last estimate {:?}", last.map(|m| m.0));
}
