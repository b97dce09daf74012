//! Detector throughput per core: frames/s of letterbox + inference + decode + NMS with one
//! intra-op thread, for a test model and a YOLOv8n-sized graph, batch 1 against batch 4.
//!
//! ```text
//! bash scripts/onnx_venv.sh
//! scripts/.venv-onnx/bin/python scripts/make_test_models.py /tmp/sitetwin-models
//! cargo run --release -p sitetwin-tracking --features onnx --example bench_detector -- /tmp/sitetwin-models [repeats]
//! ```
//!
//! Frames are 1280×720 (a typical CCTV stream, so the letterbox resizes), with a few squares.
//! Each configuration is timed `repeats` times (default 5) over a fixed number of frames; the
//! median is printed with the spread, and the batch-4 / batch-1 ratio side by side.

use std::path::{Path, PathBuf};
use std::time::Instant;

use sitetwin_tracking::detector::letterbox::{Letterbox, rgb_to_planar};
use sitetwin_tracking::detector::{DetectorConfig, OnnxDetector};
use sitetwin_tracking::image::RgbImage;

fn frame(seed: u32) -> RgbImage {
    let mut img = RgbImage::filled(1280, 720, [40, 40, 40]);
    for k in 0..4u32 {
        let (x, y) = (100 + 250 * k + 7 * seed % 50, 150 + 90 * k);
        let rgb = if k % 2 == 0 { [255, 0, 0] } else { [0, 0, 255] };
        for yy in y..y + 80 {
            for xx in x..x + 80 {
                img.set_pixel(xx, yy, rgb);
            }
        }
    }
    img
}

/// Median and (min, max) frames/s over `repeats` runs of `frames` frames in batches of `batch`.
fn measure(det: &mut OnnxDetector, frames: &[RgbImage], batch: usize, repeats: usize) -> (f64, f64, f64) {
    let refs: Vec<&RgbImage> = frames.iter().collect();
    det.detect_batch(&refs[..batch]).expect("warm-up run");
    let mut rates: Vec<f64> = (0..repeats)
        .map(|_| {
            let start = Instant::now();
            for group in refs.chunks(batch) {
                std::hint::black_box(det.detect_batch(group).expect("detection"));
            }
            frames.len() as f64 / start.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    (rates[rates.len() / 2], rates[0], rates[rates.len() - 1])
}

fn runtime_library() -> Option<PathBuf> {
    let recorded = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/.venv-onnx/ORT_LIB");
    std::fs::read_to_string(recorded).ok().map(|s| PathBuf::from(s.trim())).or_else(|| std::env::var_os("ORT_DYLIB_PATH").map(PathBuf::from))
}

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(models) = args.next().map(PathBuf::from) else {
        eprintln!("usage: bench_detector MODELS_DIR [repeats]   (MODELS_DIR from scripts/make_test_models.py)");
        std::process::exit(2);
    };
    let repeats: usize = args.next().map_or(5, |r| r.parse().expect("repeats must be a number"));
    let Some(runtime) = runtime_library() else {
        eprintln!("no ONNX Runtime library: run scripts/onnx_venv.sh or set ORT_DYLIB_PATH");
        std::process::exit(2);
    };
    println!("ONNX Runtime {}, intra_threads = 1, 1280×720 frames, median of {repeats} runs (min–max)", runtime.display());
    // The share of the pipeline that is ours rather than ONNX Runtime's: letterbox + planar f32.
    let frames: Vec<RgbImage> = (0..16).map(frame).collect();
    let lb = Letterbox::new(1280, 720, 640, 640).expect("non-empty sizes");
    let mut planar = vec![0.0f32; 3 * 640 * 640];
    let start = Instant::now();
    for f in &frames {
        rgb_to_planar(&lb.apply(f), &mut planar, [0.0; 3], [1.0; 3]);
        std::hint::black_box(&planar);
    }
    println!("letterbox 1280×720 → 640×640 + planar f32: {:.2} ms/frame", 1e3 * start.elapsed().as_secs_f64() / frames.len() as f64);
    for (model, frames) in [("squares_detect.onnx", 64), ("yolo_sized.onnx", 16)] {
        let config = DetectorConfig::new(models.join(model)).with_runtime(&runtime);
        let mut det = match OnnxDetector::load(&config) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("{model}: {e}");
                std::process::exit(1);
            }
        };
        let frames: Vec<RgbImage> = (0..frames).map(frame).collect();
        let (one, one_lo, one_hi) = measure(&mut det, &frames, 1, repeats);
        let (four, four_lo, four_hi) = measure(&mut det, &frames, 4, repeats);
        println!(
            "{model:20} batch 1: {one:7.2} frames/s ({one_lo:.2}–{one_hi:.2})   batch 4: {four:7.2} frames/s ({four_lo:.2}–{four_hi:.2})   batch 4 / batch 1 = {:.2}",
            four / one
        );
    }
}
