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

/// See the module docs.
pub struct ReorderBuffer<T> {
    latency: f64,
    held: BinaryHeap<Held<T>>,
    seq: u64,
    newest: f64,
    released: f64,
    /// Newest timestamp per source, for the watermark (`push_from` only).
    source_newest: Vec<f64>,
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
            source_newest: Vec::new(),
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
        if !self.holds(t) {
            return Self::reject(t, item);
        }
        if self.source_newest.len() <= source {
            self.source_newest.resize(source + 1, f64::NEG_INFINITY);
        }
        self.source_newest[source] = self.source_newest[source].max(t);
        self.held.push(Held { t, seq: self.seq, item });
        self.seq += 1;
        self.newest = self.newest.max(t);
        let bound = self.newest - self.latency;
        // Sources heard from within the window; the others are not waited for.
        let watermark = self.source_newest.iter().copied().filter(|&n| n >= bound).fold(f64::INFINITY, f64::min);
        let until = bound.max(watermark);
        Some(self.release(|h| h.t <= until))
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
        assert_eq!(items(b.push_from(1, 1.06, "b1")), ["a1"]);
        assert_eq!(items(b.push_from(0, 1.10, "a2")), ["b1"]);
        // Source 1 falls silent: once the window has passed its newest frame it is not waited for.
        assert_eq!(items(b.push_from(0, 1.27, "a3")), ["a2", "a3"]);
        let late = b.push_from(1, 1.08, "b2").unwrap();
        assert!(late[0].late, "the silent source's old frame is late once passed");
        assert!(b.push_from(2, f64::NAN, "x").is_none());
    }
}
