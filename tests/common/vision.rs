//! What the video-ingest tests share: the ONNX Runtime and the generated test models (from
//! `scripts/onnx_venv.sh`'s venv), a camera looking down at flat ground, and frames of bright red
//! squares on a dark background — what the test detector finds.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use nalgebra::{Matrix3, Vector3};
use serde_json::{Value, json};
use sitetwin_tracking::image::RgbImage;

/// Frame size of the test camera.
pub const WIDTH: u32 = 640;
/// Frame height.
pub const HEIGHT: u32 = 360;
const FX: f64 = 500.0;
const CX: f64 = 319.5;
const CY: f64 = 179.5;
/// Camera height above the ground, metres.
const CAMERA_Z: f64 = 10.0;
/// Downward tilt, degrees.
const TILT_DEG: f64 = 40.0;

fn scripts() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts")
}

/// The ONNX Runtime library `scripts/onnx_venv.sh` unpacked, or a NOTICE and `None`.
pub fn ort_library() -> Option<PathBuf> {
    let marker = scripts().join(".venv-onnx/ORT_LIB");
    match std::fs::read_to_string(&marker) {
        Ok(p) if Path::new(p.trim()).is_file() => Some(PathBuf::from(p.trim())),
        _ => {
            eprintln!("NOTICE: {} missing (run bash scripts/onnx_venv.sh); skipping the detector tests", marker.display());
            None
        }
    }
}

/// The generated test models (made once per test binary): the directory holding
/// `squares_detect.onnx`, `squares_pose.onnx`, ….
pub fn test_models() -> Option<PathBuf> {
    static DIR: OnceLock<Option<PathBuf>> = OnceLock::new();
    DIR.get_or_init(|| {
        ort_library()?;
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("video-test-models");
        std::fs::create_dir_all(&dir).ok()?;
        let out = std::process::Command::new(scripts().join(".venv-onnx/bin/python"))
            .arg(scripts().join("make_test_models.py"))
            .arg(&dir)
            .output()
            .expect("run make_test_models.py");
        assert!(out.status.success(), "make_test_models.py failed: {}", String::from_utf8_lossy(&out.stderr));
        Some(dir)
    })
    .clone()
}

/// The server's detector settings for the squares model.
pub fn detector_settings(models: &Path) -> sitetwin::vision::DetectorSettings {
    let detector = sitetwin_tracking::detector::DetectorConfig {
        model: models.join("squares_detect.onnx"),
        runtime: ort_library(),
        intra_threads: 1,
        ..Default::default()
    };
    sitetwin::vision::DetectorSettings { detector, reid: None, workers: 1, max_batch: 1 }
}

/// Site → camera rotation of the test camera: looking north, tilted down.
fn rotation() -> Matrix3<f64> {
    let (s, c) = TILT_DEG.to_radians().sin_cos();
    let x = Vector3::new(1.0, 0.0, 0.0);
    let z = Vector3::new(0.0, c, -s);
    let y = z.cross(&x);
    Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()])
}

fn centre() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, CAMERA_Z)
}

/// Pixel of a site point.
pub fn project(p: [f64; 3]) -> [f64; 2] {
    let q = rotation() * (Vector3::from(p) - centre());
    [FX * q.x / q.z + CX, FX * q.y / q.z + CY]
}

/// The ground point (z = 0) seen at pixel `uv`.
pub fn ground_at(uv: [f64; 2]) -> [f64; 2] {
    let d = rotation().transpose() * Vector3::new((uv[0] - CX) / FX, (uv[1] - CY) / FX, 1.0);
    let s = -CAMERA_Z / d.z;
    [s * d.x, s * d.y]
}

/// The camera's `cameras.json` entry with its pose and ground clicks (so the site needs no map:
/// the ground homography carries it), and `video` as given.
pub fn camera_entry(name: &str, video: Option<Value>) -> Value {
    let r = rotation();
    let t = -(r * centre());
    let mut corr = Vec::new();
    for x in [-6.0, -2.0, 2.0, 6.0] {
        for y in [8.0, 14.0, 20.0] {
            corr.push(json!({"pixel": project([x, y, 0.0]), "site": [x, y, 0.0]}));
        }
    }
    let mut e = json!({
        "id": name, "width": WIDTH, "height": HEIGHT,
        "intrinsics": {"fx": FX, "fy": FX, "cx": CX, "cy": CY, "distortion": [0, 0, 0, 0, 0]},
        "extrinsics": {"rotation": [r.row(0).iter().collect::<Vec<_>>(), r.row(1).iter().collect::<Vec<_>>(), r.row(2).iter().collect::<Vec<_>>()],
                       "translation": [t.x, t.y, t.z]},
        "correspondences": corr,
    });
    if let Some(v) = video {
        e["video"] = v;
    }
    e
}

/// A grey frame with pure red squares (the test detector's `person`), each given by its top-left corner and side in pixels.
pub fn frame_with_squares(squares: &[([u32; 2], u32)]) -> RgbImage {
    let mut img = RgbImage::filled(WIDTH, HEIGHT, [30, 30, 30]);
    for &([x0, y0], side) in squares {
        for y in y0..(y0 + side).min(HEIGHT) {
            for x in x0..(x0 + side).min(WIDTH) {
                img.set_pixel(x, y, [255, 0, 0]);
            }
        }
    }
    img
}

/// A frame as JPEG: quality 95 without chroma subsampling, so the red squares keep sharp edges (4:2:0
/// would smear their colour over a two-pixel border and shrink the detector's mass).
pub fn jpeg(img: &RgbImage) -> Vec<u8> {
    let mut out = Vec::new();
    let mut enc = jpeg_encoder::Encoder::new(&mut out, 95);
    enc.set_sampling_factor(jpeg_encoder::SamplingFactor::R_4_4_4);
    enc.encode(img.as_bytes(), img.width() as u16, img.height() as u16, jpeg_encoder::ColorType::Rgb).expect("encode jpeg");
    out
}
