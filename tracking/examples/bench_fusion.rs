//! The fusion stage alone: camera-track updates per second.
//!
//! `cargo run --release -p sitetwin-tracking --example bench_fusion -- [--objects N] [--cameras K] [--seconds S] [--synchronised]`
//!
//! N walkers on straight paths, K cameras at 10 fps with staggered phases (with `--synchronised`:
//! every camera's frame at the same instant, fused together as [`Fusion::update_instant`] does for
//! synchronised cameras), each seeing every walker
//! as its own track with 10 cm noise (a fixed-seed generator): the load of a busy site. Prints
//! updates/s (the median of 5 runs) and how many objects fusion kept, as a sanity check that the
//! work was real.

use std::time::Instant;

use nalgebra::{Matrix3, Point3, Vector3};
use sitetwin_tracking::backproject::GroundPoint;
use sitetwin_tracking::fusion::{Fusion, FusionConfig, Observation};
use sitetwin_tracking::io::objects::method;

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn main() {
    let (n, k, secs) = (arg("--objects", 40), arg("--cameras", 8), arg("--seconds", 60));
    let synchronised = std::env::args().any(|a| a == "--synchronised");
    let mut state = 0x9e3779b97f4a7c15u64;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    // Frames: (camera, t, observations).
    let mut frames = Vec::new();
    for f in 0..secs * 10 {
        for c in 0..k {
            let t = f as f64 / 10.0 + if synchronised { 0.0 } else { c as f64 * 0.1 / k as f64 };
            let obs: Vec<Observation> = (0..n)
                .map(|i| {
                    let start = Point3::new((i % 8) as f64 * 3.0, (i / 8) as f64 * 3.0, 0.0);
                    let heading = i as f64 * 0.7;
                    let p = start + Vector3::new(heading.cos(), heading.sin(), 0.0) * (1.2 * t) + Vector3::new(0.35 * noise(), 0.35 * noise(), 0.0);
                    let point = GroundPoint { position: p, covariance: Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.001)), method: method::RAYMARCH, degraded: None, ray: None, ray_std: 0.002 };
                    Observation { camera: c, track: i as u64, class: "person".into(), point, embedding: None }
                })
                .collect();
            frames.push((c, t, obs));
        }
    }
    let updates: usize = frames.iter().map(|f| f.2.len()).sum();
    let mut rates = Vec::new();
    let mut kept = 0;
    for _ in 0..5 {
        let mut fusion = Fusion::new(FusionConfig::default()).expect("default config");
        let start = Instant::now();
        if synchronised {
            for instant in frames.chunks(k) {
                let views: Vec<(usize, &[Observation])> = instant.iter().map(|(c, _, obs)| (*c, obs.as_slice())).collect();
                fusion.update_instant(instant[0].1, &views);
            }
        } else {
            for (c, t, obs) in &frames {
                fusion.update(*c, *t, obs);
            }
        }
        rates.push(updates as f64 / start.elapsed().as_secs_f64());
        kept = fusion.present(frames.last().map_or(0.0, |f| f.1)).len();
    }
    rates.sort_by(f64::total_cmp);
    let phases = if synchronised { "synchronised" } else { "staggered" };
    println!("fusion: {n} walkers × {k} {phases} cameras × {secs} s at 10 fps = {updates} camera-track updates; median {:.0} updates/s (min {:.0}, max {:.0}); {kept} objects present at the end", rates[2], rates[0], rates[4]);
}
