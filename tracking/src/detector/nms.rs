//! Which candidates become detections: confidence and class filters, then class-aware greedy
//! non-maximum suppression, as ultralytics' `non_max_suppression` does with `multi_label=False`.
//!
//! - a candidate is kept only if its best class score is **above** `conf_threshold` (strict, as
//!   ultralytics' `> conf_thres`) and that best class is allowed — a box whose best class is
//!   filtered out is dropped, not re-labelled with its second-best class;
//! - candidates are sorted by score, best first (a stable sort, so equal scores keep anchor order),
//!   and at most 30 000 (ultralytics' `max_nms`) go into suppression;
//! - a box is suppressed when its IoU with an already kept box **of the same class** is above
//!   `iou_threshold` (strict, as torchvision's `nms`); IoU on continuous coordinates, no `+1`;
//! - at most `max_detections` are kept.

use super::yolo::Candidate;

/// Most candidates sorted into suppression (ultralytics' `max_nms`).
pub const MAX_NMS_CANDIDATES: usize = 30_000;

/// The selection settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Best-class score must be above this.
    pub conf_threshold: f32,
    /// Same-class boxes overlapping a kept one by more than this are suppressed.
    pub iou_threshold: f32,
    /// At most this many detections.
    pub max_detections: usize,
    /// `Some(allowed)`: `allowed[class]` says whether a class is kept; `None` keeps every class.
    pub allowed_classes: Option<Vec<bool>>,
}

impl Selection {
    /// Whether a candidate of best class `class` with score `score` passes the filters.
    pub fn keeps(&self, class: usize, score: f32) -> bool {
        score > self.conf_threshold && self.allowed_classes.as_ref().is_none_or(|a| a.get(class).copied().unwrap_or(false))
    }

    /// The detections among `candidates`, best first.
    pub fn select(&self, mut candidates: Vec<Candidate>) -> Vec<Candidate> {
        candidates.retain(|c| self.keeps(c.class, c.score));
        candidates.sort_by(|a, b| b.score.total_cmp(&a.score));
        candidates.truncate(MAX_NMS_CANDIDATES);
        let mut kept: Vec<Candidate> = Vec::new();
        for c in candidates {
            if kept.len() == self.max_detections {
                break;
            }
            if !kept.iter().any(|k| k.class == c.class && iou(&k.bbox, &c.bbox) > self.iou_threshold) {
                kept.push(c);
            }
        }
        kept
    }
}

/// Intersection over union of two `[x1, y1, x2, y2]` boxes; 0 when the union is empty.
pub fn iou(a: &[f32; 4], b: &[f32; 4]) -> f32 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: &[f32; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    let union = area(a) + area(b) - inter;
    if union > 0.0 { inter / union } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(x: f32, score: f32, class: usize) -> Candidate {
        Candidate { bbox: [x, 0.0, x + 10.0, 10.0], score, class, keypoints: Vec::new() }
    }

    fn selection() -> Selection {
        Selection { conf_threshold: 0.25, iou_threshold: 0.5, max_detections: 300, allowed_classes: None }
    }

    #[test]
    fn iou_closed_form() {
        // Shifted by 5 of 10: intersection 50, union 150.
        assert!((iou(&[0.0, 0.0, 10.0, 10.0], &[5.0, 0.0, 15.0, 10.0]) - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(iou(&[0.0, 0.0, 1.0, 1.0], &[2.0, 2.0, 3.0, 3.0]), 0.0);
        assert_eq!(iou(&[0.0, 0.0, 0.0, 0.0], &[0.0, 0.0, 0.0, 0.0]), 0.0);
    }

    #[test]
    fn overlapping_boxes_of_one_class_keep_the_best() {
        // Shift 2 of 10: IoU 8/12 = 0.67 > 0.5, suppressed; shift 6: IoU 4/16 = 0.25, kept.
        let out = selection().select(vec![cand(2.0, 0.6, 0), cand(0.0, 0.9, 0), cand(6.0, 0.8, 0)]);
        let kept: Vec<(f32, f32)> = out.iter().map(|c| (c.bbox[0], c.score)).collect();
        assert_eq!(kept, [(0.0, 0.9), (6.0, 0.8)]);
    }

    #[test]
    fn suppression_is_per_class_and_strictly_above_the_threshold() {
        let out = selection().select(vec![cand(0.0, 0.9, 0), cand(0.0, 0.8, 1)]);
        assert_eq!(out.len(), 2);
        // IoU exactly 1/3 with a threshold of 1/3 is not "above": both kept.
        let s = Selection { iou_threshold: iou(&[0.0, 0.0, 10.0, 10.0], &[5.0, 0.0, 15.0, 10.0]), ..selection() };
        assert_eq!(s.select(vec![cand(0.0, 0.9, 0), cand(5.0, 0.8, 0)]).len(), 2);
    }

    #[test]
    fn confidence_class_filter_and_maximum() {
        let s = Selection { allowed_classes: Some(vec![false, true]), ..selection() };
        let out = s.select(vec![cand(0.0, 0.9, 0), cand(50.0, 0.25, 1), cand(100.0, 0.3, 1), cand(150.0, 0.4, 2)]);
        assert_eq!(out.iter().map(|c| c.bbox[0]).collect::<Vec<_>>(), [100.0]);
        let s = Selection { max_detections: 2, ..selection() };
        let out = s.select((0..5).map(|i| cand(20.0 * i as f32, 0.3 + 0.1 * i as f32, 0)).collect());
        assert_eq!(out.iter().map(|c| c.bbox[0]).collect::<Vec<_>>(), [80.0, 60.0]);
    }

    #[test]
    fn equal_scores_keep_the_earlier_anchor() {
        let out = selection().select(vec![cand(1.0, 0.7, 0), cand(0.0, 0.7, 0)]);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].bbox[0], 1.0);
    }
}
