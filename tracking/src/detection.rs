//! The detector's output as the tracker consumes it: one box per object per frame, with a score,
//! an optional class, optional COCO-17 keypoints and an optional appearance embedding.
//!
//! Parsing (MOTChallenge text, JSONL) lives in [`crate::io`], never in the tracker, so the tracker
//! only ever sees validated detections.

/// COCO-17 index of the left ankle.
pub const LEFT_ANKLE: usize = 15;
/// COCO-17 index of the right ankle.
pub const RIGHT_ANKLE: usize = 16;
/// Number of keypoints in the COCO-17 layout.
pub const COCO17_KEYPOINTS: usize = 17;

/// An axis-aligned box in pixels, corners `(x1, y1)` top-left and `(x2, y2)` bottom-right.
///
/// The pixel convention is the caller's (MOTChallenge files are 1-based, DESIGN.md detections
/// OpenCV 0-based); the tracker never converts, so output boxes come back in the input's convention.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BBox {
    /// Left edge.
    pub x1: f64,
    /// Top edge.
    pub y1: f64,
    /// Right edge.
    pub x2: f64,
    /// Bottom edge.
    pub y2: f64,
}

impl BBox {
    /// From top-left corner and size (MOTChallenge `x, y, w, h`).
    pub fn from_tlwh(x: f64, y: f64, w: f64, h: f64) -> Self {
        BBox {
            x1: x,
            y1: y,
            x2: x + w,
            y2: y + h,
        }
    }

    /// From centre and size (the Kalman state's `cx, cy, w, h`).
    pub fn from_xywh(cx: f64, cy: f64, w: f64, h: f64) -> Self {
        BBox {
            x1: cx - w / 2.0,
            y1: cy - h / 2.0,
            x2: cx + w / 2.0,
            y2: cy + h / 2.0,
        }
    }

    /// Width (may be 0, never negative for a validated box).
    pub fn width(&self) -> f64 {
        self.x2 - self.x1
    }

    /// Height.
    pub fn height(&self) -> f64 {
        self.y2 - self.y1
    }

    /// Area; 0 for degenerate boxes.
    pub fn area(&self) -> f64 {
        self.width().max(0.0) * self.height().max(0.0)
    }

    /// `[cx, cy, w, h]`.
    pub fn to_xywh(&self) -> [f64; 4] {
        [
            (self.x1 + self.x2) / 2.0,
            (self.y1 + self.y2) / 2.0,
            self.width(),
            self.height(),
        ]
    }

    /// `[x, y, w, h]` with `(x, y)` the top-left corner.
    pub fn to_tlwh(&self) -> [f64; 4] {
        [self.x1, self.y1, self.width(), self.height()]
    }

    /// Bottom centre, the foot point when no ankles are available.
    pub fn bottom_centre(&self) -> [f64; 2] {
        [(self.x1 + self.x2) / 2.0, self.y2]
    }

    /// Intersection over union, computed on continuous coordinates (no `+1` pixel convention, as
    /// ultralytics and py-motmetrics do). 0 when the union is empty.
    pub fn iou(&self, other: &BBox) -> f64 {
        let iw = (self.x2.min(other.x2) - self.x1.max(other.x1)).max(0.0);
        let ih = (self.y2.min(other.y2) - self.y1.max(other.y1)).max(0.0);
        let inter = iw * ih;
        let union = self.area() + other.area() - inter;
        if union > 0.0 { inter / union } else { 0.0 }
    }

    /// The box grown by `ratio` of its size on every side (the "buffered" box of C-BIoU).
    pub fn expanded(&self, ratio: f64) -> BBox {
        let dx = self.width() * ratio;
        let dy = self.height() * ratio;
        BBox {
            x1: self.x1 - dx,
            y1: self.y1 - dy,
            x2: self.x2 + dx,
            y2: self.y2 + dy,
        }
    }
}

/// One keypoint `[u, v, confidence]` in pixels.
pub type Keypoint = [f32; 3];

/// One detection of one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection {
    /// The box.
    pub bbox: BBox,
    /// Detector confidence in `[0, 1]`.
    pub score: f64,
    /// Class name (COCO names, or `equipment`), if the source says.
    pub class: Option<String>,
    /// COCO-17 keypoints (exactly 17 when present).
    pub keypoints: Option<Box<[Keypoint; COCO17_KEYPOINTS]>>,
    /// Appearance embedding (any length; compared by cosine distance, so need not be normalised).
    pub embedding: Option<Vec<f32>>,
}

impl Detection {
    /// A detection with only a box and a score.
    pub fn new(bbox: BBox, score: f64) -> Self {
        Detection {
            bbox,
            score,
            ..Default::default()
        }
    }

    /// The ankle midpoint when both ankles have confidence ≥ `min_conf`, with the lower of the two
    /// confidences. `None` when keypoints are missing or either ankle is not confident.
    pub fn ankle_midpoint(&self, min_conf: f32) -> Option<([f64; 2], f32)> {
        let k = self.keypoints.as_ref()?;
        let (l, r) = (k[LEFT_ANKLE], k[RIGHT_ANKLE]);
        if l[2] >= min_conf && r[2] >= min_conf {
            let p = [
                (l[0] as f64 + r[0] as f64) / 2.0,
                (l[1] as f64 + r[1] as f64) / 2.0,
            ];
            Some((p, l[2].min(r[2])))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iou_of_half_overlapping_unit_boxes_is_one_third() {
        let a = BBox::from_tlwh(0.0, 0.0, 2.0, 1.0);
        let b = BBox::from_tlwh(1.0, 0.0, 2.0, 1.0);
        assert!((a.iou(&b) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(a.iou(&BBox::from_tlwh(5.0, 5.0, 1.0, 1.0)), 0.0);
    }

    #[test]
    fn ankle_midpoint_needs_both_ankles_confident() {
        let mut kp = Box::new([[0.0f32; 3]; COCO17_KEYPOINTS]);
        kp[LEFT_ANKLE] = [10.0, 100.0, 0.9];
        kp[RIGHT_ANKLE] = [20.0, 104.0, 0.3];
        let mut d = Detection::new(BBox::from_tlwh(0.0, 0.0, 30.0, 110.0), 0.9);
        d.keypoints = Some(kp);
        assert_eq!(d.ankle_midpoint(0.5), None);
        assert_eq!(d.ankle_midpoint(0.3), Some(([15.0, 102.0], 0.3)));
    }
}
