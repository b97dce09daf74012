//! A YOLOv8 / YOLO11 detection or pose model run through ONNX Runtime: letterbox → one session run
//! (several frames at once when the model's batch axis is dynamic) → decode → NMS → frame pixels.
//!
//! What the model is comes from the model: input size from its input shape (or its `imgsz`
//! metadata when height and width were exported dynamic), class names from its `names` metadata,
//! pose from its `kpt_shape`, and the output layout from the output shape, checked at load and on
//! every run. A model whose batch axis is fixed at `n` is run `n` frames at a time (the last group
//! padded with grey frames whose results are dropped).
//!
//! Batching is measured, not assumed (`examples/bench_detector.rs`): on the CPU with one intra-op
//! thread a batch of 4 is no faster per frame than 4 single runs (batch-4 / batch-1 frame rates,
//! two runs on a shared 2-core machine: YOLOv8n-sized graph 1.00 and 0.68, the light test model
//! 0.69 and 0.71), because a convolution of one 640×640 image already keeps a core busy and a
//! batch's intermediates outgrow the cache. `detect_batch` is there for accelerators and for
//! fixed-batch exports; on a CPU, one detector per core on single frames is the faster use.

use std::path::Path;

use ort::session::Session;

use super::config::DetectorConfig;
use super::error::DetectorError;
use super::letterbox::{Letterbox, rgb_to_planar};
use super::metadata::{parse_int_list, parse_names};
use super::nms::Selection;
use super::runtime;
use super::yolo::{OutputLayout, Task, anchor_count, decode};
use crate::detection::{BBox, COCO17_KEYPOINTS, Detection, Keypoint};
use crate::image::RgbImage;

/// How many images a model takes per run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BatchSize {
    /// Exactly this many (a static export).
    Fixed(usize),
    /// Any number (`yolo export … dynamic=True`).
    Dynamic,
}

/// What a loaded model is.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorInfo {
    /// Detection or pose.
    pub task: Task,
    /// Model input width in pixels.
    pub input_width: u32,
    /// Model input height in pixels.
    pub input_height: u32,
    /// Class names by class index.
    pub class_names: Vec<String>,
    /// Images per run.
    pub batch: BatchSize,
}

/// A YOLO model ready to detect.
pub struct OnnxDetector {
    session: Session,
    input_name: String,
    info: DetectorInfo,
    layout: OutputLayout,
    selection: Selection,
}

impl std::fmt::Debug for OnnxDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxDetector").field("info", &self.info).field("layout", &self.layout).finish_non_exhaustive()
    }
}

impl OnnxDetector {
    /// Loads the runtime (once per process) and the model, and checks that the model is a YOLO
    /// detection or pose export we can decode.
    pub fn load(config: &DetectorConfig) -> Result<Self, DetectorError> {
        config.validate()?;
        let model = config.model.as_path();
        let session = runtime::open_session(model, config.runtime.as_deref(), config.intra_threads)?;
        let bad = |message: String| DetectorError::Model { path: model.to_path_buf(), message };
        let metadata = session.metadata().map_err(|e| bad(e.to_string()))?;
        let (input_name, input_shape) = runtime::image_input(&session, model)?;
        let (input_width, input_height) = input_size(&input_shape, metadata.custom("imgsz").as_deref(), model)?;
        let (_, output_shape) = runtime::first_output(&session, model)?;
        let keypoints = match metadata.custom("kpt_shape") {
            Some(text) => match parse_int_list("kpt_shape", &text).map_err(bad)?[..] {
                [k, d] => Some((k, d)),
                _ => return Err(bad(format!("metadata kpt_shape {text:?} is not [keypoints, dims]"))),
            },
            None if metadata.custom("task").as_deref() == Some("pose") => Some((COCO17_KEYPOINTS, 3)),
            None => None,
        };
        let class_names = match metadata.custom("names") {
            Some(text) => parse_names(&text).map_err(bad)?,
            // Without names (not an ultralytics export) every non-box row is a class, named by index.
            None => {
                let channels = output_shape.get(1).copied().unwrap_or(0).min(output_shape.get(2).copied().unwrap_or(0));
                let kpt_rows = keypoints.map_or(0, |(k, d)| k * d) as i64;
                (0..(channels - 4 - kpt_rows).max(0)).map(|i| i.to_string()).collect()
            }
        };
        let layout = OutputLayout::recognise(&output_shape, anchor_count(input_width, input_height), class_names.len(), keypoints)?;
        let allowed_classes = match &config.classes {
            None => None,
            Some(wanted) => {
                if let Some(missing) = wanted.iter().find(|w| !class_names.contains(w)) {
                    return Err(DetectorError::Config(format!("class {missing:?} is not one of the model's classes {class_names:?}")));
                }
                Some(class_names.iter().map(|n| wanted.contains(n)).collect())
            }
        };
        let selection = Selection {
            conf_threshold: config.conf_threshold,
            iou_threshold: config.iou_threshold,
            max_detections: config.max_detections,
            allowed_classes,
        };
        let batch = runtime::batch_of(&input_shape).map_or(BatchSize::Dynamic, BatchSize::Fixed);
        let info = DetectorInfo { task: layout.task, input_width, input_height, class_names, batch };
        drop(metadata);
        Ok(OnnxDetector { session, input_name, info, layout, selection })
    }

    /// What the model is.
    pub fn info(&self) -> &DetectorInfo {
        &self.info
    }

    /// The detections of one frame, boxes in frame pixels (0-based, clipped to the frame), best first.
    pub fn detect(&mut self, frame: &RgbImage) -> Result<Vec<Detection>, DetectorError> {
        let mut all = self.detect_batch(&[frame])?;
        Ok(all.pop().unwrap_or_default())
    }

    /// The detections of several frames (e.g. one per camera), in one run when the model's batch
    /// axis allows; the same result as calling [`OnnxDetector::detect`] on each.
    pub fn detect_batch(&mut self, frames: &[&RgbImage]) -> Result<Vec<Vec<Detection>>, DetectorError> {
        let group = match self.info.batch {
            BatchSize::Dynamic => frames.len().max(1),
            BatchSize::Fixed(n) => n,
        };
        let mut results = Vec::with_capacity(frames.len());
        for chunk in frames.chunks(group) {
            results.extend(self.run_group(chunk, group)?);
        }
        Ok(results)
    }

    /// One run over `frames` (at most `group`), padded to `group` for a fixed-batch model.
    fn run_group(&mut self, frames: &[&RgbImage], group: usize) -> Result<Vec<Vec<Detection>>, DetectorError> {
        let (w, h) = (self.info.input_width, self.info.input_height);
        let plane = 3 * w as usize * h as usize;
        let batch = match self.info.batch {
            BatchSize::Dynamic => frames.len(),
            BatchSize::Fixed(_) => group,
        };
        // Grey padding frames for a fixed batch: ultralytics' pad value, results ignored.
        let mut input = vec![super::letterbox::PAD_VALUE as f32 / 255.0; batch * plane];
        let mut boxes = Vec::with_capacity(frames.len());
        for (i, frame) in frames.iter().enumerate() {
            let lb = Letterbox::new(frame.width(), frame.height(), w, h).ok_or_else(|| DetectorError::Frame {
                width: frame.width(),
                height: frame.height(),
                reason: "an empty frame cannot be detected in".into(),
            })?;
            rgb_to_planar(&lb.apply(frame), &mut input[i * plane..(i + 1) * plane], [0.0; 3], [1.0; 3]);
            boxes.push(lb);
        }
        let (layout, selection) = (&self.layout, &self.selection);
        runtime::run(&mut self.session, &self.input_name, [batch, 3, h as usize, w as usize], &input, |shape, values| {
            layout.check(shape, batch)?;
            let per_image = layout.channels() * layout.anchors;
            Ok(boxes
                .iter()
                .enumerate()
                .map(|(i, lb)| {
                    let candidates = decode(layout, &values[i * per_image..(i + 1) * per_image], |c, s| selection.keeps(c, s));
                    selection.select(candidates).into_iter().map(|c| to_detection(c, lb, &self.info.class_names)).collect()
                })
                .collect())
        })
    }
}

/// A selected candidate in frame pixels.
fn to_detection(c: super::yolo::Candidate, lb: &Letterbox, names: &[String]) -> Detection {
    let bbox: BBox = lb.box_to_frame(c.bbox);
    let keypoints = (c.keypoints.len() == COCO17_KEYPOINTS).then(|| {
        let mut k: Box<[Keypoint; COCO17_KEYPOINTS]> = Box::new([[0.0; 3]; COCO17_KEYPOINTS]);
        for (dst, [x, y, v]) in k.iter_mut().zip(c.keypoints) {
            let (fx, fy) = lb.input_to_frame(x as f64, y as f64);
            *dst = [fx as f32, fy as f32, v];
        }
        k
    });
    Detection { bbox, score: c.score as f64, class: names.get(c.class).cloned(), keypoints, embedding: None }
}

/// Input width and height: from the input shape, or its `imgsz` metadata (`[h, w]`) when exported
/// with dynamic height and width.
fn input_size(shape: &[i64], imgsz: Option<&str>, model: &Path) -> Result<(u32, u32), DetectorError> {
    let bad = |message: String| DetectorError::Model { path: model.to_path_buf(), message };
    if shape[2] > 0 && shape[3] > 0 {
        return Ok((shape[3] as u32, shape[2] as u32));
    }
    match imgsz.map(|t| parse_int_list("imgsz", t)).transpose().map_err(bad)?.as_deref() {
        Some([h, w]) if *h > 0 && *w > 0 => Ok((*w as u32, *h as u32)),
        Some([s]) if *s > 0 => Ok((*s as u32, *s as u32)),
        _ => Err(bad(format!("input shape {shape:?} has a dynamic height/width and no `imgsz` metadata says which to use"))),
    }
}
