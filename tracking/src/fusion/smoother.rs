//! Offline smoothing of fused objects: Rauch–Tung–Striebel over each object's recorded filter states.
//!
//! Live, an object's position is its filter's estimate from what the cameras saw up to now. Offline
//! (`sitetwin fuse`) the later frames are there too. A far worker seen by one camera at a grazing
//! angle is placed to a few tenths of a metre along the ray per frame, and the filter, which must
//! still follow people who turn, averages over about a second of the past; the smoothed estimate
//! also uses the frames after it, and weighs them by the same covariances, so it averages longer
//! along a grazing ray than across it.
//!
//! [`super::Fusion::record_states`] makes the fusion keep every confirmed object's filtered state
//! after each camera frame, with the process model that predicted it there; [`Chains`] holds them
//! per object and runs the backward pass. The states between two records (a fixed output clock) are
//! smoothed as a node without a measurement. Merges and re-entries need nothing special: to the
//! smoother they are updates like any other.

use std::collections::{HashMap, VecDeque};

use super::filter::{CvFilter, Process};

/// One object's filtered state after a camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FilterRecord {
    /// Object id.
    pub id: u64,
    /// Its state after the frame (at the frame's time, or later for a late frame).
    pub filter: CvFilter,
    /// The process model that predicted the object's previous state to this one.
    pub process: Process,
}

/// One object's records, oldest first, with their smoothed states after [`Chains::smooth`].
#[derive(Debug, Default)]
struct Chain {
    records: VecDeque<(CvFilter, Process)>,
    smoothed: VecDeque<CvFilter>,
}

impl Chain {
    /// Index of the last record at or before `t`.
    fn last_at_or_before(&self, t: f64) -> Option<usize> {
        let n = self.records.partition_point(|(f, _)| f.t <= t);
        n.checked_sub(1)
    }
}

/// Every object's records; see the module docs.
#[derive(Debug, Default)]
pub struct Chains {
    chains: HashMap<u64, Chain>,
}

impl Chains {
    /// No records.
    pub fn new() -> Chains {
        Chains::default()
    }

    /// Adds a record after the object's earlier ones. A record older than the object's newest is
    /// ignored (records come in time order from the fusion).
    pub fn push(&mut self, record: FilterRecord) {
        let chain = self.chains.entry(record.id).or_default();
        if chain.records.back().is_some_and(|(f, _)| f.t > record.filter.t) {
            return;
        }
        chain.records.push_back((record.filter, record.process));
    }

    /// Runs the backward pass over every object's records: afterwards [`Chains::at`] answers with
    /// everything pushed so far.
    pub fn smooth(&mut self) {
        for chain in self.chains.values_mut() {
            let n = chain.records.len();
            let mut smoothed = VecDeque::with_capacity(n);
            let Some((newest, _)) = chain.records.back() else { continue };
            smoothed.push_front(newest.clone());
            for k in (0..n - 1).rev() {
                let later = &smoothed[0];
                let s = chain.records[k].0.smoothed_by(later, &chain.records[k + 1].1);
                smoothed.push_front(s);
            }
            chain.smoothed = smoothed;
        }
    }

    /// The smoothed state of object `id` at `t`, as of the last [`Chains::smooth`]. `None` when the
    /// object has no record at or before `t`, or none after it while `t` is past its newest (the
    /// caller keeps its own estimate then).
    pub fn at(&self, id: u64, t: f64) -> Option<CvFilter> {
        let chain = self.chains.get(&id)?;
        let i = chain.last_at_or_before(t)?;
        let smoothed = chain.smoothed.get(i)?;
        if smoothed.t == t {
            return Some(smoothed.clone());
        }
        let (later, process) = (chain.smoothed.get(i + 1)?, &chain.records.get(i + 1)?.1);
        let between = chain.records[i].0.predicted_by(t, process);
        Some(between.smoothed_by(later, process))
    }

    /// Forgets what no query at `t` or later needs: each object's records before its last one at
    /// or before `t`, and objects whose newest record is older than `t` (they are gone).
    pub fn forget_before(&mut self, t: f64) {
        self.chains.retain(|_, chain| chain.records.back().is_some_and(|(f, _)| f.t >= t));
        for chain in self.chains.values_mut() {
            if let Some(i) = chain.last_at_or_before(t) {
                chain.records.drain(..i);
                let drop_smoothed = i.min(chain.smoothed.len());
                chain.smoothed.drain(..drop_smoothed);
            }
        }
    }

    /// Records held, over all objects.
    pub fn len(&self) -> usize {
        self.chains.values().map(|c| c.records.len()).sum()
    }

    /// No records held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix3, Point3, Vector3};

    use super::*;

    const WALK: Process = Process { q_h: 0.3, q_v: 0.1, velocity_tau: f64::INFINITY };

    /// A walker at 1 m/s along x, measured every 0.1 s with alternating ±0.3 m along x.
    fn walk(chains: &mut Chains, id: u64, from: usize, to: usize) -> Vec<CvFilter> {
        let r = Matrix3::from_diagonal(&Vector3::new(0.09, 0.01, 0.01));
        let mut out = Vec::new();
        let mut f = CvFilter::new(from as f64 * 0.1, &Point3::new(from as f64 * 0.1, 0.0, 0.0), &r, 1.5);
        for k in from..to {
            let t = k as f64 * 0.1;
            f = f.predicted_by(t, &WALK);
            let e = if k % 2 == 0 { 0.3 } else { -0.3 };
            f.update(&Point3::new(t + e, 0.0, 0.0), &r);
            chains.push(FilterRecord { id, filter: f.clone(), process: WALK });
            out.push(f.clone());
        }
        out
    }

    #[test]
    fn smoothed_states_are_closer_to_the_truth_than_filtered_ones() {
        let mut chains = Chains::new();
        let filtered = walk(&mut chains, 7, 0, 100);
        chains.smooth();
        let err = |f: &CvFilter, k: usize| (f.position().x - k as f64 * 0.1).abs();
        let (mut raw, mut smooth) = (0.0, 0.0);
        for (k, f) in filtered.iter().enumerate().skip(10).take(80) {
            raw += err(f, k);
            smooth += err(&chains.at(7, k as f64 * 0.1).unwrap(), k);
        }
        assert!(smooth < 0.5 * raw, "smoothed error {smooth} against filtered {raw}");
        // The newest state is the filtered one; no record, no answer.
        assert_eq!(chains.at(7, 9.9).unwrap(), filtered[99]);
        assert!(chains.at(8, 1.0).is_none() && chains.at(7, -0.05).is_none() && chains.at(7, 10.5).is_none());
    }

    #[test]
    fn between_two_records_lies_between_their_smoothed_states() {
        let mut chains = Chains::new();
        walk(&mut chains, 1, 0, 50);
        chains.smooth();
        let (a, b) = (chains.at(1, 20.0 * 0.1).unwrap(), chains.at(1, 21.0 * 0.1).unwrap());
        let mid = chains.at(1, 2.05).unwrap();
        assert_eq!(mid.t, 2.05);
        let (lo, hi) = (a.position().x.min(b.position().x), a.position().x.max(b.position().x));
        assert!(mid.position().x > lo - 1e-9 && mid.position().x < hi + 1e-9, "{} not in [{lo}, {hi}]", mid.position().x);
    }

    #[test]
    fn forgetting_keeps_what_later_queries_need_and_drops_objects_that_ended() {
        let mut chains = Chains::new();
        walk(&mut chains, 1, 0, 50);
        walk(&mut chains, 2, 0, 20);
        chains.smooth();
        let t30 = 30.0 * 0.1;
        let before = chains.at(1, 3.05).unwrap();
        chains.forget_before(t30);
        assert!(chains.at(2, 1.0).is_none(), "object 2 ended at 1.9 s");
        assert_eq!(chains.len(), 20);
        assert_eq!(chains.at(1, 3.05).unwrap(), before);
        // Late or repeated records are ignored.
        let old = chains.at(1, t30).unwrap();
        chains.push(FilterRecord { id: 1, filter: CvFilter::new(1.0, &Point3::origin(), &Matrix3::identity(), 1.0), process: WALK });
        assert_eq!(chains.len(), 20);
        chains.smooth();
        assert_eq!(chains.at(1, t30).unwrap(), old);
    }
}
