//! H.264 decode speed on one core: frames per second of `sitetwin::video::h264::H264Decoder`
//! (openh264 + our BT.601 YUV → RGB) at 1280×720 and 1920×1080.
//!
//! The stream is made here with openh264's encoder from rendered frames (moving squares over a
//! textured background, a key frame every 25 frames), so the figure needs no camera or file.
//! Run: `cargo run --release --example h264_decode_bench [frames]` (default 200 per size).

use std::time::Instant;

use openh264::encoder::Encoder;
use openh264::formats::{RgbSliceU8, YUVBuffer};
use sitetwin::video::h264::{H264Decoder, Yuv420};

fn render(width: usize, height: usize, k: usize) -> Vec<u8> {
    let mut rgb = vec![0u8; 3 * width * height];
    for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
        let (x, y) = (i % width, i / width);
        // A gradient with texture: something for the encoder to spend bits on.
        let v = ((x ^ y) & 31) as u8 + (x * 160 / width) as u8;
        px.copy_from_slice(&[v, v / 2 + 40, 200 - v / 2]);
    }
    for s in 0..4 {
        let size = height / 6;
        let x0 = (100 + s * 200 + k * (3 + s)) % (width - size);
        let y0 = (50 + s * 120 + k * 2) % (height - size);
        for y in y0..y0 + size {
            for x in x0..x0 + size {
                rgb[3 * (y * width + x)..][..3].copy_from_slice(&[255, 255 - 60 * s as u8, 60 * s as u8]);
            }
        }
    }
    rgb
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let frames: usize = std::env::args().nth(1).map(|a| a.parse()).transpose()?.unwrap_or(200);
    // Bit rates of typical CCTV main streams.
    for (width, height, mbps) in [(1280usize, 720usize, 4u32), (1920, 1080, 6)] {
        let config = openh264::encoder::EncoderConfig::new()
            .max_frame_rate(openh264::encoder::FrameRate::from_hz(25.0))
            .bitrate(openh264::encoder::BitRate::from_bps(mbps * 1_000_000));
        let mut encoder = Encoder::with_api_config(openh264::OpenH264API::from_source(), config)?;
        let mut stream = Vec::with_capacity(frames);
        for k in 0..frames {
            if k % 25 == 0 {
                encoder.force_intra_frame();
            }
            let rgb = render(width, height, k);
            let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (width, height)));
            stream.push(encoder.encode(&yuv)?.to_vec());
        }
        let bytes: usize = stream.iter().map(Vec::len).sum();

        let mut decoder = H264Decoder::new()?;
        let started = Instant::now();
        let mut decoded = 0;
        for access_unit in &stream {
            if decoder.decode(access_unit)?.is_some() {
                decoded += 1;
            }
        }
        let seconds = started.elapsed().as_secs_f64();
        println!(
            "{width}×{height}: {decoded} frames decoded to RGB in {seconds:.2} s = {:.1} frames/s on one core ({:.0} kbit/frame)",
            decoded as f64 / seconds,
            bytes as f64 * 8.0 / 1000.0 / frames as f64
        );

        // The YUV → RGB share of that: our BT.601 conversion alone on a mid-grey picture.
        let (luma, chroma) = (vec![126u8; width * height], vec![128u8; width * height / 4]);
        let planes = Yuv420 { y: &luma, u: &chroma, v: &chroma, y_stride: width, u_stride: width / 2, v_stride: width / 2, width, height };
        let started = Instant::now();
        for _ in 0..frames {
            std::hint::black_box(planes.to_rgb_bt601_limited()?);
        }
        let per_frame_ms = started.elapsed().as_secs_f64() * 1000.0 / frames as f64;
        println!("{width}×{height}: of which YUV → RGB {per_frame_ms:.2} ms/frame");
    }
    Ok(())
}
