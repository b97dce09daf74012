//! Object detection from video frames with YOLOv8 / YOLO11 ONNX models, and optional ReID
//! embeddings of the detections, through ONNX Runtime (`ort`, feature `onnx`).
//!
//! One concept per module: [`letterbox`] (frame → model input exactly as ultralytics and OpenCV do
//! it, and boxes back), [`yolo`] (the detect and pose output layouts and their decoding),
//! [`nms`] (confidence and class filters, class-aware NMS), [`metadata`] (the `names` / `imgsz` /
//! `kpt_shape` literals ultralytics embeds), [`config`], [`error`]; with the `onnx` feature,
//! `runtime` (loading the ONNX Runtime library at run time), `onnx` (`OnnxDetector`) and `reid`
//! (`OnnxReid`). The pure parts build without `onnx`, so their tests need no runtime.
//!
//! Results are [`Detection`](crate::detection::Detection)s in frame pixels (0-based continuous
//! coordinates, as OpenCV), with `class: Some(name)` from the model's names and, for pose models,
//! the 17 COCO keypoints, whose ankles (15, 16) give the foot point the 3D stage uses.
//! Every step is checked against a NumPy/OpenCV re-implementation of ultralytics' pipeline
//! (`scripts/yolo_reference.py`, `tests/detector_vs_numpy.rs`).
//!
//! # Using your own model
//!
//! Export it with ultralytics (`pip install ultralytics`), to ONNX, without NMS in the graph:
//!
//! ```text
//! yolo export model=yolo11n.pt format=onnx opset=17 dynamic=True      # detection (80 COCO classes)
//! yolo export model=yolov8n-pose.pt format=onnx opset=17 dynamic=True # pose (person + 17 keypoints)
//! ```
//!
//! - `opset` 17 is read by ONNX Runtime 1.31 (anything from 12 to 21 works);
//! - `dynamic=True` makes the batch axis (and height/width) dynamic, so the frames of several
//!   cameras can go through in one run; the input size then comes from the model's `imgsz`
//!   metadata (640 unless `imgsz=` was given). A static export runs its fixed batch at a time.
//! - keep `half=False` (the input must be float32), `nms=False` (the default: an NMS-free
//!   `[N, 300, 6]` end-to-end output is refused with a message saying so);
//! - the export writes the class names into the model; `classes` in the config selects among them.
//!
//! Then point the configuration at it, e.g. in the server's TOML:
//!
//! ```toml
//! [detector]
//! model = "models/yolo11n.onnx"
//! runtime = "scripts/.venv-onnx/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime.so.1.31.1"
//! conf_threshold = 0.25
//! iou_threshold = 0.7
//! classes = ["person", "truck"]
//! max_detections = 300
//! intra_threads = 1
//! ```
//!
//! `runtime` may be left out when `ORT_DYLIB_PATH` names the library; `scripts/onnx_venv.sh`
//! installs one (the `onnxruntime` 1.31 wheel) and writes its path to `scripts/.venv-onnx/ORT_LIB`.

pub mod config;
pub mod error;
pub mod letterbox;
pub mod metadata;
pub mod nms;
#[cfg(feature = "onnx")]
mod onnx;
#[cfg(feature = "onnx")]
mod reid;
#[cfg(feature = "onnx")]
pub mod runtime;
pub mod yolo;

pub use config::{DetectorConfig, ReidConfig};
pub use error::DetectorError;
#[cfg(feature = "onnx")]
pub use onnx::{BatchSize, DetectorInfo, OnnxDetector};
#[cfg(feature = "onnx")]
pub use reid::OnnxReid;
pub use yolo::Task;
