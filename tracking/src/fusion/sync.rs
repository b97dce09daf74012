//! Time synchronisation of several cameras' frames: a bounded re-ordering window.
//!
//! Cameras deliver frames with their own latency and jitter. Fusion wants them in timestamp order,
//! but waiting forever for a straggler would stall the live picture. Frames are held until the
//! newest timestamp seen is `latency` seconds past them, then released in order; a frame older than
//! one already released is *late*: it is handed back at once, marked so, and the caller decides
//! (fusion takes it without prediction; a live server may count and drop it).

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
}

impl<T> ReorderBuffer<T> {
    /// A buffer that waits `latency` seconds (of timestamps, not wall time) for stragglers.
    pub fn new(latency: f64) -> Self {
        ReorderBuffer { latency: latency.max(0.0), held: BinaryHeap::new(), seq: 0, newest: f64::NEG_INFINITY, released: f64::NEG_INFINITY }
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
        if !t.is_finite() {
            return None;
        }
        if t < self.released {
            return Some(vec![Released { t, item, late: true }]);
        }
        self.held.push(Held { t, seq: self.seq, item });
        self.seq += 1;
        self.newest = self.newest.max(t);
        let until = self.newest - self.latency;
        Some(self.release(|h| h.t <= until))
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
}
