//! The UAV photogrammetry cloud, as SfM + MVS gives it from nadir flights.
//!
//! The flight is a lawnmower grid at 60 m above the site with 80 % forward / 70 % side overlap and a
//! 3:2 camera of 73° horizontal field of view, plus an oblique pass (every position again, tilted
//! 35°, four look directions in turn). A point is a pixel ray of a random image cast into
//! the scene: horizontal surfaces collect the most rays, walls mostly those of the oblique images
//! pass, and nothing under overhangs or machines. MVS then keeps a point with a probability that
//! falls with the incidence angle below 20° (grazing views do not match), and thin scaffold tubes at 30 %.
//! Noise: isotropic Gaussian (σ = `uav_sigma`), and a fraction of outliers displaced along the
//! viewing ray (the floating-blob kind MVS produces). Colour from the material and a high sun.

use nalgebra::Point3;
use rand::Rng;
use sitetwin_registration::PointCloud;

use super::material::Material;
use super::rng::{normal, stream, uniform};
use super::sampling;
use super::scene::Scene;
use super::NoiseConfig;

/// Flight height above the site origin, metres.
pub const FLIGHT_HEIGHT: f64 = 60.0;
/// tan of half the horizontal and vertical field of view (73° × 52°).
const TAN_HALF: (f64, f64) = (0.74, 0.49);

/// One UAV image: its name, true camera centre (site frame) and flight-line heading.
#[derive(Debug, Clone, PartialEq)]
pub struct UavImage {
    /// File name of the image.
    pub name: String,
    /// True camera centre, site frame.
    pub centre: [f64; 3],
    /// Heading of the image's x axis, radians from east.
    pub yaw: f64,
    /// Camera tilt from nadir about the image x axis, radians (0 for nadir images).
    pub tilt: f64,
}

/// The lawnmower flight plan over the site (flight lines north–south).
pub fn flight_plan(scene: &Scene) -> Vec<UavImage> {
    let e = scene.terrain.extent();
    let foot_w = 2.0 * FLIGHT_HEIGHT * TAN_HALF.0; // across track (x)
    let foot_h = 2.0 * FLIGHT_HEIGHT * TAN_HALF.1; // along track (y)
    let side = foot_w * 0.3;
    let fwd = foot_h * 0.2;
    let mut images = Vec::new();
    let mut x = e.x0 - 0.2 * foot_w;
    let mut line = 0;
    while x <= e.x1 + 0.2 * foot_w {
        let n = ((e.y1 - e.y0 + 0.4 * foot_h) / fwd).ceil() as usize + 1;
        for k in 0..n {
            let s = if line % 2 == 0 { k } else { n - 1 - k };
            let y = e.y0 - 0.2 * foot_h + s as f64 * fwd;
            let yaw = if line % 2 == 0 { 0.0 } else { std::f64::consts::PI };
            images.push(UavImage { name: format!("DJI_{:04}.JPG", images.len() + 1), centre: [x, y, FLIGHT_HEIGHT], yaw, tilt: 0.0 });
        }
        x += side;
        line += 1;
    }
    // Oblique pass: every position again, tilted 35° and looking in turn north, west, south
    // and east, so façades get the views that photogrammetry of a building site usually adds.
    let nadir = images.len();
    for k in 0..nadir {
        let c = images[k].centre;
        let yaw = (k % 4) as f64 * std::f64::consts::FRAC_PI_2;
        images.push(UavImage { name: format!("DJI_{:04}.JPG", images.len() + 1), centre: c, yaw, tilt: OBLIQUE_TILT });
    }
    images
}

/// Tilt of the oblique images from nadir.
const OBLIQUE_TILT: f64 = 35.0 * std::f64::consts::PI / 180.0;

/// The unit ray through normalised image coordinates (u, v) of an image.
fn pixel_ray(img: &UavImage, u: f64, v: f64) -> [f64; 3] {
    let (c, s) = (img.yaw.cos(), img.yaw.sin());
    let x = [c, s, 0.0];
    let (ct, st) = (img.tilt.cos(), img.tilt.sin());
    // Optical axis: down, tilted towards the image's −y side (horizontal direction (−s, c)).
    let look = [-s * st, c * st, -ct];
    // y axis = look × x.
    let y = [look[1] * x[2] - look[2] * x[1], look[2] * x[0] - look[0] * x[2], look[0] * x[1] - look[1] * x[0]];
    let d = [look[0] + u * x[0] + v * y[0], look[1] + u * x[1] + v * y[1], look[2] + u * x[2] + v * y[2]];
    let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    [d[0] / l, d[1] / l, d[2] / l]
}

/// Probability that MVS reconstructs a surface seen at incidence cosine `c`.
fn mvs_keep(c: f64, m: Material) -> f64 {
    let base = ((c - 0.05) / 0.25).clamp(0.0, 1.0);
    if m == Material::Scaffold { base * 0.3 } else { base }
}

/// Samples `n` UAV points in the site frame (noisy, with colour and outliers).
pub fn sample(scene: &Scene, images: &[UavImage], n: usize, noise: &NoiseConfig, seed: u64, progress: &mut dyn FnMut(usize, usize)) -> PointCloud {
    const CHUNK: usize = 1 << 15;
    let chunk = |idx: u64| {
        let mut rng = stream(seed, 11, idx);
        let mut out = Vec::with_capacity(CHUNK / 2);
        for _ in 0..CHUNK {
            let img = &images[rng.random_range(0..images.len())];
            let (u, v) = (uniform(&mut rng, -TAN_HALF.0, TAN_HALF.0), uniform(&mut rng, -TAN_HALF.1, TAN_HALF.1));
            let dir = pixel_ray(img, u, v);
            let Some(hit) = scene.cast(img.centre, dir, 250.0, 0.0) else { continue };
            let cosi = -(hit.normal[0] * dir[0] + hit.normal[1] * dir[1] + hit.normal[2] * dir[2]);
            if rng.random::<f64>() >= mvs_keep(cosi, hit.material) {
                continue;
            }
            let mut p = hit.point;
            if rng.random::<f64>() < noise.uav_outlier_fraction {
                let along = uniform(&mut rng, -1.5, 1.5);
                for i in 0..3 {
                    p[i] += dir[i] * along + 0.3 * normal(&mut rng);
                }
            } else {
                for v in p.iter_mut() {
                    *v += noise.uav_sigma * normal(&mut rng);
                }
            }
            let mut rgb = hit.material.shade(hit.point, hit.normal);
            for ch in rgb.iter_mut() {
                let v = (*ch / 257) as f64 + 6.0 * normal(&mut rng);
                *ch = (v.clamp(0.0, 255.0).round() as u16) * 257;
            }
            out.push((Point3::new(p[0], p[1], p[2]), rgb));
        }
        out
    };
    let max_chunks = (n / CHUNK + 2) * 20;
    let pts = sampling::chunks(max_chunks, chunk, |len| len >= n, &mut |done| progress((done * CHUNK).min(n), n));
    let pts = &pts[..n.min(pts.len())];
    PointCloud {
        points: pts.iter().map(|p| p.0).collect(),
        colors: Some(pts.iter().map(|p| p.1).collect()),
        ..Default::default()
    }
}
