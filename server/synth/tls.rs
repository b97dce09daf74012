//! Terrestrial laser scans: each station casts a regular azimuth × elevation raster of beams into
//! the scene, so occlusion shadows are real and density falls with range as 1/r² (and with
//! incidence). A beam returns with a probability falling with range (max 150 m) and at grazing
//! incidence; range noise is Gaussian (σ = `tls_sigma`) along the beam. Intensity from the
//! material's reflectivity, the incidence and the range.
//!
//! The angular step is chosen per station from a coarse pre-scan so that the expected number of
//! returns matches the requested count (to a fraction of a percent).

use nalgebra::Point3;
use rand::Rng;
use rayon::prelude::*;
use sitetwin_registration::PointCloud;

use super::layout::BUILDING;
use super::rng::{normal, stream};
use super::scene::Scene;
use super::NoiseConfig;

/// Maximum range, metres.
pub const MAX_RANGE: f64 = 150.0;
/// Scanner optical centre height above the ground, metres.
pub const SCANNER_HEIGHT: f64 = 1.6;
/// Elevation window of the raster, degrees.
const ELEVATION: (f64, f64) = (-55.0, 80.0);

/// One scanner station.
#[derive(Debug, Clone, PartialEq)]
pub struct Station {
    /// `tls0`, `tls1` …
    pub id: String,
    /// True optical centre, site frame.
    pub position: [f64; 3],
    /// True heading of the scanner's x axis, radians from east.
    pub heading: f64,
}

/// Stations around the building: south, east, west, north (the first `count`, then further ones
/// at the corners).
pub fn stations(scene: &Scene, count: usize) -> Vec<Station> {
    let b = BUILDING;
    let (cx, cy) = b.centre();
    let spots = [
        (cx, b.y0 - 9.0),
        (b.x1 + 8.0, cy),
        (b.x0 - 9.0, cy),
        (cx, b.y1 + 8.0),
        (b.x1 + 8.0, b.y0 - 9.0),
        (b.x0 - 9.0, b.y1 + 8.0),
        (b.x0 - 9.0, b.y0 - 9.0),
        (b.x1 + 8.0, b.y1 + 8.0),
    ];
    (0..count)
        .map(|k| {
            let (x, y) = spots[k % spots.len()];
            let (x, y) = (x + 3.0 * (k / spots.len()) as f64, y);
            let z = scene.terrain.height(x, y).unwrap_or(0.0) + SCANNER_HEIGHT;
            Station { id: format!("tls{k}"), position: [x, y, z], heading: 0.37 + 1.1 * k as f64 }
        })
        .collect()
}

fn beam(az: f64, el: f64) -> [f64; 3] {
    [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]
}

/// Probability that a beam hitting at range `r` with incidence cosine `c` returns.
fn p_return(r: f64, c: f64) -> f64 {
    (1.0 - (r / MAX_RANGE).powi(2)).clamp(0.0, 1.0) * (c * 5.0).clamp(0.0, 1.0)
}

/// Expected returns per beam over a coarse raster.
fn return_rate(scene: &Scene, s: &Station) -> f64 {
    let (n_az, n_el) = (360usize, 135usize);
    let total: f64 = (0..n_el)
        .into_par_iter()
        .map(|i| {
            let el = (ELEVATION.0 + (i as f64 + 0.5) * (ELEVATION.1 - ELEVATION.0) / n_el as f64).to_radians();
            let mut sum = 0.0;
            for j in 0..n_az {
                let az = (j as f64 + 0.5) / n_az as f64 * std::f64::consts::TAU;
                let d = beam(az, el);
                if let Some(h) = scene.cast(s.position, d, MAX_RANGE, 0.0) {
                    let c = -(h.normal[0] * d[0] + h.normal[1] * d[1] + h.normal[2] * d[2]);
                    sum += p_return(h.t, c);
                }
            }
            sum
        })
        .sum();
    total / (n_az * n_el) as f64
}

/// Scans ≈ `n` points from station `s`, site frame, with intensity.
pub fn scan(scene: &Scene, s: &Station, index: u64, n: usize, noise: &NoiseConfig, seed: u64, progress: &mut dyn FnMut(usize, usize)) -> PointCloud {
    let rate = return_rate(scene, s).max(1e-6);
    let beams = n as f64 / rate;
    let span = (ELEVATION.1 - ELEVATION.0).to_radians();
    let step = (std::f64::consts::TAU * span / beams).sqrt();
    let n_el = (span / step).round().max(1.0) as usize;
    let n_az = (std::f64::consts::TAU / step).round().max(1.0) as usize;
    let rows_per_chunk = 16usize;
    let chunk = |c: u64| {
        let mut rng = stream(seed, 20 + index, c);
        let mut out = Vec::new();
        let r0 = c as usize * rows_per_chunk;
        for i in r0..(r0 + rows_per_chunk).min(n_el) {
            let el = ELEVATION.0.to_radians() + (i as f64 + 0.5) * span / n_el as f64;
            for j in 0..n_az {
                let az = s.heading + (j as f64 + 0.5) / n_az as f64 * std::f64::consts::TAU;
                let d = beam(az + 2e-5 * normal(&mut rng), el + 2e-5 * normal(&mut rng));
                let Some(h) = scene.cast(s.position, d, MAX_RANGE, 0.0) else { continue };
                let c = -(h.normal[0] * d[0] + h.normal[1] * d[1] + h.normal[2] * d[2]);
                if rng.random::<f64>() >= p_return(h.t, c) {
                    continue;
                }
                let r = h.t + noise.tls_sigma * normal(&mut rng);
                let p = Point3::new(s.position[0] + d[0] * r, s.position[1] + d[1] * r, s.position[2] + d[2] * r);
                let amp = h.material.reflectivity() * (0.25 + 0.75 * c.clamp(0.0, 1.0)) / (1.0 + (h.t / 80.0).powi(2));
                let i16 = ((amp * (1.0 + 0.05 * normal(&mut rng))).clamp(0.0, 1.0) * 65535.0) as u16;
                out.push((p, i16));
            }
        }
        out
    };
    let chunks = n_el.div_ceil(rows_per_chunk);
    let pts = super::sampling::chunks(chunks, chunk, |_| false, &mut |done| progress(done.min(chunks) * n / chunks.max(1), n));
    PointCloud { points: pts.iter().map(|p| p.0).collect(), intensity: Some(pts.iter().map(|p| p.1).collect()), ..Default::default() }
}
