//! Reading and writing the tracker's files: MOTChallenge text ([`mot`]), the DESIGN.md JSONL
//! detections of one camera ([`jsonl`]) and the fused-objects / ground-truth stream ([`objects`]).
//! Parsing lives here and nowhere in the tracker, and every malformed record is an error that names
//! the file, the line and what is wrong.
//!
//! Both readers return detections grouped by frame, in increasing frame order
//! ([`FrameDetections`]); frames without detections are simply absent (the caller decides whether to
//! feed empty frames to the tracker: `sitetwin track` does, so the lost buffer counts real frames).

pub mod jsonl;
pub mod mot;
pub mod objects;

use crate::detection::Detection;
use crate::gmc::Affine2;

/// All detections of one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameDetections {
    /// Frame number in the input's own numbering (MOTChallenge: 1-based).
    pub frame: u64,
    /// Timestamp in seconds, when the input carries one (JSONL `t`).
    pub t: Option<f64>,
    /// The detections.
    pub detections: Vec<Detection>,
    /// Camera motion from the camera's previous frame to this one (pixels, see [`Affine2`]), when
    /// measured: the server's video ingest fills it from the decoded frames
    /// ([`crate::gmc::SparseFlow`]) and writes it into the JSONL line (`"motion"`), so the live
    /// tracker and any later replay of the file compensate the same way. `None` (MOTChallenge
    /// files, detector-only clients) means no compensation.
    pub motion: Option<Affine2>,
}

/// Whether a text looks like JSONL (first non-blank character is `{`) rather than MOTChallenge text.
pub fn looks_like_jsonl(text: &str) -> bool {
    text.trim_start().starts_with('{')
}
