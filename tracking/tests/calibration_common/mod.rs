//! Helpers shared by the calibration tests: synthetic cameras with exact or noisy correspondences,
//! and a minimal reader of the WILDTRACK calibration and annotations.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use nalgebra::{Point3, Rotation3, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sitetwin_tracking::calibration::Calibration;
use sitetwin_tracking::camera::{Camera, Correspondence, Distortion, Extrinsics, Intrinsics};

/// An HD camera with moderate barrel distortion.
pub fn hd_intrinsics() -> Intrinsics {
    Intrinsics { fx: 1400.0, fy: 1395.0, cx: 962.3, cy: 538.1, distortion: Distortion([-0.21, 0.07, 4e-4, -3e-4, -0.01]) }
}

/// A small 640×360 camera with strong distortion.
pub fn small_intrinsics() -> Intrinsics {
    Intrinsics { fx: 480.0, fy: 478.0, cx: 318.2, cy: 181.4, distortion: Distortion([-0.3, 0.1, 1e-3, 5e-4, -0.02]) }
}

/// A pole-mounted camera 9 m up, looking down across the site.
pub fn camera(width: u32, height: u32, k: Intrinsics) -> Camera {
    let e = Extrinsics::look_at(&Point3::new(-12.0, -18.0, 9.0), &Point3::new(6.0, 4.0, 0.0)).unwrap();
    Camera::new(width, height, k, e).unwrap()
}

/// `n` exact correspondences seen by `cam`, from pixels spread uniformly over the image (10 %
/// margin): on the ground plane z = 0 when `planar`, else at random depths 8–40 m along the ray.
pub fn exact_correspondences(cam: &Camera, n: usize, planar: bool, seed: u64) -> Vec<Correspondence> {
    let mut rng = StdRng::seed_from_u64(seed);
    let (w, h) = (cam.width as f64, cam.height as f64);
    let mut out = Vec::new();
    while out.len() < n {
        let pixel = Vector2::new(rng.random_range(0.1 * w..0.9 * w), rng.random_range(0.1 * h..0.9 * h));
        let (o, d) = cam.pixel_to_ray(&pixel).unwrap();
        let depth = if planar {
            if d.z > -0.05 {
                continue;
            }
            let t = -o.z / d.z;
            if t > 80.0 {
                continue;
            }
            t
        } else {
            rng.random_range(8.0..40.0)
        };
        let site = o + d * depth;
        let p = cam.project(&site).unwrap(); // re-project so the pair is exact to rounding
        out.push(Correspondence { pixel: [p.x, p.y], site: [site.x, site.y, if planar { 0.0 } else { site.z }] });
    }
    out
}

/// Adds Gaussian pixel noise of `sigma` px; replaces a fraction `outliers` of pixels (the first ones
/// after a shuffle by the seed) by random pixels at least 40 px from the true one. Returns the
/// indices of the outliers.
pub fn corrupt(corr: &mut [Correspondence], sigma: f64, outliers: f64, width: u32, height: u32, seed: u64) -> Vec<usize> {
    let mut rng = StdRng::seed_from_u64(seed);
    for c in corr.iter_mut() {
        c.pixel[0] += sigma * gaussian(&mut rng);
        c.pixel[1] += sigma * gaussian(&mut rng);
    }
    let count = (outliers * corr.len() as f64).round() as usize;
    let mut chosen = Vec::new();
    while chosen.len() < count {
        let i = rng.random_range(0..corr.len());
        if chosen.contains(&i) {
            continue;
        }
        let p = [rng.random_range(0.0..width as f64), rng.random_range(0.0..height as f64)];
        if (p[0] - corr[i].pixel[0]).hypot(p[1] - corr[i].pixel[1]) < 40.0 {
            continue;
        }
        corr[i].pixel = p;
        chosen.push(i);
    }
    chosen.sort();
    chosen
}

/// A standard normal deviate (Box–Muller).
pub fn gaussian(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Rotation error (radians) and centre error (metres) of a calibration against the truth.
pub fn errors(c: &Calibration, truth: &Extrinsics) -> (f64, f64) {
    let (deg, m) = sitetwin_tracking::calibration::pose_difference(&c.extrinsics, truth);
    (deg.to_radians(), m)
}

/// `<workspace>/../shared/data/wildtrack`, or `None` with a NOTICE when it is absent.
pub fn wildtrack_dir() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/wildtrack");
    if d.join("calibrations").is_dir() {
        Some(d)
    } else {
        println!("NOTICE: no WILDTRACK data at {}: skipped", d.display());
        None
    }
}

/// WILDTRACK's seven views in `viewNum` order.
pub const WILDTRACK_VIEWS: [&str; 7] = ["CVLab1", "CVLab2", "CVLab3", "CVLab4", "IDIAP1", "IDIAP2", "IDIAP3"];

/// The numbers between `<tag>` (or `<tag ...>`) and `</tag>`, and inside a nested `<data>` if any.
fn xml_numbers(text: &str, tag: &str) -> Vec<f64> {
    let start = text.find(&format!("<{tag}")).expect("tag present");
    let body = &text[start..];
    let body = &body[body.find('>').unwrap() + 1..body.find(&format!("</{tag}>")).unwrap()];
    let body = match (body.find("<data>"), body.find("</data>")) {
        (Some(a), Some(b)) => &body[a + 6..b],
        _ => body,
    };
    body.split_whitespace().map(|v| v.parse().unwrap()).collect()
}

/// Intrinsics (`intrinsic_zero`, distortion zero) and extrinsics (converted to metres) of a view.
pub fn wildtrack_camera(dir: &Path, view: usize) -> (Intrinsics, Extrinsics) {
    let name = WILDTRACK_VIEWS[view];
    let intr = std::fs::read_to_string(dir.join(format!("calibrations/intrinsic_zero/intr_{name}.xml"))).unwrap();
    let m = xml_numbers(&intr, "camera_matrix");
    let extr = std::fs::read_to_string(dir.join(format!("calibrations/extrinsic/extr_{name}.xml"))).unwrap();
    let (r, t) = (xml_numbers(&extr, "rvec"), xml_numbers(&extr, "tvec"));
    let rotation = Rotation3::from_scaled_axis(Vector3::new(r[0], r[1], r[2])).into_inner();
    let k = Intrinsics { fx: m[0], fy: m[4], cx: m[2], cy: m[5], distortion: Distortion::none() };
    (k, Extrinsics::new(&rotation, &(Vector3::new(t[0], t[1], t[2]) / 100.0)))
}

/// Every annotated (foot pixel, ground point) pair of `view` whose box lies wholly inside the image.
pub fn wildtrack_pairs(dir: &Path, view: usize) -> Vec<Correspondence> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("annotations_positions")).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let mut out = Vec::new();
    for f in files {
        let people: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&f).unwrap()).unwrap();
        for person in people.as_array().unwrap() {
            let pos = person["positionID"].as_i64().unwrap();
            let b = &person["views"][view];
            let [xmin, xmax, ymin, ymax] = ["xmin", "xmax", "ymin", "ymax"].map(|k| b[k].as_f64().unwrap());
            if xmin < 2.0 || ymin < 2.0 || xmax > 1917.0 || ymax > 1077.0 {
                continue;
            }
            let site = [-3.0 + 0.025 * (pos % 480) as f64, -9.0 + 0.025 * (pos / 480) as f64, 0.0];
            out.push(Correspondence { pixel: [(xmin + xmax) / 2.0, ymax], site });
        }
    }
    out
}

/// `k` of the pairs spread over the image: farthest-point sampling in pixel space from the pair
/// nearest the image centre.
pub fn spread_over_image(pairs: &[Correspondence], k: usize) -> Vec<Correspondence> {
    let px = |c: &Correspondence| Vector2::new(c.pixel[0], c.pixel[1]);
    let centre = Vector2::new(960.0, 540.0);
    let first = (0..pairs.len()).min_by(|&a, &b| (px(&pairs[a]) - centre).norm().total_cmp(&(px(&pairs[b]) - centre).norm())).unwrap();
    let mut chosen = vec![first];
    let mut nearest: Vec<f64> = pairs.iter().map(|c| (px(c) - px(&pairs[first])).norm()).collect();
    while chosen.len() < k.min(pairs.len()) {
        let next = (0..pairs.len()).max_by(|&a, &b| nearest[a].total_cmp(&nearest[b])).unwrap();
        chosen.push(next);
        for (i, c) in pairs.iter().enumerate() {
            nearest[i] = nearest[i].min((px(c) - px(&pairs[next])).norm());
        }
    }
    chosen.iter().map(|&i| pairs[i]).collect()
}
