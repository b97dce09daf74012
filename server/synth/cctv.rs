//! CCTV cameras on poles and on the building: intrinsics with lens distortion, true extrinsics
//! (aimed at the work zones), and calibration correspondences a user would click — site points on
//! the map's surfaces (ground first, some on structures) with their true pixels plus click noise.

use nalgebra::{Point3, Vector2};
use rand::Rng;
use sitetwin_tracking::camera::{Camera, CameraRecord, Correspondence, Distortion, Extrinsics, Intrinsics};

use super::layout::{BUILDING, STOREY};
use super::material::Material;
use super::rng::{normal, stream, uniform};
use super::scene::Scene;

/// A generated camera: the record written to `cameras.json` and which correspondences lie on the
/// ground (for the homography baseline; listed in the manifest).
pub struct CctvCamera {
    /// The record (true extrinsics and noisy correspondences).
    pub record: CameraRecord,
    /// The true camera.
    pub camera: Camera,
    /// Indices into `record.correspondences` of the points on the terrain.
    pub ground_correspondences: Vec<usize>,
}

/// Mounts: (x, y, height above ground or None for the building roof edge, look-at x, y).
const MOUNTS: [(f64, f64, Option<f64>, f64, f64); 8] = [
    (8.0, -8.0, Some(9.0), 32.0, -38.0),
    (-6.5, 14.0, None, -18.0, -8.0),
    (66.0, -8.0, Some(10.0), 44.0, -42.0),
    (-50.0, -8.0, Some(8.0), -20.0, -10.0),
    (22.0, 10.0, Some(8.0), 9.0, 24.0),
    (40.0, -62.0, Some(9.0), 36.0, -40.0),
    (-8.5, 38.0, None, 6.0, 20.0),
    (-10.0, -30.0, Some(8.0), -25.0, -6.0),
];

/// Builds `count` cameras of `width`×`height`.
pub fn cameras(scene: &Scene, count: usize, width: u32, height: u32, click_px: f64, seed: u64) -> Result<Vec<CctvCamera>, String> {
    let (bx, by) = BUILDING.centre();
    let roof = scene.terrain.height(bx, by).unwrap_or(0.0) + 3.0 * STOREY + 1.5;
    let mut out = Vec::new();
    for k in 0..count {
        let mut rng = stream(seed, 3, k as u64);
        let (x, y, h, tx, ty) = MOUNTS[k % MOUNTS.len()];
        let round = (k / MOUNTS.len()) as f64;
        let (x, y) = (x + 4.0 * round, y - 3.0 * round);
        let z = match h {
            Some(h) => scene.terrain.height(x, y).unwrap_or(0.0) + h,
            None => roof - 3.5, // on the partial top level's edge: below the roof slab
        };
        let tz = scene.terrain.height(tx, ty).unwrap_or(0.0);
        let centre = Point3::new(x, y, z);
        let extr = Extrinsics::look_at(&centre, &Point3::new(tx, ty, tz)).ok_or("camera looks straight down")?;
        let hfov = uniform(&mut rng, 60.0, 75.0).to_radians();
        let f = (width as f64 / 2.0) / (hfov / 2.0).tan();
        let intr = Intrinsics {
            fx: f,
            fy: f * uniform(&mut rng, 0.995, 1.005),
            cx: (width as f64 - 1.0) / 2.0 + 0.01 * width as f64 * normal(&mut rng),
            cy: (height as f64 - 1.0) / 2.0 + 0.01 * height as f64 * normal(&mut rng),
            distortion: Distortion([
                uniform(&mut rng, -0.32, -0.12),
                uniform(&mut rng, 0.02, 0.12),
                3e-4 * normal(&mut rng),
                3e-4 * normal(&mut rng),
                uniform(&mut rng, -0.02, 0.0),
            ]),
        };
        let camera = Camera::new(width, height, intr, extr).map_err(|e| e.to_string())?;
        let (corr, ground) = correspondences(scene, &camera, click_px, &mut rng);
        if corr.len() < 6 {
            return Err(format!("camera {k}: only {} correspondences found", corr.len()));
        }
        let record = CameraRecord { id: format!("cam{k}"), width, height, intrinsics: intr, extrinsics: Some(extr), correspondences: corr, video: None };
        out.push(CctvCamera { record, camera, ground_correspondences: ground });
    }
    Ok(out)
}

/// Up to 8 ground and 4 structure points from a jittered pixel grid, each within 80 m.
fn correspondences(scene: &Scene, cam: &Camera, click_px: f64, rng: &mut rand::rngs::StdRng) -> (Vec<Correspondence>, Vec<usize>) {
    let (w, h) = (cam.width as f64, cam.height as f64);
    let mut ground = Vec::new();
    let mut other = Vec::new();
    for gy in 0..6 {
        for gx in 0..8 {
            let u = (gx as f64 + 0.2 + 0.6 * rng.random::<f64>()) / 8.0 * (w - 20.0) + 10.0;
            let v = (gy as f64 + 0.2 + 0.6 * rng.random::<f64>()) / 6.0 * (h - 20.0) + 10.0;
            let Some((o, d)) = cam.pixel_to_ray(&Vector2::new(u, v)) else { continue };
            let Some(hit) = scene.cast([o.x, o.y, o.z], [d.x, d.y, d.z], 80.0, 0.0) else { continue };
            if matches!(hit.material, Material::MachineYellow | Material::TruckWhite | Material::Rubber) {
                continue; // machines move: nobody clicks them on the map
            }
            let site = hit.point;
            let Some(px) = cam.project(&Point3::from(site)) else { continue };
            if hit.ground { ground.push((px, site)) } else { other.push((px, site)) }
        }
    }
    // Spread: take every k-th so the points cover the image.
    let pick = |v: &Vec<(Vector2<f64>, [f64; 3])>, n: usize| -> Vec<(Vector2<f64>, [f64; 3])> {
        if v.len() <= n { v.clone() } else { (0..n).map(|i| v[i * v.len() / n]).collect() }
    };
    let mut corr = Vec::new();
    let mut idx = Vec::new();
    for (px, site) in pick(&ground, 8) {
        idx.push(corr.len());
        corr.push(Correspondence { pixel: [px.x + click_px * normal(rng), px.y + click_px * normal(rng)], site });
    }
    for (px, site) in pick(&other, 4) {
        corr.push(Correspondence { pixel: [px.x + click_px * normal(rng), px.y + click_px * normal(rng)], site });
    }
    (corr, idx)
}
