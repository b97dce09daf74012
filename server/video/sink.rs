//! Where decoded frames of one source go: the [`FrameSlot`], plus the bookkeeping behind
//! [`SourceStatus`] (counts, size, rate, state) and the stall watchdog's "last frame" clock.
//!
//! It is shared by the source's network task (state changes) and its decode thread (frames), so it
//! is a mutex around plain data; every operation holds the lock for a few field updates only.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use sitetwin_tracking::image::RgbImage;

use super::source::{SourceState, SourceStatus};
use super::{FrameSlot, VideoFrame};

/// Frames over which the rate is measured.
const RATE_WINDOW: usize = 30;
/// Smallest step by which a timestamp is pushed past the previous one (1 µs, the storage unit).
const MIN_STEP: f64 = 1e-6;

pub(crate) struct FrameSink {
    slot: Arc<FrameSlot>,
    state: Mutex<SinkState>,
}

struct SinkState {
    status: SourceStatus,
    seq: u64,
    arrivals: VecDeque<Instant>,
    last_frame_at: Instant,
    session_first_frame_at: Option<Instant>,
}

impl FrameSink {
    pub(crate) fn new(slot: Arc<FrameSlot>, shown_url: String) -> Self {
        let status = SourceStatus {
            state: SourceState::Connecting,
            url: shown_url,
            last_error: None,
            frames: 0,
            skipped: 0,
            reconnects: 0,
            fps: None,
            width: None,
            height: None,
            last_frame_t: None,
        };
        let state = SinkState { status, seq: 0, arrivals: VecDeque::new(), last_frame_at: Instant::now(), session_first_frame_at: None };
        FrameSink { slot, state: Mutex::new(state) }
    }

    /// Hands a decoded frame to the slot. `t` is made strictly increasing: a stream whose clock
    /// steps back (a re-anchored RTP timeline, a camera's clock being set) gets the previous
    /// frame's time plus 1 µs until it catches up.
    pub(crate) fn push(&self, t: f64, image: RgbImage) {
        let now = Instant::now();
        let frame = {
            let mut s = self.lock();
            let t = match s.status.last_frame_t {
                Some(last) if t <= last => last + MIN_STEP,
                _ => t,
            };
            let seq = s.seq;
            s.seq += 1;
            s.status.frames += 1;
            s.status.last_frame_t = Some(t);
            s.status.width = Some(image.width());
            s.status.height = Some(image.height());
            s.status.state = SourceState::Streaming;
            s.last_frame_at = now;
            s.session_first_frame_at.get_or_insert(now);
            s.arrivals.push_back(now);
            if s.arrivals.len() > RATE_WINDOW {
                s.arrivals.pop_front();
            }
            s.status.fps = rate(&s.arrivals);
            VideoFrame { t, seq, image }
        };
        self.slot.push(frame);
    }

    /// Counts a frame skipped before decoding (decoder busy, or waiting for a key frame after one).
    pub(crate) fn count_skipped(&self) {
        self.lock().status.skipped += 1;
    }

    /// A new connection attempt starts: the stall clock restarts and the rate is measured afresh.
    pub(crate) fn begin_session(&self, is_reconnect: bool) {
        let mut s = self.lock();
        s.status.state = SourceState::Connecting;
        if is_reconnect {
            s.status.reconnects += 1;
        }
        s.last_frame_at = Instant::now();
        s.session_first_frame_at = None;
        s.arrivals.clear();
        s.status.fps = None;
    }

    /// The session ended with `error`; we wait before the next attempt.
    pub(crate) fn backing_off(&self, error: String) {
        let mut s = self.lock();
        s.status.state = SourceState::BackingOff;
        s.status.last_error = Some(error);
        s.status.fps = None;
    }

    pub(crate) fn stopped(&self) {
        let mut s = self.lock();
        s.status.state = SourceState::Stopped;
        s.status.fps = None;
        drop(s);
        self.slot.close();
    }

    /// Time since the last frame, or since the session began if it has none yet.
    pub(crate) fn since_last_frame(&self) -> Duration {
        self.lock().last_frame_at.elapsed()
    }

    /// How long the current session has been delivering frames (`None` before its first).
    pub(crate) fn streaming_for(&self) -> Option<Duration> {
        self.lock().session_first_frame_at.map(|t| t.elapsed())
    }

    pub(crate) fn status(&self) -> SourceStatus {
        self.lock().status.clone()
    }

    fn lock(&self) -> MutexGuard<'_, SinkState> {
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

/// Frames per second over the arrival window (needs two arrivals).
fn rate(arrivals: &VecDeque<Instant>) -> Option<f64> {
    let (first, last) = (arrivals.front()?, arrivals.back()?);
    let span = last.duration_since(*first).as_secs_f64();
    (arrivals.len() >= 2 && span > 0.0).then(|| (arrivals.len() - 1) as f64 / span)
}
