//! The detector's one error type. Every message says what to do about it: where the runtime
//! library comes from, how to re-export a model whose layout we cannot read, which frame was bad.
//!
//! Errors from ONNX Runtime itself are kept as text, so this type exists (and the configuration
//! parses) without the `onnx` feature.

use std::path::PathBuf;

/// Why loading a model or running detection failed.
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    /// Neither the configuration nor `ORT_DYLIB_PATH` names an ONNX Runtime library.
    #[error(
        "no ONNX Runtime library configured: set the detector's `runtime` path, or set ORT_DYLIB_PATH \
         (run scripts/onnx_venv.sh: it installs one and writes its path to scripts/.venv-onnx/ORT_LIB)"
    )]
    NoRuntime,
    /// The configured runtime library file does not exist.
    #[error("ONNX Runtime library {path} not found: run scripts/onnx_venv.sh or set ORT_DYLIB_PATH")]
    RuntimeNotFound {
        /// The path that was tried.
        path: PathBuf,
    },
    /// The runtime library exists but could not be loaded (wrong file, too old a version).
    #[error(
        "ONNX Runtime library {path} could not be loaded ({message}); it must be onnxruntime 1.31 or newer: \
         run scripts/onnx_venv.sh or set ORT_DYLIB_PATH"
    )]
    RuntimeLoad {
        /// The library path.
        path: PathBuf,
        /// What the loader said.
        message: String,
    },
    /// A process loads one runtime library; a second, different one was asked for.
    #[error("ONNX Runtime is already loaded from {loaded} in this process; {requested} cannot be loaded as well")]
    RuntimeConflict {
        /// The library in use.
        loaded: PathBuf,
        /// The library asked for later.
        requested: PathBuf,
    },
    /// The model file is missing or ONNX Runtime refused it.
    #[error("model {path}: {message}")]
    Model {
        /// The model path.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// The model's output is not one of the YOLO layouts we decode.
    #[error("model output has shape {shape:?}, which is not a YOLOv8/YOLO11 layout: {reason}")]
    Layout {
        /// The output shape (−1 for a dynamic dimension).
        shape: Vec<i64>,
        /// What was expected instead.
        reason: String,
    },
    /// A frame cannot be fed to the model.
    #[error("frame of {width}×{height} pixels: {reason}")]
    Frame {
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
        /// Why.
        reason: String,
    },
    /// ONNX Runtime failed while running the model.
    #[error("inference failed: {0}")]
    Inference(String),
    /// A configuration value is out of range.
    #[error("invalid detector configuration: {0}")]
    Config(String),
}
