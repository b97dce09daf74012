//! What one core gets through of a camera's video: H.264 decode → RGB → detector (letterbox,
//! inference with one intra-op thread, decode, NMS) → camera-motion estimate, frame by frame as the
//! server's feed runs them, at 1280×720 and 1920×1080, for the test model and a YOLOv8n-sized graph.
//!
//! ```text
//! bash scripts/onnx_venv.sh
//! scripts/.venv-onnx/bin/python scripts/make_test_models.py /tmp/sitetwin-models
//! cargo run --release --example bench_video -- /tmp/sitetwin-models [frames] [repeats]
//! ```
//!
//! The stream is encoded here with openh264 from rendered frames (squares walking over a textured
//! background, a key frame every 25 frames, CCTV main-stream bit rates). Each stage's time per frame
//! is the median of `repeats` passes over the clip (default 3 passes of 100 frames); frames/s per
//! core is the inverse of their sum, since the server runs one camera's stages one after another.

use std::path::{Path, PathBuf};
use std::time::Instant;

use openh264::encoder::{BitRate, Encoder, EncoderConfig, FrameRate};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use sitetwin::video::h264::H264Decoder;
use sitetwin_tracking::detector::{DetectorConfig, OnnxDetector};
use sitetwin_tracking::gmc::SparseFlow;
use sitetwin_tracking::image::RgbImage;

fn render(width: usize, height: usize, k: usize) -> Vec<u8> {
    let mut rgb = vec![0u8; 3 * width * height];
    for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
        let (x, y) = (i % width, i / width);
        let v = ((x ^ y) & 31) as u8 / 2 + 40;
        px.copy_from_slice(&[v, v, v]);
    }
    let side = height / 8;
    for s in 0..3 {
        let x0 = (80 + s * width / 3 + k * (2 + s)) % (width - side);
        let y0 = height / 3 + s * side / 2;
        for y in y0..y0 + side {
            rgb[3 * (y * width + x0)..3 * (y * width + x0 + side)].chunks_exact_mut(3).for_each(|p| p.copy_from_slice(&[255, 0, 0]));
        }
    }
    rgb
}

fn encode(width: usize, height: usize, frames: usize, mbps: u32) -> Result<Vec<Vec<u8>>, Box<dyn std::error::Error>> {
    let config = EncoderConfig::new().max_frame_rate(FrameRate::from_hz(25.0)).bitrate(BitRate::from_bps(mbps * 1_000_000));
    let mut encoder = Encoder::with_api_config(openh264::OpenH264API::from_source(), config)?;
    (0..frames)
        .map(|k| {
            if k % 25 == 0 {
                encoder.force_intra_frame();
            }
            let rgb = render(width, height, k);
            Ok(encoder.encode(&YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (width, height))))?.to_vec())
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Milliseconds per frame of (decode, detect, motion), each the median over the passes.
fn measure(stream: &[Vec<u8>], detector: &mut OnnxDetector, repeats: usize) -> Result<[f64; 3], Box<dyn std::error::Error>> {
    let (mut decode, mut detect, mut motion) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..repeats {
        let mut decoder = H264Decoder::new()?;
        let mut flow = SparseFlow::default();
        let (mut t_dec, mut t_det, mut t_gmc, mut n) = (0.0, 0.0, 0.0, 0);
        for unit in stream {
            let started = Instant::now();
            let Some(frame): Option<RgbImage> = decoder.decode(unit)? else { continue };
            let decoded = Instant::now();
            let detections = detector.detect(&frame)?;
            let detected = Instant::now();
            let boxes: Vec<_> = detections.iter().map(|d| d.bbox).collect();
            std::hint::black_box(flow.estimate_rgb(&frame, &boxes));
            t_dec += (decoded - started).as_secs_f64();
            t_det += (detected - decoded).as_secs_f64();
            t_gmc += detected.elapsed().as_secs_f64();
            n += 1;
        }
        decode.push(t_dec * 1e3 / n as f64);
        detect.push(t_det * 1e3 / n as f64);
        motion.push(t_gmc * 1e3 / n as f64);
    }
    Ok([median(decode), median(detect), median(motion)])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let models = PathBuf::from(args.next().ok_or("usage: bench_video MODELS_DIR [frames] [repeats]")?);
    let frames: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(100);
    let repeats: usize = args.next().map(|a| a.parse()).transpose()?.unwrap_or(3);
    let runtime =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/.venv-onnx/ORT_LIB")).ok().map(|p| PathBuf::from(p.trim()));
    println!("| frame | model | decode ms | detect ms | motion ms | frames/s per core (decode + detect) | with motion |");
    println!("|---|---|---|---|---|---|---|");
    for (width, height, mbps) in [(1280usize, 720usize, 4u32), (1920, 1080, 6)] {
        let stream = encode(width, height, frames, mbps)?;
        for model in ["squares_detect.onnx", "yolo_sized.onnx"] {
            let config = DetectorConfig { model: models.join(model), runtime: runtime.clone(), intra_threads: 1, ..Default::default() };
            let mut detector = OnnxDetector::load(&config)?;
            let [dec, det, gmc] = measure(&stream, &mut detector, repeats)?;
            println!("| {width}×{height} | {model} | {dec:.2} | {det:.2} | {gmc:.2} | {:.1} | {:.1} |", 1e3 / (dec + det), 1e3 / (dec + det + gmc));
        }
    }
    Ok(())
}
