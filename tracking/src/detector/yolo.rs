//! The output layouts of YOLOv8 / YOLO11 ONNX exports, and decoding one image's output into
//! candidate boxes.
//!
//! ultralytics exports one tensor `[N, C, A]`: for each of the `A` anchors (strides 8, 16, 32:
//! `(H/8)(W/8) + (H/16)(W/16) + (H/32)(W/32)`, 8400 at 640×640) the rows `cx, cy, w, h` in input
//! pixels, then one sigmoid score per class; a pose model appends `K × 3` rows `x, y, visibility`
//! (no objectness row in either, unlike YOLOv5). YOLO11 exports the same layout. Some tools
//! transpose it to `[N, A, C]`; both are read, told apart by which axis has the anchor count.
//! Anything else (YOLOv5's `[N, A, 5 + nc]`, NMS-free `[N, 300, 6]` end-to-end exports, a class
//! count that does not match the model's names) is refused with the shape in the message, because
//! decoding it anyway would produce plausible-looking nonsense.

use super::error::DetectorError;
use crate::detection::COCO17_KEYPOINTS;

/// What the model predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Boxes and class scores.
    Detect,
    /// Boxes, one class (person) and COCO-17 keypoints.
    Pose,
}

/// How one image's output is laid out in memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputLayout {
    /// Detection or pose.
    pub task: Task,
    /// Number of classes (score rows).
    pub classes: usize,
    /// Keypoints per box (0 for detection, 17 for pose).
    pub keypoints: usize,
    /// Number of anchors.
    pub anchors: usize,
    /// `true` for `[N, C, A]` (ultralytics' own), `false` for `[N, A, C]`.
    pub channels_first: bool,
}

/// The anchor count of a YOLOv8/11 head for an input of `width × height` (strides 8, 16, 32; a
/// stride-2 convolution rounds up).
pub fn anchor_count(width: u32, height: u32) -> usize {
    [8u32, 16, 32].iter().map(|s| (width.div_ceil(*s) * height.div_ceil(*s)) as usize).sum()
}

impl OutputLayout {
    /// Recognises the layout from the output shape. `shape` is `[N, d1, d2]` (dimensions may be −1
    /// when dynamic); `classes` is the number of class names in the model's metadata; `keypoints`
    /// the metadata's `kpt_shape` (pose models), `None` for detection.
    pub fn recognise(shape: &[i64], anchors: usize, classes: usize, keypoints: Option<(usize, usize)>) -> Result<Self, DetectorError> {
        let refuse = |reason: String| DetectorError::Layout { shape: shape.to_vec(), reason };
        if shape.len() != 3 {
            return Err(refuse(format!("expected 3 dimensions [N, 4 + classes (+ keypoints·3), {anchors}]")));
        }
        let (task, kpts) = match keypoints {
            None => (Task::Detect, 0),
            Some((k, 3)) if k == COCO17_KEYPOINTS => (Task::Pose, k),
            Some((k, d)) => {
                return Err(refuse(format!("pose keypoints {k}×{d}; sitetwin reads COCO-17 keypoints with visibility (17×3)")));
            }
        };
        let channels = 4 + classes + 3 * kpts;
        let (d1, d2) = (shape[1], shape[2]);
        let is = |d: i64, n: usize| d == n as i64;
        // A dynamic anchor axis (−1) is accepted: the actual output is checked on every run.
        let channels_first = if is(d1, channels) && (is(d2, anchors) || d2 < 0) {
            true
        } else if is(d2, channels) && (is(d1, anchors) || d1 < 0) {
            false
        } else {
            let what = match task {
                Task::Detect => format!("4 box rows + {classes} class scores"),
                Task::Pose => format!("4 box rows + {classes} class score + {kpts}×3 keypoint rows"),
            };
            let hint = if d1 == 300 || d2 == 6 { " (an NMS-free end-to-end export? export with `nms=False`, or a YOLOv8/YOLO11 model)" } else { "" };
            return Err(refuse(format!("expected [N, {channels}, {anchors}] or [N, {anchors}, {channels}] ({what}){hint}")));
        };
        Ok(OutputLayout { task, classes, keypoints: kpts, anchors, channels_first })
    }

    /// Values per image: channels × anchors.
    pub fn channels(&self) -> usize {
        4 + self.classes + 3 * self.keypoints
    }

    /// The shape one run of `batch` images must return.
    pub fn expected_shape(&self, batch: usize) -> [usize; 3] {
        if self.channels_first { [batch, self.channels(), self.anchors] } else { [batch, self.anchors, self.channels()] }
    }

    /// Checks an actual output shape for `batch` images.
    pub fn check(&self, shape: &[i64], batch: usize) -> Result<(), DetectorError> {
        let expected = self.expected_shape(batch);
        if shape.len() != 3 || shape.iter().zip(expected).any(|(d, e)| *d != e as i64) {
            return Err(DetectorError::Layout {
                shape: shape.to_vec(),
                reason: format!("the model declared a layout that a run of {batch} image(s) must return as {expected:?}"),
            });
        }
        Ok(())
    }

    /// Value of row `channel` at `anchor` in one image's output.
    #[inline]
    fn at(&self, image: &[f32], channel: usize, anchor: usize) -> f32 {
        if self.channels_first { image[channel * self.anchors + anchor] } else { image[anchor * self.channels() + channel] }
    }
}

/// One anchor's prediction that passed the score filter, in input pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// `[x1, y1, x2, y2]` in model-input pixels.
    pub bbox: [f32; 4],
    /// The best class score.
    pub score: f32,
    /// Index of the best class.
    pub class: usize,
    /// `[x, y, visibility]` per keypoint in input pixels (empty for detection).
    pub keypoints: Vec<[f32; 3]>,
}

/// The candidates of one image's output (`layout.channels() · layout.anchors` values) whose best
/// class and its score `keep(class, score)` accepts — the confidence and class filters, applied
/// here so that thousands of background anchors are never materialised. One class per anchor,
/// the best (ultralytics' `multi_label=False`); the first of equal scores wins, as `argmax` does.
/// An anchor whose box or keypoints are not finite (a broken model) is skipped rather than passed
/// on as a NaN box.
pub fn decode(layout: &OutputLayout, image: &[f32], keep: impl Fn(usize, f32) -> bool) -> Vec<Candidate> {
    debug_assert_eq!(image.len(), layout.channels() * layout.anchors);
    let mut out = Vec::new();
    for a in 0..layout.anchors {
        let mut class = 0;
        let mut score = f32::NEG_INFINITY;
        for c in 0..layout.classes {
            let s = layout.at(image, 4 + c, a);
            if s > score {
                score = s;
                class = c;
            }
        }
        if !keep(class, score) {
            continue;
        }
        let [cx, cy, w, h] = [0, 1, 2, 3].map(|r| layout.at(image, r, a));
        let first_kpt = 4 + layout.classes;
        let keypoints: Vec<[f32; 3]> = (0..layout.keypoints).map(|k| [0, 1, 2].map(|i| layout.at(image, first_kpt + 3 * k + i, a))).collect();
        if ![cx, cy, w, h].iter().chain(keypoints.iter().flatten()).all(|v| v.is_finite()) {
            continue;
        }
        out.push(Candidate { bbox: [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0], score, class, keypoints });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made output of `anchors` anchors with the given `(anchor, rows)` set, others zero.
    fn tensor(layout: &OutputLayout, set: &[(usize, Vec<f32>)]) -> Vec<f32> {
        let c = layout.channels();
        let mut t = vec![0.0; c * layout.anchors];
        for (a, rows) in set {
            for (ch, v) in rows.iter().enumerate() {
                let i = if layout.channels_first { ch * layout.anchors + a } else { a * c + ch };
                t[i] = *v;
            }
        }
        t
    }

    #[test]
    fn anchor_count_of_640_is_8400() {
        assert_eq!(anchor_count(640, 640), 8400);
        assert_eq!(anchor_count(640, 384), 80 * 48 + 40 * 24 + 20 * 12);
    }

    #[test]
    fn both_detect_layouts_decode_to_the_same_candidates() {
        for (shape, first) in [([1, 6, 8], true), ([1, 8, 6], false)] {
            let layout = OutputLayout::recognise(&shape, 8, 2, None).unwrap();
            assert_eq!((layout.task, layout.channels_first), (Task::Detect, first));
            let t = tensor(&layout, &[(2, vec![100.0, 50.0, 20.0, 10.0, 0.1, 0.9]), (5, vec![10.0, 10.0, 4.0, 4.0, 0.3, 0.2])]);
            let c = decode(&layout, &t, |_, s| s > 0.25);
            assert_eq!(c.len(), 2);
            assert_eq!((c[0].bbox, c[0].score, c[0].class), ([90.0, 45.0, 110.0, 55.0], 0.9, 1));
            assert_eq!((c[1].bbox, c[1].score, c[1].class), ([8.0, 8.0, 12.0, 12.0], 0.3, 0));
            assert!(c[0].keypoints.is_empty());
            // The class filter sees the best class only: class 0 alone drops anchor 2.
            assert_eq!(decode(&layout, &t, |k, s| k == 0 && s > 0.25).len(), 1);
            // A NaN box is skipped, not passed on.
            let t = tensor(&layout, &[(1, vec![f32::NAN, 5.0, 2.0, 2.0, 0.9, 0.0])]);
            assert!(decode(&layout, &t, |_, s| s > 0.25).is_empty());
        }
    }

    #[test]
    fn pose_layout_reads_17_keypoints_in_both_orders() {
        for shape in [[1i64, 56, 4], [1, 4, 56]] {
            let layout = OutputLayout::recognise(&shape, 4, 1, Some((17, 3))).unwrap();
            assert_eq!(layout.task, Task::Pose);
            let mut rows = vec![50.0, 60.0, 10.0, 20.0, 0.8];
            rows.extend((0..17).flat_map(|k| [k as f32, 100.0 + k as f32, 0.5]));
            let c = decode(&layout, &tensor(&layout, &[(3, rows)]), |_, s| s > 0.25);
            assert_eq!(c.len(), 1);
            assert_eq!(c[0].bbox, [45.0, 50.0, 55.0, 70.0]);
            assert_eq!(c[0].keypoints.len(), 17);
            assert_eq!(c[0].keypoints[16], [16.0, 116.0, 0.5]);
        }
    }

    #[test]
    fn other_shapes_are_refused_naming_the_shape() {
        let err = OutputLayout::recognise(&[1, 8400, 85], 8400, 80, None).unwrap_err().to_string();
        assert!(err.contains("[1, 8400, 85]") && err.contains("[N, 84, 8400]"), "{err}");
        let err = OutputLayout::recognise(&[1, 300, 6], 8400, 80, None).unwrap_err().to_string();
        assert!(err.contains("nms=False"), "{err}");
        assert!(OutputLayout::recognise(&[1, 84], 8400, 80, None).is_err());
        let err = OutputLayout::recognise(&[1, 38, 8400], 8400, 1, Some((11, 3))).unwrap_err().to_string();
        assert!(err.contains("COCO-17"), "{err}");
        // Dynamic batch and anchors are accepted at load time.
        assert!(OutputLayout::recognise(&[-1, 84, -1], 8400, 80, None).unwrap().channels_first);
        let layout = OutputLayout::recognise(&[-1, 84, 8400], 8400, 80, None).unwrap();
        assert!(layout.check(&[2, 84, 8400], 2).is_ok());
        assert!(layout.check(&[1, 84, 8400], 2).is_err());
    }
}
