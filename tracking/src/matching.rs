//! Association costs as pure functions on cost matrices (rows = tracks, columns = detections).
//!
//! BoT-SORT's first association cost is built from these in order: [`iou_distance`] of predicted
//! track boxes and detection boxes; [`fuse_score`] (IoU similarity × detection score); and, when
//! embeddings exist, [`fuse_appearance`]: the halved cosine distance, gated by appearance and by
//! proximity (raw IoU distance), and the element-wise minimum with the motion cost.

use crate::assignment::CostMatrix;
use crate::detection::BBox;

/// `1 − IoU` for every (track, detection) pair.
pub fn iou_distance(tracks: &[BBox], dets: &[BBox]) -> CostMatrix {
    let mut m = CostMatrix::filled(tracks.len(), dets.len(), 1.0);
    for (i, t) in tracks.iter().enumerate() {
        for (j, d) in dets.iter().enumerate() {
            m.set(i, j, 1.0 - t.iou(d));
        }
    }
    m
}

/// BoT-SORT's `fuse_score`: `1 − (1 − cost) · score[col]`.
pub fn fuse_score(cost: &mut CostMatrix, scores: &[f64]) {
    cost.map_in_place(|_, j, c| 1.0 - (1.0 - c) * scores[j]);
}

/// Cosine distance `1 − a·b / (|a||b|)`, clamped to `[0, 2]`; 1 (uninformative) when either vector
/// is missing, zero or of a different length.
pub fn cosine_distance(a: Option<&[f32]>, b: Option<&[f32]>) -> f64 {
    let (Some(a), Some(b)) = (a, b) else {
        return 1.0;
    };
    if a.len() != b.len() || a.is_empty() {
        return 1.0;
    }
    let (mut ab, mut aa, mut bb) = (0.0f64, 0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        let (x, y) = (*x as f64, *y as f64);
        ab += x * y;
        aa += x * x;
        bb += y * y;
    }
    if aa <= 0.0 || bb <= 0.0 {
        return 1.0;
    }
    (1.0 - ab / (aa.sqrt() * bb.sqrt())).clamp(0.0, 2.0)
}

/// Cosine distances between track features and detection embeddings.
pub fn embedding_distance(tracks: &[Option<&[f32]>], dets: &[Option<&[f32]>]) -> CostMatrix {
    let mut m = CostMatrix::filled(tracks.len(), dets.len(), 1.0);
    for (i, t) in tracks.iter().enumerate() {
        for (j, d) in dets.iter().enumerate() {
            m.set(i, j, cosine_distance(*t, *d));
        }
    }
    m
}

/// BoT-SORT's IoU/appearance fusion: `emb = cosine / 2`; `emb ← 1` where `emb > appearance_gate` or
/// where the raw IoU distance exceeds `proximity_gate`; result `min(motion, emb)` element-wise.
pub fn fuse_appearance(
    motion: &mut CostMatrix,
    raw_iou: &CostMatrix,
    emb: &CostMatrix,
    proximity_gate: f64,
    appearance_gate: f64,
) {
    motion.map_in_place(|i, j, c| {
        let mut e = emb.get(i, j) / 2.0;
        if e > appearance_gate || raw_iou.get(i, j) > proximity_gate {
            e = 1.0;
        }
        c.min(e)
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fusion_follows_botsort_formulae() {
        let t = [BBox::from_tlwh(0.0, 0.0, 2.0, 1.0)];
        let d = [
            BBox::from_tlwh(1.0, 0.0, 2.0, 1.0),
            BBox::from_tlwh(9.0, 9.0, 1.0, 1.0),
        ];
        let raw = iou_distance(&t, &d);
        assert!((raw.get(0, 0) - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(raw.get(0, 1), 1.0);
        let mut fused = raw.clone();
        fuse_score(&mut fused, &[0.5, 1.0]);
        assert!((fused.get(0, 0) - (1.0 - (1.0 / 3.0) * 0.5)).abs() < 1e-12);
        // Identical embeddings: distance 0, but the far detection is gated out by proximity and the
        // near one passes (raw IoU distance 2/3 > 0.5 gates it too); loosen the gate to see it pass.
        let f = [1.0f32, 0.0];
        let emb = embedding_distance(&[Some(&f)], &[Some(&f), Some(&f)]);
        let mut a = fused.clone();
        fuse_appearance(&mut a, &raw, &emb, 0.5, 0.25);
        assert_eq!(a, fused);
        let mut b = fused.clone();
        fuse_appearance(&mut b, &raw, &emb, 0.7, 0.25);
        assert_eq!(b.get(0, 0), 0.0);
        assert_eq!(b.get(0, 1), fused.get(0, 1));
    }

    #[test]
    fn cosine_distance_handles_missing_and_opposite() {
        assert_eq!(cosine_distance(None, Some(&[1.0])), 1.0);
        assert!((cosine_distance(Some(&[1.0, 0.0]), Some(&[-2.0, 0.0])) - 2.0).abs() < 1e-12);
        assert_eq!(cosine_distance(Some(&[0.0, 0.0]), Some(&[1.0, 0.0])), 1.0);
    }
}
