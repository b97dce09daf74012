//! Video sources end to end: RTSP/H.264 from GStreamer's RTSP server (scripts/rtsp_test_server.py)
//! and MJPEG from small in-test HTTP servers, into a `FrameSlot`; reconnection after the server
//! goes away; JPEG decoding of bad input; the slot's newest-wins semantics.
//!
//! The RTSP tests need gst-rtsp-server with python3-gi (`scripts/video_env.sh` installs them); they
//! print a `NOTICE:` line and pass without checking when it is absent.

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use common::rtsp::{RtspServer, free_port, rtsp_server_available};
use sitetwin::video::{FrameSlot, SourceOptions, SourceState, VideoError, VideoFrame, decode_jpeg, spawn_source};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

// ---------------------------------------------------------------------------------------------
// Helpers

fn quick_options() -> SourceOptions {
    SourceOptions::default()
        .with_backoff(Duration::from_millis(100), Duration::from_millis(800))
        .with_connect_timeout(Duration::from_secs(5))
        .with_stall_timeout(Duration::from_secs(3))
}

/// The next frame, or a panic naming what we waited for.
async fn next_frame(slot: &FrameSlot, within: Duration, what: &str) -> VideoFrame {
    match tokio::time::timeout(within, slot.next()).await {
        Ok(Some(frame)) => frame,
        Ok(None) => panic!("slot closed while waiting for {what}"),
        Err(_) => panic!("no frame within {within:?} while waiting for {what}"),
    }
}

fn solid_jpeg(width: u16, height: u16, rgb: [u8; 3]) -> Vec<u8> {
    let pixels: Vec<u8> = rgb.iter().copied().cycle().take(3 * width as usize * height as usize).collect();
    let mut out = Vec::new();
    jpeg_encoder::Encoder::new(&mut out, 90).encode(&pixels, width, height, jpeg_encoder::ColorType::Rgb).unwrap();
    out
}

fn near(got: [u8; 3], want: [u8; 3], tolerance: i32) -> bool {
    got.iter().zip(want).all(|(&g, w)| (g as i32 - w as i32).abs() <= tolerance)
}

// ---------------------------------------------------------------------------------------------
// RTSP

const FPS: f64 = 15.0;
const WHITE_START: (f64, f64) = (20.0, 30.0);
const WHITE_VELOCITY: (f64, f64) = (3.0, 1.0);
const WHITE_SIZE: f64 = 40.0;
const CLIP_FRAMES: usize = 60;

fn write_clip(name: &str) -> std::path::PathBuf {
    let spec = serde_json::json!({
        "width": 320, "height": 240, "fps": FPS as u32, "frames": CLIP_FRAMES, "background": [16, 16, 16],
        "squares": [
            {"color": [255, 255, 255], "size": WHITE_SIZE, "start": [WHITE_START.0, WHITE_START.1], "velocity": [WHITE_VELOCITY.0, WHITE_VELOCITY.1]},
            {"color": [230, 40, 40], "size": 30, "start": [250, 180], "velocity": [0, 0]}
        ]
    });
    let path = std::env::temp_dir().join(format!("sitetwin-clip-{name}-{}.json", std::process::id()));
    std::fs::write(&path, spec.to_string()).unwrap();
    path
}

/// Centroid of the near-white pixels.
fn white_centroid(frame: &VideoFrame) -> Option<(f64, f64)> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for y in 0..frame.image.height() {
        for x in 0..frame.image.width() {
            if frame.image.pixel(x, y).iter().all(|&c| c > 200) {
                sx += x as f64;
                sy += y as f64;
                n += 1.0;
            }
        }
    }
    (n > 100.0).then(|| (sx / n, sy / n))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rtsp_frames_have_the_clip_size_rate_colours_and_rising_times() {
    if !rtsp_server_available() {
        return;
    }
    let clip = write_clip("frames");
    let port = free_port();
    let _server = RtspServer::start(port, &clip);
    let slot = FrameSlot::new();
    let source = spawn_source(&format!("rtsp://127.0.0.1:{port}/clip"), Arc::clone(&slot), quick_options()).unwrap();

    let first = next_frame(&slot, Duration::from_secs(10), "the first RTSP frame").await;
    let started = Instant::now();
    let mut frames = vec![first];
    while started.elapsed() < Duration::from_secs(3) {
        frames.push(next_frame(&slot, Duration::from_secs(3), "RTSP frames").await);
    }
    let status = source.status();
    assert_eq!(status.state, SourceState::Streaming);
    assert_eq!((status.width, status.height), (Some(320), Some(240)));

    // Rate: by arrival and by the stream's timestamps.
    let arrived = (frames.len() - 1) as f64 / started.elapsed().as_secs_f64();
    assert!((arrived / FPS - 1.0).abs() < 0.2, "{arrived:.1} frames/s arrived, the clip has {FPS}");
    let span = frames.last().unwrap().t - frames[0].t;
    let stamped = (frames.len() - 1) as f64 / span;
    assert!((stamped / FPS - 1.0).abs() < 0.2, "timestamps give {stamped:.1} frames/s, the clip has {FPS}");
    assert!(frames.windows(2).all(|w| w[1].t > w[0].t && w[1].seq > w[0].seq), "timestamps and seq must rise");
    println!("RTSP: {} frames, {arrived:.2} frames/s arrived, {stamped:.2} frames/s by timestamps", frames.len());
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs_f64();
    assert!((frames[0].t - now).abs() < 60.0, "frame times are on the Unix clock");

    let mut worst = 0.0f64;
    for frame in &frames {
        assert_eq!((frame.image.width(), frame.image.height()), (320, 240));
        // The static red square's centre, and the background.
        assert!(near(frame.image.pixel(265, 195), [230, 40, 40], 30), "red square: {:?}", frame.image.pixel(265, 195));
        assert!(near(frame.image.pixel(300, 10), [16, 16, 16], 12), "background: {:?}", frame.image.pixel(300, 10));
        // The moving white square sits where one of the clip's frames puts it.
        let (cx, cy) = white_centroid(frame).expect("the white square is visible");
        let best = (0..CLIP_FRAMES)
            .map(|k| {
                let ex = WHITE_START.0 + k as f64 * WHITE_VELOCITY.0 + (WHITE_SIZE - 1.0) / 2.0;
                let ey = WHITE_START.1 + k as f64 * WHITE_VELOCITY.1 + (WHITE_SIZE - 1.0) / 2.0;
                ((ex - cx).powi(2) + (ey - cy).powi(2)).sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1.5, "white square centroid ({cx:.1}, {cy:.1}) is {best:.2} px off its trajectory");
        worst = worst.max(best);
    }
    println!("RTSP: white square centroid at most {worst:.2} px off its trajectory");
    source.stop();
    assert!(tokio::time::timeout(Duration::from_secs(5), async { while slot.next().await.is_some() {} }).await.is_ok());
    assert_eq!(source.status().state, SourceState::Stopped);
    std::fs::remove_file(clip).ok();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn rtsp_source_reconnects_when_the_server_comes_back() {
    if !rtsp_server_available() {
        return;
    }
    let clip = write_clip("reconnect");
    let port = free_port();
    let server = RtspServer::start(port, &clip);
    let slot = FrameSlot::new();
    let source = spawn_source(&format!("rtsp://127.0.0.1:{port}/clip"), Arc::clone(&slot), quick_options()).unwrap();
    next_frame(&slot, Duration::from_secs(10), "a frame before the restart").await;

    drop(server);
    let deadline = Instant::now() + Duration::from_secs(5);
    while source.status().state == SourceState::Streaming {
        assert!(Instant::now() < deadline, "the source did not notice the server going away");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let down = source.status();
    assert!(down.last_error.is_some());
    let frames_before = down.frames;

    let _server = RtspServer::start(port, &clip);
    // Frames already in the slot are from before; wait for one decoded after the restart.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let frame = next_frame(&slot, Duration::from_secs(10), "a frame after the restart").await;
        if frame.seq >= frames_before {
            break;
        }
        assert!(Instant::now() < deadline);
    }
    let status = source.status();
    assert_eq!(status.state, SourceState::Streaming);
    assert!(status.reconnects >= 1, "reconnects counted: {status:?}");
    std::fs::remove_file(clip).ok();
}

// ---------------------------------------------------------------------------------------------
// MJPEG

/// How the in-test MJPEG server frames its parts.
#[derive(Clone, Copy)]
enum Framing {
    ContentLength,
    BoundaryOnly,
    Chunked,
}

/// Reads an HTTP request's head (we do not look at it beyond that it arrives).
async fn read_request(socket: &mut TcpStream) {
    let mut buf = Vec::new();
    let mut byte = [0u8; 1024];
    while !buf.windows(4).any(|w| w == b"\r\n\r\n") {
        let n = socket.read(&mut byte).await.unwrap_or(0);
        if n == 0 {
            return;
        }
        buf.extend_from_slice(&byte[..n]);
    }
}

fn part(jpeg: &[u8], framing: Framing, timestamp: Option<f64>) -> Vec<u8> {
    let mut head = String::from("--frame\r\nContent-Type: image/jpeg\r\n");
    if let Some(t) = timestamp {
        head.push_str(&format!("X-Timestamp: {t:.6}\r\n"));
    }
    if !matches!(framing, Framing::BoundaryOnly) {
        head.push_str(&format!("Content-Length: {}\r\n", jpeg.len()));
    }
    head.push_str("\r\n");
    let mut out = head.into_bytes();
    out.extend_from_slice(jpeg);
    out.extend_from_slice(b"\r\n");
    out
}

async fn write_body(socket: &mut TcpStream, framing: Framing, bytes: &[u8]) -> std::io::Result<()> {
    if let Framing::Chunked = framing {
        // Odd chunk sizes so chunks and parts never line up.
        for chunk in bytes.chunks(777) {
            socket.write_all(format!("{:x}\r\n", chunk.len()).as_bytes()).await?;
            socket.write_all(chunk).await?;
            socket.write_all(b"\r\n").await?;
        }
        Ok(())
    } else {
        socket.write_all(bytes).await
    }
}

async fn write_head(socket: &mut TcpStream, framing: Framing) -> std::io::Result<()> {
    let transfer = if let Framing::Chunked = framing { "Transfer-Encoding: chunked\r\n" } else { "" };
    let head = format!("HTTP/1.1 200 OK\r\nContent-Type: multipart/x-mixed-replace; boundary=frame\r\n{transfer}Cache-Control: no-cache\r\n\r\n");
    socket.write_all(head.as_bytes()).await
}

/// Serves an endless MJPEG stream of one-colour 64×48 JPEGs, colour `i` of `colours` for part i.
async fn serve_parts(listener: TcpListener, framing: Framing, colours: Vec<[u8; 3]>, t0: f64) {
    loop {
        let (mut socket, _) = listener.accept().await.unwrap();
        let colours = colours.clone();
        tokio::spawn(async move {
            read_request(&mut socket).await;
            write_head(&mut socket, framing).await?;
            for i in 0.. {
                let jpeg = solid_jpeg(64, 48, colours[i % colours.len()]);
                write_body(&mut socket, framing, &part(&jpeg, framing, Some(t0 + i as f64 * 0.04))).await?;
                tokio::time::sleep(Duration::from_millis(40)).await;
            }
            std::io::Result::Ok(())
        });
    }
}

async fn mjpeg_stream_decodes(framing: Framing) {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let colours = vec![[200, 30, 30], [30, 200, 30], [30, 30, 200]];
    let t0 = 1_767_225_600.0;
    tokio::spawn(serve_parts(listener, framing, colours.clone(), t0));
    let slot = FrameSlot::new();
    let source = spawn_source(&format!("http://127.0.0.1:{port}/video.mjpg"), Arc::clone(&slot), quick_options()).unwrap();
    let mut last_t = 0.0;
    for _ in 0..6 {
        let frame = next_frame(&slot, Duration::from_secs(5), "an MJPEG frame").await;
        assert_eq!((frame.image.width(), frame.image.height()), (64, 48));
        // The part's X-Timestamp is the frame time; it names which colour the part had.
        let i = ((frame.t - t0) / 0.04).round() as usize;
        assert!((frame.t - (t0 + i as f64 * 0.04)).abs() < 1e-6, "t {} is not an X-Timestamp sent", frame.t);
        assert!(near(frame.image.pixel(32, 24), colours[i % 3], 12), "part {i}: {:?}", frame.image.pixel(32, 24));
        assert!(frame.t > last_t);
        last_t = frame.t;
    }
    assert_eq!(source.status().state, SourceState::Streaming);
    assert_eq!(source.status().reconnects, 0);
}

#[tokio::test]
async fn mjpeg_parts_with_content_length() {
    mjpeg_stream_decodes(Framing::ContentLength).await;
}

#[tokio::test]
async fn mjpeg_parts_delimited_by_the_boundary_only() {
    mjpeg_stream_decodes(Framing::BoundaryOnly).await;
}

#[tokio::test]
async fn mjpeg_over_chunked_transfer() {
    mjpeg_stream_decodes(Framing::Chunked).await;
}

#[tokio::test]
async fn mjpeg_reconnects_after_a_connection_dropped_mid_part() {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let red = solid_jpeg(64, 48, [220, 20, 20]);
    let green = solid_jpeg(64, 48, [20, 220, 20]);
    tokio::spawn(async move {
        // First connection: two red parts, then half a green one, then the connection drops.
        let (mut socket, _) = listener.accept().await.unwrap();
        read_request(&mut socket).await;
        write_head(&mut socket, Framing::ContentLength).await.unwrap();
        for _ in 0..2 {
            socket.write_all(&part(&red, Framing::ContentLength, None)).await.unwrap();
        }
        let half = part(&green, Framing::ContentLength, None);
        socket.write_all(&half[..half.len() / 2]).await.unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
        drop(socket);
        // Then green parts for whoever connects again.
        serve_parts(listener, Framing::ContentLength, vec![[20, 220, 20]], 1_767_225_600.0).await;
    });
    let slot = FrameSlot::new();
    let source = spawn_source(&format!("http://user:hunter2@127.0.0.1:{port}/mjpg"), Arc::clone(&slot), quick_options()).unwrap();
    let first = next_frame(&slot, Duration::from_secs(5), "a red frame").await;
    assert!(near(first.image.pixel(10, 10), [220, 20, 20], 12));
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let frame = next_frame(&slot, Duration::from_secs(5), "a green frame after the reconnect").await;
        let px = frame.image.pixel(10, 10);
        // Never a half-decoded picture: each frame is all red or all green.
        assert!(near(px, [220, 20, 20], 12) || near(px, [20, 220, 20], 12), "{px:?}");
        assert!(near(frame.image.pixel(60, 44), px, 12), "a frame mixes two pictures");
        if near(px, [20, 220, 20], 12) {
            break;
        }
        assert!(Instant::now() < deadline);
    }
    let status = source.status();
    assert!(status.reconnects >= 1, "{status:?}");
    assert!(!status.url.contains("hunter2") && status.url.contains("***@"), "{}", status.url);
    assert!(status.last_error.as_deref().is_some_and(|e| !e.contains("hunter2")), "{:?}", status.last_error);
}

#[tokio::test]
async fn unreachable_source_backs_off_and_reports_why() {
    let port = free_port(); // nothing listens there
    let slot = FrameSlot::new();
    let source = spawn_source(&format!("rtsp://admin:s3cret@127.0.0.1:{port}/stream"), Arc::clone(&slot), quick_options()).unwrap();
    let deadline = Instant::now() + Duration::from_secs(5);
    while source.status().reconnects < 2 {
        assert!(Instant::now() < deadline, "{:?}", source.status());
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let status = source.status();
    assert_eq!(status.frames, 0);
    let error = status.last_error.unwrap();
    assert!(error.contains("could not connect") && !error.contains("s3cret"), "{error}");
    assert_eq!(status.url, format!("rtsp://***@127.0.0.1:{port}/stream"));
    drop(source);
    assert!(tokio::time::timeout(Duration::from_secs(2), slot.next()).await.unwrap().is_none(), "dropping the handle closes the slot");
}

#[tokio::test]
async fn urls_that_can_never_work_are_refused_at_once() {
    let slot = FrameSlot::new();
    let err = spawn_source("file:///tmp/x.mp4", Arc::clone(&slot), SourceOptions::default()).err().unwrap();
    assert!(matches!(&err, VideoError::UnsupportedScheme { scheme } if scheme == "file"), "{err}");
    assert!(err.to_string().contains("`file`"));
    assert!(spawn_source("https://cam/mjpg", Arc::clone(&slot), SourceOptions::default()).is_err());
    assert!(spawn_source("not a url", Arc::clone(&slot), SourceOptions::default()).is_err());
    let outside = std::thread::spawn(|| spawn_source("rtsp://cam/x", FrameSlot::new(), SourceOptions::default()).err()).join().unwrap();
    assert!(matches!(outside, Some(VideoError::NoRuntime)));
}

// ---------------------------------------------------------------------------------------------
// JPEG

#[test]
fn jpeg_decodes_and_bad_jpegs_are_errors() {
    let jpeg = solid_jpeg(40, 30, [10, 120, 240]);
    let image = decode_jpeg(&jpeg).unwrap();
    assert_eq!((image.width(), image.height()), (40, 30));
    assert!(near(image.pixel(20, 15), [10, 120, 240], 10), "{:?}", image.pixel(20, 15));

    for cut in [jpeg.len() / 3, jpeg.len() / 2, jpeg.len() - 3] {
        assert!(matches!(decode_jpeg(&jpeg[..cut]), Err(VideoError::Jpeg(_))), "truncated at {cut}");
    }
    assert!(decode_jpeg(b"\xFF\xD8 this is not a JPEG at all \xFF\xD9").is_err());
    // Entropy-coded data replaced by noise, markers kept.
    let mut scrambled = jpeg.clone();
    let sos = scrambled.windows(2).position(|w| w == [0xFF, 0xDA]).unwrap();
    let end = scrambled.len() - 2;
    for (i, b) in scrambled[sos + 14..end].iter_mut().enumerate() {
        *b = ((i * 7919) % 253) as u8 + 1; // never 0xFF: no stray markers
    }
    let _ = decode_jpeg(&scrambled); // an error or a (garbled) picture, never a panic

    // A header claiming 60000 × 60000 pixels.
    let mut huge = jpeg.clone();
    let sof = huge.windows(2).position(|w| w == [0xFF, 0xC0]).unwrap();
    huge[sof + 5..sof + 9].copy_from_slice(&[0xEA, 0x60, 0xEA, 0x60]);
    assert!(decode_jpeg(&huge).is_err());
}

// ---------------------------------------------------------------------------------------------
// FrameSlot

fn frame(seq: u64) -> VideoFrame {
    VideoFrame { t: seq as f64, seq, image: sitetwin_tracking::image::RgbImage::filled(2, 2, [seq as u8, 0, 0]) }
}

#[tokio::test]
async fn slot_keeps_the_newest_frame_and_counts_drops() {
    let slot = FrameSlot::new();
    for seq in 0..3 {
        slot.push(frame(seq));
    }
    assert_eq!(slot.next().await.unwrap().seq, 2);
    let stats = slot.stats();
    assert_eq!((stats.received, stats.dropped), (3, 2));

    // A waiting consumer is woken by a push.
    let producer = Arc::clone(&slot);
    tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(30)).await;
        producer.push(frame(7));
    });
    assert_eq!(tokio::time::timeout(Duration::from_secs(2), slot.next()).await.unwrap().unwrap().seq, 7);

    // Closing: a pending frame is still delivered, then None; pushes after closing are dropped.
    slot.push(frame(8));
    slot.close();
    slot.push(frame(9));
    assert_eq!(slot.next().await.unwrap().seq, 8);
    assert!(slot.next().await.is_none());
    assert_eq!(slot.stats().dropped, 3);
}

#[tokio::test]
async fn closing_wakes_a_waiting_consumer() {
    let slot = FrameSlot::new();
    let closer = Arc::clone(&slot);
    tokio::spawn(async move {
        tokio::time::sleep(Duration::from_millis(30)).await;
        closer.close();
    });
    assert!(tokio::time::timeout(Duration::from_secs(2), slot.next()).await.unwrap().is_none());
}
