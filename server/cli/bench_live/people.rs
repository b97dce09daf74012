//! Synthetic people for the benchmark's cameras, so the trackers, the ray marching and the fusion do
//! the work real detections make them do.
//!
//! Each group of cameras (the copies of one synthetic camera) watches its own D people. A person's
//! foot point at time `t` is a convex combination of the camera's ground clicks (site points on the
//! map's ground, in view) with weights that drift slowly and smoothly with `t`: it stays on the
//! ground patch the camera sees and walks at about a metre per second, and every camera of the
//! group, whatever its clock, puts the same person at the same place for the same `t`. The box is
//! the projection of a 1.7 m person standing there, with a little per-camera pixel noise.

use std::fmt::Write;

use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use super::site::BenchCamera;

/// How one person's weights over the ground clicks move.
struct Walker {
    /// Per click: angular rate (rad/s) and phase of its weight.
    waves: Vec<(f64, f64)>,
}

/// The people of one camera group.
pub struct Crowd {
    walkers: Vec<Walker>,
}

/// A person's height, metres.
const HEIGHT_M: f64 = 1.7;

impl Crowd {
    /// `people` walkers over `clicks` ground points, from `seed`.
    pub fn new(people: usize, clicks: usize, seed: u64) -> Crowd {
        let mut rng = StdRng::seed_from_u64(seed);
        let walkers = (0..people).map(|_| Walker { waves: (0..clicks).map(|_| (rng.random_range(0.02..0.08), rng.random_range(0.0..std::f64::consts::TAU))).collect() }).collect();
        Crowd { walkers }
    }

    /// Foot points of everyone at `t` (seconds).
    pub fn feet(&self, ground: &[[f64; 3]], t: f64) -> Vec<Point3<f64>> {
        self.walkers
            .iter()
            .map(|w| {
                let mut sum = [0.0; 3];
                let mut total = 0.0;
                for ((rate, phase), g) in w.waves.iter().zip(ground) {
                    // Sharpened weights spread the walkers over the patch, not all near its centre.
                    let weight = (1.0 + (rate * t + phase).sin()).powi(3) + 1e-3;
                    total += weight;
                    for k in 0..3 {
                        sum[k] += weight * g[k];
                    }
                }
                Point3::new(sum[0] / total, sum[1] / total, sum[2] / total)
            })
            .collect()
    }
}

/// The DESIGN.md detection line of `camera`'s frame `frame` at `t`: one person box per foot point
/// in the image; and how many boxes it holds.
pub fn line(camera: &BenchCamera, frame: u64, t: f64, feet: &[Point3<f64>], rng: &mut StdRng) -> (String, usize) {
    let mut out = String::with_capacity(80 + 90 * feet.len());
    let _ = write!(out, r#"{{"camera":"{}","frame":{frame},"t":{t},"detections":["#, camera.name);
    let mut boxes = 0;
    for foot in feet {
        let head = Point3::new(foot.x, foot.y, foot.z + HEIGHT_M);
        let (Some(f), Some(h)) = (camera.camera.project(foot), camera.camera.project(&head)) else { continue };
        if !camera.camera.in_image(&f) {
            continue;
        }
        let height = (f.y - h.y).abs().max(2.0);
        let width = 0.4 * height;
        let (du, dv) = (rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5));
        let (u, v) = (f.x + du, f.y + dv);
        if boxes > 0 {
            out.push(',');
        }
        boxes += 1;
        let score = rng.random_range(0.6..0.99);
        let _ = write!(
            out,
            r#"{{"bbox":[{:.2},{:.2},{:.2},{:.2}],"score":{score:.3},"class":"person"}}"#,
            u - width / 2.0,
            v - height,
            u + width / 2.0,
            v
        );
    }
    out.push_str("]}");
    (out, boxes)
}
