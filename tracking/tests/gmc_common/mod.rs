//! The synthetic camera shared by the camera-motion tests: a smooth random scene (value noise,
//! a continuous function, so a frame under any affine is rendered exactly instead of resampled),
//! an independently moving high-contrast object, and the grid error the 0.5 px bar is on.
#![allow(dead_code)]

use sitetwin_tracking::image::GrayImage;
use sitetwin_tracking::{Affine2, BBox};

pub const W: u32 = 640;
pub const H: u32 = 360;

pub fn hash(i: i64, j: i64, seed: u64) -> f64 {
    let mut z = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ seed;
    z = (z ^ (z >> 29)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 32)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z >> 11) as f64) / (1u64 << 53) as f64
}

/// Value noise in [0, 1): hashed lattice values `cell` px apart, smoothstep-interpolated.
pub fn noise(x: f64, y: f64, cell: f64, seed: u64) -> f64 {
    let (gx, gy) = (x / cell, y / cell);
    let (i, j) = (gx.floor(), gy.floor());
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (a, b) = (s(gx - i), s(gy - j));
    let (i, j) = (i as i64, j as i64);
    let top = hash(i, j, seed) * (1.0 - a) + hash(i + 1, j, seed) * a;
    let bottom = hash(i, j + 1, seed) * (1.0 - a) + hash(i + 1, j + 1, seed) * a;
    top * (1.0 - b) + bottom * b
}

/// The static scene: grey levels as a continuous function of scene coordinates.
pub fn scene(x: f64, y: f64) -> f64 {
    40.0 + 120.0 * noise(x, y, 23.0, 1) + 60.0 * noise(x, y, 9.0, 2) + 25.0 * noise(x, y, 4.0, 3)
}

/// The bright, sharp-textured object (a hi-vis vest, a machine): much higher contrast than the scene.
pub fn object(x: f64, y: f64) -> f64 {
    if noise(x, y, 5.0, 7) > 0.5 { 255.0 } else { 90.0 }
}

/// A frame seeing the scene through `camera` (scene → image): pixel `p` shows `camera⁻¹ p`.
/// `object` optionally paints the object: its box in this frame and where that box's top-left
/// corner is in object coordinates.
pub fn render(camera: &Affine2, object_at: Option<(BBox, (f64, f64))>) -> GrayImage {
    let m = camera.0;
    let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
    let inv = |u: f64, v: f64| {
        let (u, v) = (u - m[0][2], v - m[1][2]);
        ((m[1][1] * u - m[0][1] * v) / det, (-m[1][0] * u + m[0][0] * v) / det)
    };
    let mut px = Vec::with_capacity((W * H) as usize);
    for v in 0..H {
        for u in 0..W {
            let (u, v) = (u as f64, v as f64);
            let value = match object_at {
                Some((b, (ox, oy))) if u >= b.x1 && u < b.x2 && v >= b.y1 && v < b.y2 => object(u - b.x1 + ox, v - b.y1 + oy),
                _ => {
                    let (x, y) = inv(u, v);
                    scene(x, y)
                }
            };
            px.push(value.round().clamp(0.0, 255.0) as u8);
        }
    }
    GrayImage::new(W, H, px).unwrap()
}

pub fn compose(a: &Affine2, b: &Affine2) -> Affine2 {
    // a ∘ b
    let (a, b) = (a.0, b.0);
    let r = |i: usize, j: usize| a[i][0] * b[0][j] + a[i][1] * b[1][j];
    Affine2([
        [r(0, 0), r(0, 1), a[0][0] * b[0][2] + a[0][1] * b[1][2] + a[0][2]],
        [r(1, 0), r(1, 1), a[1][0] * b[0][2] + a[1][1] * b[1][2] + a[1][2]],
    ])
}

/// Rotation by `deg` and zoom by `scale` about `(cx, cy)`, then a shift.
pub fn about(deg: f64, scale: f64, (cx, cy): (f64, f64), (tx, ty): (f64, f64)) -> Affine2 {
    let (s, c) = deg.to_radians().sin_cos();
    let (a, b) = (scale * c, scale * s);
    Affine2([[a, -b, cx - a * cx + b * cy + tx], [b, a, cy - b * cx - a * cy + ty]])
}

/// Largest distance between where `est` and `truth` take a 12×7 grid over the frame.
pub fn grid_error(est: &Affine2, truth: &Affine2) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..12 {
        for j in 0..7 {
            let (x, y) = (i as f64 * (W - 1) as f64 / 11.0, j as f64 * (H - 1) as f64 / 6.0);
            let (a, b) = (est.map(x, y), truth.map(x, y));
            worst = worst.max((a.0 - b.0).hypot(a.1 - b.1));
        }
    }
    worst
}

/// The image as binary PGM (P5) bytes, the format OpenCV's `imread` reads without options.
pub fn to_pgm(img: &GrayImage) -> Vec<u8> {
    let mut out = format!("P5\n{} {}\n255\n", img.width(), img.height()).into_bytes();
    out.extend_from_slice(img.as_bytes());
    out
}

/// A binary PGM (P5, 8-bit, no comments) as OpenCV's `imwrite` writes it.
pub fn from_pgm(bytes: &[u8]) -> Result<GrayImage, String> {
    let mut fields = Vec::new();
    let mut at = 0;
    while fields.len() < 4 {
        while at < bytes.len() && bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        let start = at;
        while at < bytes.len() && !bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        if start == at {
            return Err("truncated PGM header".into());
        }
        fields.push(String::from_utf8_lossy(&bytes[start..at]).into_owned());
    }
    let num = |k: usize| fields[k].parse::<u32>().map_err(|e| format!("PGM field {:?}: {e}", fields[k]));
    if fields[0] != "P5" || num(3)? != 255 {
        return Err(format!("not an 8-bit P5 PGM: {fields:?}"));
    }
    let (w, h) = (num(1)?, num(2)?);
    let data = bytes.get(at + 1..).ok_or("no PGM pixels")?.to_vec();
    GrayImage::new(w, h, data).map_err(|e| e.to_string())
}
