//! The hand-over point between a video source and its consumer: one pending frame at most.
//!
//! Live video must never queue: a detector that takes 80 ms on a 25 fps stream would fall further
//! behind with every frame. So a new frame replaces a pending one (the replaced one is counted as
//! dropped) and the consumer always gets the newest picture.

use std::sync::{Arc, Mutex, MutexGuard};

use serde::Serialize;
use tokio::sync::Notify;

use super::VideoFrame;

/// Counts of what passed through a [`FrameSlot`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, utoipa::ToSchema)]
pub struct SlotStats {
    /// Frames pushed.
    pub received: u64,
    /// Frames replaced by a newer one before they were taken.
    pub dropped: u64,
}

#[derive(Default)]
struct SlotState {
    pending: Option<VideoFrame>,
    closed: bool,
    stats: SlotStats,
}

/// Newest-wins single-frame slot: a producer [`push`](FrameSlot::push)es, a consumer awaits
/// [`next`](FrameSlot::next).
pub struct FrameSlot {
    state: Mutex<SlotState>,
    changed: Notify,
}

impl FrameSlot {
    /// An empty, open slot.
    pub fn new() -> Arc<FrameSlot> {
        Arc::new(FrameSlot { state: Mutex::new(SlotState::default()), changed: Notify::new() })
    }

    /// Offers a frame; a frame still pending is replaced and counted as dropped. Frames pushed after
    /// [`close`](FrameSlot::close) are dropped too.
    pub fn push(&self, frame: VideoFrame) {
        let mut state = self.lock();
        state.stats.received += 1;
        if state.closed {
            state.stats.dropped += 1;
            return;
        }
        if state.pending.replace(frame).is_some() {
            state.stats.dropped += 1;
        }
        drop(state);
        // notify_one stores a permit when nobody waits yet, so a push racing with next() is not lost.
        self.changed.notify_one();
    }

    /// The pending frame, waiting for one if there is none; `None` once the slot is closed and empty.
    pub async fn next(&self) -> Option<VideoFrame> {
        loop {
            {
                let mut state = self.lock();
                if let Some(frame) = state.pending.take() {
                    return Some(frame);
                }
                if state.closed {
                    return None;
                }
            }
            self.changed.notified().await;
        }
    }

    /// Closes the slot: a pending frame can still be taken, then [`next`](FrameSlot::next) gives `None`.
    pub fn close(&self) {
        self.lock().closed = true;
        self.changed.notify_waiters();
        self.changed.notify_one();
    }

    /// Whether [`close`](FrameSlot::close) was called.
    pub fn is_closed(&self) -> bool {
        self.lock().closed
    }

    /// Frames received and dropped so far.
    pub fn stats(&self) -> SlotStats {
        self.lock().stats
    }

    fn lock(&self) -> MutexGuard<'_, SlotState> {
        // A panic while holding this lock cannot leave the state inconsistent (plain field writes),
        // so a poisoned lock is still usable.
        self.state.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}
