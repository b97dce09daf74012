//! Ground truth on the hypotheses' clock: linear interpolation between the two truth lines that
//! bracket a time, and each true id's path as a polyline for the nearest-path error.
//!
//! An id is interpolated only when both bracketing lines list it (an object that appears or leaves
//! between two ticks is not invented); a time within [`super::Eval3dConfig::tick_tolerance`] of a
//! truth line uses that line as it is. Two truth lines further apart than the maximum gap are not
//! bridged: a step between them is skipped, as is a step outside the truth's time span.

use std::collections::HashMap;

use crate::error::{Result, TrackingError};
use crate::io::objects::ObjectsLine;

/// One true object at the evaluated time.
pub(crate) struct TruthAt<'a> {
    pub id: &'a str,
    pub class: &'a str,
    pub position: [f64; 3],
}

/// Why a step has no truth to be compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Skip {
    /// Before the first or after the last truth line.
    Outside,
    /// Between two truth lines further apart than the maximum gap.
    Gap,
}

/// The truth stream with its time rules.
pub(crate) struct TruthTimeline<'a> {
    lines: &'a [ObjectsLine],
    tolerance: f64,
    max_gap: f64,
}

impl<'a> TruthTimeline<'a> {
    /// `lines` sorted by `t` (as `objects::parse` guarantees); two lines at one time are refused,
    /// since which one is "the truth" would be arbitrary. `max_gap_steps` × the median truth step is
    /// the longest interval bridged.
    pub fn new(lines: &'a [ObjectsLine], tolerance: f64, max_gap_steps: f64) -> Result<Self> {
        if lines.is_empty() {
            return Err(TrackingError::Input("the truth has no lines".into()));
        }
        let mut steps: Vec<f64> = lines.windows(2).map(|w| w[1].t - w[0].t).collect();
        if let Some(w) = lines.windows(2).find(|w| w[1].t - w[0].t <= tolerance) {
            return Err(TrackingError::Input(format!("the truth has two lines at t = {}", w[1].t)));
        }
        steps.sort_by(f64::total_cmp);
        let median = steps.get(steps.len() / 2).copied().unwrap_or(0.0);
        Ok(TruthTimeline { lines, tolerance, max_gap: max_gap_steps * median })
    }

    /// The longest truth interval bridged by interpolation, seconds.
    pub fn max_gap(&self) -> f64 {
        self.max_gap
    }

    /// The truth at time `t`.
    pub fn at(&self, t: f64) -> std::result::Result<Vec<TruthAt<'a>>, Skip> {
        let lines = self.lines;
        let k = lines.partition_point(|l| l.t < t - self.tolerance);
        if let Some(l) = lines.get(k)
            && (l.t - t).abs() <= self.tolerance
        {
            return Ok(l.objects.iter().map(|o| TruthAt { id: &o.id, class: &o.class, position: o.position }).collect());
        }
        if k == 0 || k == lines.len() {
            return Err(Skip::Outside);
        }
        let (a, b) = (&lines[k - 1], &lines[k]);
        if b.t - a.t > self.max_gap {
            return Err(Skip::Gap);
        }
        let w = (t - a.t) / (b.t - a.t);
        let after: HashMap<&str, [f64; 3]> = b.objects.iter().map(|o| (o.id.as_str(), o.position)).collect();
        Ok(a.objects
            .iter()
            .filter_map(|o| {
                let q = after.get(o.id.as_str())?;
                let p = o.position;
                let position = [0, 1, 2].map(|c| p[c] + w * (q[c] - p[c]));
                Some(TruthAt { id: &o.id, class: &o.class, position })
            })
            .collect())
    }

    /// Truth lines with no hypothesis step within half their local tick interval (the producer
    /// skipped a time that has truth). `steps` sorted.
    pub fn ticks_without_steps(&self, steps: &[f64]) -> u64 {
        let lines = self.lines;
        let mut missing = 0;
        for (k, l) in lines.iter().enumerate() {
            let prev = k.checked_sub(1).map(|p| l.t - lines[p].t);
            let next = lines.get(k + 1).map(|n| n.t - l.t);
            let half = match (prev, next) {
                (Some(a), Some(b)) => 0.5 * a.min(b),
                (Some(a), None) | (None, Some(a)) => 0.5 * a,
                (None, None) => 0.0,
            } + self.tolerance;
            let i = steps.partition_point(|s| *s < l.t - half);
            if steps.get(i).is_none_or(|s| *s > l.t + half) {
                missing += 1;
            }
        }
        missing
    }

    /// Each true id's path: pieces of consecutive truth positions (lines next to each other and no
    /// further apart than the maximum gap).
    pub fn paths(&self) -> HashMap<&'a str, Path> {
        let mut out: HashMap<&'a str, Vec<Vec<[f64; 3]>>> = HashMap::new();
        let mut last_seen: HashMap<&'a str, usize> = HashMap::new();
        for (k, l) in self.lines.iter().enumerate() {
            for o in &l.objects {
                let pieces = out.entry(o.id.as_str()).or_default();
                let continues = last_seen
                    .get(o.id.as_str())
                    .is_some_and(|&p| p + 1 == k && l.t - self.lines[p].t <= self.max_gap);
                match pieces.last_mut() {
                    Some(piece) if continues => piece.push(o.position),
                    _ => pieces.push(vec![o.position]),
                }
                last_seen.insert(o.id.as_str(), k);
            }
        }
        out.into_iter().map(|(id, pieces)| (id, Path::new(pieces))).collect()
    }
}

/// Points per chunk of a path piece whose bounding box is tested before its segments.
const CHUNK: usize = 32;

/// One true id's path: polyline pieces, each cut into chunks of [`CHUNK`] segments with their
/// bounding boxes (chunk k holds points k·CHUNK ..= (k+1)·CHUNK, so no segment is lost at an edge).
pub(crate) struct Path {
    pieces: Vec<Vec<[f64; 3]>>,
    /// Per piece, per chunk: (min corner, max corner).
    boxes: Vec<Vec<([f64; 3], [f64; 3])>>,
}

impl Path {
    fn new(pieces: Vec<Vec<[f64; 3]>>) -> Self {
        let boxes = pieces
            .iter()
            .map(|piece| {
                (0..piece.len().saturating_sub(1))
                    .step_by(CHUNK)
                    .map(|start| {
                        let chunk = &piece[start..(start + CHUNK + 1).min(piece.len())];
                        chunk.iter().fold(([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]), |(lo, hi), q| {
                            ([0, 1, 2].map(|c| lo[c].min(q[c])), [0, 1, 2].map(|c| hi[c].max(q[c])))
                        })
                    })
                    .collect()
            })
            .collect();
        Path { pieces, boxes }
    }

    /// Distance from `p` to the nearest point of the path; `planar` ignores z. Chunks whose box
    /// lies farther than the best distance so far (starting at `bound`, a known upper bound) are
    /// skipped; the result is `min(bound, exact distance)`.
    pub fn distance_from(&self, p: &[f64; 3], planar: bool, bound: f64) -> f64 {
        let dims = if planar { 2 } else { 3 };
        let mut best = bound;
        for (piece, boxes) in self.pieces.iter().zip(&self.boxes) {
            if piece.len() == 1 {
                best = best.min(distance(p, &piece[0], planar));
            }
            for (k, (lo, hi)) in boxes.iter().enumerate() {
                let gap2: f64 = (0..dims).map(|c| (lo[c] - p[c]).max(p[c] - hi[c]).max(0.0).powi(2)).sum();
                if gap2.sqrt() > best {
                    continue;
                }
                let start = k * CHUNK;
                for s in piece[start..(start + CHUNK + 1).min(piece.len())].windows(2) {
                    best = best.min(distance_to_segment(p, &s[0], &s[1], dims, planar));
                }
            }
        }
        best
    }
}

fn distance_to_segment(p: &[f64; 3], a: &[f64; 3], b: &[f64; 3], dims: usize, planar: bool) -> f64 {
    let (mut ab2, mut ap_ab) = (0.0, 0.0);
    for c in 0..dims {
        ab2 += (b[c] - a[c]) * (b[c] - a[c]);
        ap_ab += (p[c] - a[c]) * (b[c] - a[c]);
    }
    let u = if ab2 > 0.0 { (ap_ab / ab2).clamp(0.0, 1.0) } else { 0.0 };
    let q = [0, 1, 2].map(|c| a[c] + u * (b[c] - a[c]));
    distance(p, &q, planar)
}

/// Euclidean distance, in the ground plane when `planar`.
pub(crate) fn distance(a: &[f64; 3], b: &[f64; 3], planar: bool) -> f64 {
    distance2(a, b, planar).sqrt()
}

/// Squared Euclidean distance summed as `norm2squared_matrix` sums it (x, y, then z), so gating
/// agrees with py-motmetrics to the last bit.
pub(crate) fn distance2(a: &[f64; 3], b: &[f64; 3], planar: bool) -> f64 {
    let dz = if planar { 0.0 } else { a[2] - b[2] };
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + dz * dz
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pruned_path_distance_equals_brute_force() {
        // A long wandering path in pieces, probed from many points.
        let mut state = 12345u64;
        let mut rnd = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pieces = vec![vec![[5.0, 5.0, 0.0]]];
        let mut piece = Vec::new();
        let mut q = [0.0, 0.0, 0.0];
        for _ in 0..1000 {
            q = [q[0] + rnd() - 0.5, q[1] + rnd() - 0.4, 0.1 * rnd()];
            piece.push(q);
        }
        pieces.push(piece);
        let path = Path::new(pieces.clone());
        for _ in 0..200 {
            let p = [rnd() * 40.0 - 10.0, rnd() * 120.0 - 10.0, rnd()];
            for planar in [false, true] {
                let brute = pieces
                    .iter()
                    .flat_map(|pc| pc.windows(2).map(|s| distance_to_segment(&p, &s[0], &s[1], if planar { 2 } else { 3 }, planar)))
                    .fold(distance(&p, &pieces[0][0], planar), f64::min);
                assert_eq!(path.distance_from(&p, planar, f64::INFINITY), brute);
                assert!(path.distance_from(&p, planar, 0.5) <= 0.5);
            }
        }
    }
}
