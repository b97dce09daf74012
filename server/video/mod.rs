//! Video sources: pull frames from a camera's RTSP (H.264) or MJPEG-over-HTTP stream, decode them to
//! [`RgbImage`]s and hand the newest one to whoever runs detection.
//!
//! Key decisions:
//! - RTSP is `retina` (a pure-Rust RTSP/RTP client on tokio) and H.264 is `openh264` built from its
//!   bundled source, rather than FFmpeg through `ffmpeg-next`: no system FFmpeg development packages,
//!   no bindgen/clang at build time, one static build that works offline.
//! - MJPEG is read by a small HTTP/1.1 client over a plain `TcpStream` ([`mjpeg`]): all it needs is a
//!   GET, a status line, headers, optional chunked transfer and a multipart body, and owning the parser
//!   lets a part without `Content-Length` and a connection dropped mid-part be handled explicitly.
//! - JPEG is `zune-jpeg` ([`jpeg`]): pure Rust, the decoder the `image` crate moved to, and faster than
//!   `jpeg-decoder` (SIMD colour conversion and IDCT), which is in maintenance mode.
//! - Decoding never runs on the async executor: each source has one decode thread fed through a
//!   short bounded channel, and the decoded frame goes into a [`FrameSlot`] where the newest wins, so
//!   a slow consumer loses old frames (counted) instead of growing a queue.
//! - A source never gives up: connect failures, end of stream, persistent decode errors and stalls
//!   all end the session and start another after an exponential back-off ([`backoff`]).
//! - URLs in logs, errors and [`SourceStatus`] never show credentials ([`redact_url`]).

pub mod backoff;
pub mod h264;
pub mod jpeg;
pub mod mjpeg;
pub mod rtsp;
pub mod slot;
pub mod source;

mod decode_stage;
mod sink;

pub use jpeg::decode_jpeg;
pub use slot::{FrameSlot, SlotStats};
pub use source::{SourceHandle, SourceOptions, SourceState, SourceStatus, Transport, redact_url, spawn_source};

use sitetwin_tracking::image::RgbImage;

/// One decoded frame of a camera's stream.
#[derive(Clone, Debug)]
pub struct VideoFrame {
    /// When the frame was captured, on the site clock (Unix seconds): from the stream's own timing
    /// where it has any (RTP timestamps anchored to RTCP sender reports, an MJPEG part's
    /// `X-Timestamp`), else the arrival time. Strictly increasing within one source.
    pub t: f64,
    /// The frame's number within its source, from 0, counting every frame decoded (including ones
    /// later dropped by the slot), so gaps show drops.
    pub seq: u64,
    /// The picture, RGB.
    pub image: RgbImage,
}

/// What went wrong with a video source or frame; each message says what to check.
#[derive(Debug, thiserror::Error)]
pub enum VideoError {
    /// The URL could not be parsed at all.
    #[error("video source URL {url} is not a valid URL: {reason}")]
    BadUrl {
        /// The URL, credentials redacted.
        url: String,
        /// The parser's reason.
        reason: String,
    },
    /// The URL's scheme is not one we can read.
    #[error("video source URL scheme `{scheme}` is not supported: use rtsp:// for an H.264 RTSP camera or http:// for MJPEG")]
    UnsupportedScheme {
        /// The scheme as given.
        scheme: String,
    },
    /// `spawn_source` was called outside a tokio runtime.
    #[error("video sources run on tokio: call spawn_source from within a tokio runtime")]
    NoRuntime,
    /// The options contradict each other.
    #[error("invalid video source options: {0}")]
    BadOptions(String),
    /// Could not connect or the server refused the request.
    #[error("could not connect to {url}: {reason}; check the address, port, credentials and that the camera is on")]
    Connect {
        /// The URL, credentials redacted.
        url: String,
        /// Why.
        reason: String,
    },
    /// The server answered, but not with something we can stream.
    #[error("{url} does not serve a stream we can read: {reason}")]
    Protocol {
        /// The URL, credentials redacted.
        url: String,
        /// Why.
        reason: String,
    },
    /// The stream ended or the connection was closed.
    #[error("{url}: the stream ended (the server closed the connection)")]
    EndOfStream {
        /// The URL, credentials redacted.
        url: String,
    },
    /// No frame arrived for too long.
    #[error("{url}: no frame for {seconds:.1} s; the camera or the network stalled")]
    Stalled {
        /// The URL, credentials redacted.
        url: String,
        /// How long we waited.
        seconds: f64,
    },
    /// A JPEG image could not be decoded.
    #[error("JPEG could not be decoded: {0}")]
    Jpeg(String),
    /// H.264 data could not be decoded.
    #[error("H.264 could not be decoded: {0}")]
    H264(String),
    /// A picture is larger than we accept.
    #[error("picture of {width}×{height} pixels exceeds the limit of {max_pixels} pixels; lower the camera's resolution")]
    TooLarge {
        /// Width in pixels.
        width: u64,
        /// Height in pixels.
        height: u64,
        /// The limit.
        max_pixels: u64,
    },
    /// Decoding kept failing for many frames in a row.
    #[error("{url}: {count} frames in a row failed to decode, last: {last}")]
    PersistentDecodeErrors {
        /// The URL, credentials redacted.
        url: String,
        /// How many in a row.
        count: u32,
        /// The last error's message.
        last: String,
    },
}

/// Largest picture we decode: 8192² pixels (a 4 × 4K mosaic fits; a corrupt header claiming
/// 65535 × 65535 does not get a 12 GiB buffer).
pub const MAX_PIXELS: u64 = 8192 * 8192;

/// `Err(TooLarge)` if a `width × height` picture is over [`MAX_PIXELS`] (or empty).
fn check_size(width: u64, height: u64) -> Result<(), VideoError> {
    if width == 0 || height == 0 || width * height > MAX_PIXELS {
        return Err(VideoError::TooLarge { width, height, max_pixels: MAX_PIXELS });
    }
    Ok(())
}

/// The current wall-clock time in Unix seconds.
fn unix_now() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)
}
