//! Time synchronisation of several cameras' frames: a bounded re-ordering window.
//!
//! Cameras deliver frames with their own latency and jitter. Fusion wants them in timestamp order,
//! but waiting forever for a straggler would stall the live picture. Frames are held until the
//! newest timestamp seen is `latency` seconds past them, then released in order; a frame older than
//! one already released is *late*: it is handed back at once, marked so, and the caller decides
//! (fusion takes it without prediction; a live server may count and drop it).
//!
//! When each camera delivers its own frames in time order (one connection per camera, as a live
//! server receives them), waiting the whole window is needless: once every camera that is still
//! sending (heard from within the window) has passed a time, nothing earlier can come from it. Frames
//! pushed with [`ReorderBuffer::push_from`] are released at that *watermark* — the oldest of the active
//! cameras' newest timestamps — or at the window's bound, whichever is later. The window then only
//! bounds the wait for a camera that lags or falls silent, and the live picture is as fresh as its
//! slowest camera, not a fixed window behind the fastest. (Stream processors call this a per-source
//! watermark.)
//!
//! A camera's watermark runs a little ahead of its newest frame: cameras deliver frames at a steady
//! rate, so the next one will be about a frame period later, and nothing in between can come. The
//! watermark is its newest time plus [`NEXT_FRAME_SHARE`] of the shortest of its recent frame
//! intervals — so a time is released once each camera has passed it *or will next deliver a frame
//! after it*, and a tick need not wait up to a whole frame period for the slowest camera's next
//! frame. A frame that comes sooner than that (a camera that speeds up) is late, and handled as
//! late frames are.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

struct Held<T> {
    t: f64,
    seq: u64,
    item: T,
}

impl<T> PartialEq for Held<T> {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl<T> Eq for Held<T> {}
impl<T> PartialOrd for Held<T> {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl<T> Ord for Held<T> {
    // Reversed: the heap's top is the earliest frame (ties by arrival).
    fn cmp(&self, o: &Self) -> Ordering {
        o.t.total_cmp(&self.t).then(o.seq.cmp(&self.seq))
    }
}

/// A frame handed back by the buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct Released<T> {
    /// Its timestamp.
    pub t: f64,
    /// The frame.
    pub item: T,
    /// Older than a frame already released.
    pub late: bool,
}

/// The share of a camera's shortest recent frame interval by which its watermark runs ahead of its
/// newest frame: margin for timestamp jitter of a quarter period.
pub const NEXT_FRAME_SHARE: f64 = 0.75;

/// Recent intervals kept per source.
const INTERVALS: usize = 8;

/// What the watermark knows of one source: its newest time and its recent frame intervals.
#[derive(Debug, Clone, Copy)]
struct SourceClock {
    newest: f64,
    intervals: [f64; INTERVALS],
    seen: usize,
}

impl SourceClock {
    const NEW: SourceClock = SourceClock { newest: f64::NEG_INFINITY, intervals: [f64::INFINITY; INTERVALS], seen: 0 };

    fn observe(&mut self, t: f64) {
        if t > self.newest {
            if self.newest.is_finite() {
                self.intervals[self.seen % INTERVALS] = t - self.newest;
                self.seen += 1;
            }
            self.newest = t;
        }
    }

    /// The earliest time its next frame is expected at.
    fn watermark(&self) -> f64 {
        let shortest = self.intervals.iter().copied().fold(f64::INFINITY, f64::min);
        if shortest.is_finite() { self.newest + NEXT_FRAME_SHARE * shortest } else { self.newest }
    }
}

/// See the module docs.
pub struct ReorderBuffer<T> {
    latency: f64,
    held: BinaryHeap<Held<T>>,
    seq: u64,
    newest: f64,
    released: f64,
    /// Per source, for the watermark (`push_from` only).
    sources: Vec<SourceClock>,
}

impl<T> ReorderBuffer<T> {
    /// A buffer that waits `latency` seconds (of timestamps, not wall time) for stragglers.
    pub fn new(latency: f64) -> Self {
        ReorderBuffer {
            latency: latency.max(0.0),
            held: BinaryHeap::new(),
            seq: 0,
            newest: f64::NEG_INFINITY,
            released: f64::NEG_INFINITY,
            sources: Vec::new(),
        }
    }

    /// Frames held.
    pub fn len(&self) -> usize {
        self.held.len()
    }

    /// Nothing held.
    pub fn is_empty(&self) -> bool {
        self.held.is_empty()
    }

    /// Adds a frame (non-finite timestamps are refused: `None`); returns what may be released now.
    pub fn push(&mut self, t: f64, item: T) -> Option<Vec<Released<T>>> {
        if !self.holds(t) {
            return Self::reject(t, item);
        }
        self.held.push(Held { t, seq: self.seq, item });
        self.seq += 1;
        self.newest = self.newest.max(t);
        let until = self.newest - self.latency;
        Some(self.release(|h| h.t <= until))
    }

    /// Adds a frame of `source`, whose frames come in time order, and releases up to the watermark
    /// (see the module docs). A frame older than its own source's newest is held like any other,
    /// but the watermark may already have passed it, and then it is late.
    pub fn push_from(&mut self, source: usize, t: f64, item: T) -> Option<Vec<Released<T>>> {
        if t.is_finite() {
            // Even a late frame tells when its source runs: a camera that joins behind the others
            // is late at first, and from then on the watermark waits for it.
            if self.sources.len() <= source {
                self.sources.resize(source + 1, SourceClock::NEW);
            }
            self.sources[source].observe(t);
        }
        if !self.holds(t) {
            return Self::reject(t, item);
        }
        self.held.push(Held { t, seq: self.seq, item });
        self.seq += 1;
        self.newest = self.newest.max(t);
        let bound = self.newest - self.latency;
        // Sources heard from within the window; the others are not waited for.
        let watermark = self.sources.iter().filter(|c| c.newest >= bound).map(SourceClock::watermark).fold(f64::INFINITY, f64::min);
        let until = bound.max(watermark);
        let out = self.release(|h| h.t <= until);
        // Time has passed `until` even where no frame was: a frame older than it is late now.
        self.released = self.released.max(until);
        Some(out)
    }

    /// Every frame before this time has been released (or will be late): steps up to it are final.
    pub fn released_through(&self) -> f64 {
        self.released
    }

    /// Whether a frame at `t` is held; otherwise [`Self::reject`] says why.
    fn holds(&self, t: f64) -> bool {
        t.is_finite() && t >= self.released
    }

    /// A frame not held: refused (`None`) when its time is not finite, handed back late otherwise.
    fn reject(t: f64, item: T) -> Option<Vec<Released<T>>> {
        t.is_finite().then(|| vec![Released { t, item, late: true }])
    }

    /// Releases everything held, in order (end of input).
    pub fn flush(&mut self) -> Vec<Released<T>> {
        self.release(|_| true)
    }

    fn release(&mut self, ready: impl Fn(&Held<T>) -> bool) -> Vec<Released<T>> {
        let mut out = Vec::new();
        while self.held.peek().is_some_and(&ready) {
            let Some(h) = self.held.pop() else { break };
            self.released = self.released.max(h.t);
            out.push(Released { t: h.t, item: h.item, late: false });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn releases_in_order_within_the_window_and_flags_stragglers() {
        let mut b = ReorderBuffer::new(0.1);
        assert!(b.push(1.00, "a").unwrap().is_empty());
        assert!(b.push(0.98, "b").unwrap().is_empty());
        let out = b.push(1.07, "c").unwrap();
        assert!(out.is_empty());
        let out: Vec<_> = b.push(1.12, "d").unwrap().into_iter().map(|r| r.item).collect();
        assert_eq!(out, ["b", "a"]);
        let late = b.push(0.99, "e").unwrap();
        assert!(late[0].late && late[0].item == "e");
        assert!(b.push(f64::NAN, "x").is_none());
        let rest: Vec<_> = b.flush().into_iter().map(|r| r.item).collect();
        assert_eq!(rest, ["c", "d"]);
    }

    fn items<T>(r: Option<Vec<Released<T>>>) -> Vec<T> {
        r.unwrap().into_iter().map(|r| r.item).collect()
    }

    #[test]
    fn in_order_sources_release_at_the_slowest_active_source() {
        let mut b = ReorderBuffer::new(0.2);
        assert_eq!(items(b.push_from(0, 1.00, "a0")), ["a0"], "a lone in-order source holds nothing back");
        assert!(items(b.push_from(1, 1.02, "b0")).is_empty(), "source 0 has not passed 1.02 yet");
        assert_eq!(items(b.push_from(0, 1.04, "a1")), ["b0"], "both sources passed 1.02");
        // Source 0 now has an interval (0.04): its next frame is expected after 1.04 + 0.03, so
        // source 1's frame at 1.06 need not wait for it.
        assert_eq!(items(b.push_from(1, 1.06, "b1")), ["a1", "b1"]);
        assert!(b.released_through() >= 1.06);
        assert_eq!(items(b.push_from(0, 1.08, "a2")), ["a2"], "source 1 is next expected after 1.06 + 0.03");
        assert_eq!(items(b.push_from(1, 1.10, "b2")), ["b2"], "source 0 is next expected after 1.08 + 0.03");
        // Source 1 falls silent: once the window has passed its newest frame it is not waited for.
        assert!(items(b.push_from(0, 1.20, "a3")).is_empty());
        assert_eq!(items(b.push_from(0, 1.34, "a4")), ["a3", "a4"]);
        let late = b.push_from(1, 1.14, "b3").unwrap();
        assert!(late[0].late, "the silent source's old frame is late once passed");
        assert!(b.push_from(2, f64::NAN, "x").is_none());
    }

    #[test]
    fn a_source_that_joins_behind_the_others_is_waited_for_after_its_first_late_frame() {
        let mut b = ReorderBuffer::new(1.0);
        for (k, t) in [0.0, 0.1, 0.2].into_iter().enumerate() {
            b.push_from(0, t, k);
        }
        let first = b.push_from(1, 0.21, 100).unwrap();
        assert!(first[0].late, "source 0 alone had released up to 0.275");
        assert!(items(b.push_from(0, 0.3, 3)).is_empty(), "now the watermark waits for source 1 (next after 0.31)");
        assert_eq!(items(b.push_from(1, 0.31, 101)), [3, 101]);
    }

    #[test]
    fn a_source_that_speeds_up_past_its_watermark_is_late_not_lost() {
        let mut b = ReorderBuffer::new(1.0);
        for (k, t) in [0.0, 0.1, 0.2].into_iter().enumerate() {
            b.push_from(0, t, k);
            b.push_from(1, t + 0.05, 10 + k);
        }
        // Source 0 is expected next after 0.2 + 0.075; source 1 after 0.25 + 0.075.
        assert!(b.released_through() >= 0.27);
        let r = b.push_from(0, 0.22, 99).unwrap();
        assert!(r.len() == 1 && r[0].late && r[0].item == 99, "a frame sooner than its camera's rate is handed back late");
    }
}
