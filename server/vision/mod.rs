//! Cameras that send images instead of detections (issue #9): the server pulls their stream (or is
//! pushed their JPEG frames), runs its own detector, and feeds the result to the same ingest as a
//! detection camera.
//!
//! [`detector_service`] holds the ONNX sessions on threads of their own, shared by every camera
//! and batching across them; [`feed`] is one camera's path from its newest-wins slot to the ingest;
//! the sources themselves (RTSP, MJPEG, JPEG decoding) are in [`crate::video`]. This module keeps
//! one feed per camera whose entry has a `video` block, in step with the stored cameras: a feed when
//! the camera is stored, a new one when it is replaced (its stream or its motion setting may have
//! changed), none once deleted. The block is what marks a camera as one whose detections the server
//! makes: its tracker then takes YOLO's score scale ([`TrackerConfig::for_yolo`]), and a block
//! without a `url` is how a camera that pushes JPEG frames is declared.
//!
//! [`TrackerConfig::for_yolo`]: sitetwin_tracking::TrackerConfig::for_yolo
//!
//! Without a configured detector the server runs as before: cameras that need one say so in their
//! video status, and pushed frames are refused with the flag to set.

pub mod detector_service;
pub mod feed;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

pub use detector_service::{DetectorService, DetectorSettings, DetectorSummary};
pub use feed::{Feed, FeedStatus, FeedTarget};
use sitetwin_tracking::camera::VideoSettings;

use crate::ingest::Ingest;
use crate::storage::cameras::CameraRow;
use crate::video::{FrameSlot, SourceOptions, VideoFrame, spawn_source};

/// Why a pushed frame was not taken.
#[derive(Debug, Clone, PartialEq)]
pub enum PushError {
    /// The server runs no detector.
    NoDetector,
    /// The camera pulls its own stream; pushing besides it would interleave two clocks.
    Pulls,
    /// The camera's entry has no `video` block: it is a detection camera.
    NotVideo,
    /// The frame is not later than the camera's previous one.
    NotAfter {
        /// The frame's time.
        t: f64,
        /// The previous frame's.
        previous: f64,
    },
}

impl std::fmt::Display for PushError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PushError::NoDetector => f.write_str(NO_DETECTOR),
            PushError::Pulls => {
                f.write_str("this camera's entry has a video url: the server pulls its stream itself, so frames cannot also be pushed")
            }
            PushError::NotVideo => {
                f.write_str("this camera's entry has no \"video\" block: add \"video\": {} (no url) to push it JPEG frames, or send detections")
            }
            PushError::NotAfter { t, previous } => {
                write!(f, "the frame's time {t} is not after the camera's previous frame ({previous}): send each camera's frames in time order")
            }
        }
    }
}

const NO_DETECTOR: &str = "this server runs no detector, so it cannot use images: start it with --detector-model MODEL.onnx \
     (and --onnx-runtime PATH/libonnxruntime.so, e.g. from scripts/onnx_venv.sh), or send detections instead";

struct Entry {
    /// Who the feed's frames are for: a renamed or resized camera gets a new feed.
    target: FeedTarget,
    settings: VideoSettings,
    feed: Option<Feed>,
    /// Time of the last pushed frame: the next must be later (a camera's frames are a time-ordered
    /// stream, and the answer should say so rather than the feed dropping it silently).
    last_pushed_t: f64,
}

/// Every camera's feed, and the detector they share.
pub struct Vision {
    detector: Option<Arc<DetectorService>>,
    ingest: Arc<Ingest>,
    options: SourceOptions,
    cameras: Mutex<HashMap<String, Entry>>,
}

impl std::fmt::Debug for Vision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Vision").field("detector", &self.detector).finish_non_exhaustive()
    }
}

impl Vision {
    /// The service; `detector` is `None` when the server runs none.
    pub fn new(detector: Option<Arc<DetectorService>>, ingest: Arc<Ingest>, options: SourceOptions) -> Arc<Vision> {
        Arc::new(Vision { detector, ingest, options, cameras: Mutex::new(HashMap::new()) })
    }

    /// The detector, for status pages.
    pub fn detector(&self) -> Option<DetectorSummary> {
        self.detector.as_ref().map(|d| d.summary())
    }

    /// Brings the camera's feed in step with its stored row: started, restarted or stopped. Call on
    /// the runtime after every store of a camera.
    pub fn sync(&self, row: &CameraRow) {
        let mut cameras = self.lock();
        let Some(settings) = &row.record.video else {
            cameras.remove(&row.id);
            return;
        };
        if cameras.get(&row.id).is_some_and(|e| e.serves(row, settings)) {
            return;
        }
        // The old feed (and its stream) stops when it is dropped here.
        cameras.remove(&row.id);
        cameras.insert(row.id.clone(), self.entry(row, settings));
    }

    /// Stops a deleted camera's feed.
    pub fn remove(&self, camera_id: &str) {
        self.lock().remove(camera_id);
    }

    /// Stops the feeds of a deleted site's cameras.
    pub fn forget_site(&self, site_id: &str) {
        self.lock().retain(|_, e| e.target.site_id != site_id);
    }

    /// Whether `row` may be pushed frames at all; asked before a frame is decoded, so a refused
    /// camera costs no JPEG decoding.
    pub fn check_push<'a>(&self, row: &'a CameraRow) -> Result<&'a VideoSettings, PushError> {
        if self.detector.is_none() {
            return Err(PushError::NoDetector);
        }
        let settings = row.record.video.as_ref().ok_or(PushError::NotVideo)?;
        if settings.url.is_some() {
            return Err(PushError::Pulls);
        }
        Ok(settings)
    }

    /// Puts a pushed, decoded frame in the camera's slot (replacing one the detector has not taken
    /// yet); returns the frames dropped so far at that slot.
    pub fn push(&self, row: &CameraRow, t: f64, image: sitetwin_tracking::image::RgbImage) -> Result<u64, PushError> {
        let settings = self.check_push(row)?;
        let mut cameras = self.lock();
        if cameras.get(&row.id).is_none_or(|e| !e.serves(row, settings) || e.feed.is_none()) {
            // The row was stored by another server process, or is newer than what `sync` saw.
            cameras.insert(row.id.clone(), self.entry(row, settings));
        }
        let Some(entry) = cameras.get_mut(&row.id) else { return Err(PushError::NoDetector) };
        if t <= entry.last_pushed_t {
            return Err(PushError::NotAfter { t, previous: entry.last_pushed_t });
        }
        let Some(feed) = entry.feed.as_ref() else { return Err(PushError::NoDetector) };
        entry.last_pushed_t = t;
        let slot = feed.slot();
        let seq = slot.stats().received + 1;
        slot.push(VideoFrame { t, seq, image });
        Ok(slot.stats().dropped)
    }

    /// The camera's feed status; `None` for a camera without a `video` block.
    pub fn status(&self, row: &CameraRow) -> Option<FeedStatus> {
        let settings = row.record.video.as_ref()?;
        match self.lock().get(&row.id) {
            Some(Entry { feed: Some(f), .. }) => Some(f.status()),
            _ => Some(needs_detector(settings)),
        }
    }

    fn entry(&self, row: &CameraRow, settings: &VideoSettings) -> Entry {
        Entry { target: target(row), settings: settings.clone(), feed: self.start_feed(row, settings), last_pushed_t: f64::NEG_INFINITY }
    }

    fn start_feed(&self, row: &CameraRow, settings: &VideoSettings) -> Option<Feed> {
        let detector = self.detector.as_ref()?;
        let slot = FrameSlot::new();
        let (source, failed) = match settings.url.as_ref().map(|url| spawn_source(url, slot.clone(), self.options.clone())) {
            None => (None, None),
            Some(Ok(s)) => (Some(s), None),
            Some(Err(e)) => (None, Some(e)),
        };
        let feed = Feed::start(target(row), slot, source, settings.motion_compensation, detector.clone(), self.ingest.clone());
        if let Some(e) = failed {
            // The entry was validated; a URL the sources still refuse is reported, not fatal.
            tracing::warn!(camera = %row.id, error = %e, "cannot pull the camera's stream");
            feed.note_error(format!("cannot pull the stream: {e}"));
        }
        Some(feed)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Entry>> {
        self.cameras.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Entry {
    /// Whether this entry's feed is the one `row` with `settings` needs.
    fn serves(&self, row: &CameraRow, settings: &VideoSettings) -> bool {
        self.settings == *settings && self.target == target(row)
    }
}

fn target(row: &CameraRow) -> FeedTarget {
    FeedTarget { site_id: row.site_id.clone(), camera_id: row.id.clone(), camera_name: row.name.clone(), size: (row.record.width, row.record.height) }
}

fn needs_detector(settings: &VideoSettings) -> FeedStatus {
    FeedStatus {
        state: "needs a detector".into(),
        detail: Some(NO_DETECTOR.into()),
        motion_compensation: settings.motion_compensation,
        ..FeedStatus::default()
    }
}
