//! Detector and ReID settings as the server's configuration file gives them. Defaults follow
//! ultralytics' `predict` (conf 0.25, IoU 0.7, 300 detections), so a model behaves here as it does
//! in `yolo predict`; one intra-op thread, because the server runs one detector per core and
//! batches cameras rather than splitting one frame over threads.

use std::path::PathBuf;

use serde::Deserialize;

use super::error::DetectorError;

/// How to load and run a YOLO detection or pose model.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// The `.onnx` file (`yolo export model=yolo11n.pt format=onnx`).
    pub model: PathBuf,
    /// The ONNX Runtime shared library (`libonnxruntime.so.*`); `None` falls back to `ORT_DYLIB_PATH`.
    pub runtime: Option<PathBuf>,
    /// Candidates whose best class score is not above this are dropped (ultralytics: 0.25).
    pub conf_threshold: f32,
    /// Boxes of one class overlapping a better one by more than this IoU are suppressed (ultralytics predict: 0.7).
    pub iou_threshold: f32,
    /// Keep only these class names (`None`: all classes of the model).
    pub classes: Option<Vec<String>>,
    /// At most this many detections per frame, best first (ultralytics: 300).
    pub max_detections: usize,
    /// ONNX Runtime intra-op threads for one run (1: one core per detector).
    pub intra_threads: usize,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            model: PathBuf::new(),
            runtime: None,
            conf_threshold: 0.25,
            iou_threshold: 0.7,
            classes: None,
            max_detections: 300,
            intra_threads: 1,
        }
    }
}

impl DetectorConfig {
    /// The default settings for `model`.
    pub fn new(model: impl Into<PathBuf>) -> Self {
        DetectorConfig { model: model.into(), ..Default::default() }
    }

    /// With the runtime library at `path`.
    pub fn with_runtime(mut self, path: impl Into<PathBuf>) -> Self {
        self.runtime = Some(path.into());
        self
    }

    /// With only these classes kept.
    pub fn with_classes<S: Into<String>>(mut self, names: impl IntoIterator<Item = S>) -> Self {
        self.classes = Some(names.into_iter().map(Into::into).collect());
        self
    }

    /// Refuses values that cannot mean anything (rather than clamping them silently).
    pub fn validate(&self) -> Result<(), DetectorError> {
        if !(0.0..1.0).contains(&self.conf_threshold) {
            return Err(DetectorError::Config(format!("conf_threshold {} must be in [0, 1)", self.conf_threshold)));
        }
        if !(self.iou_threshold > 0.0 && self.iou_threshold <= 1.0) {
            return Err(DetectorError::Config(format!("iou_threshold {} must be in (0, 1]", self.iou_threshold)));
        }
        if self.classes.as_ref().is_some_and(Vec::is_empty) {
            return Err(DetectorError::Config("classes is empty, so nothing would be detected; leave it out to keep every class".into()));
        }
        if self.max_detections == 0 {
            return Err(DetectorError::Config("max_detections must be at least 1".into()));
        }
        validate_threads(self.intra_threads)
    }
}

/// How to load and run an appearance-embedding (ReID) model on detection crops.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReidConfig {
    /// The `.onnx` file: input `[N, 3, H, W]` RGB crops, output `[N, D]` embeddings.
    pub model: PathBuf,
    /// The ONNX Runtime library, as for the detector (one per process).
    pub runtime: Option<PathBuf>,
    /// Per-channel mean subtracted after scaling to [0, 1] (ImageNet models: 0.485, 0.456, 0.406).
    pub mean: [f32; 3],
    /// Per-channel divisor after the mean (ImageNet models: 0.229, 0.224, 0.225).
    pub std: [f32; 3],
    /// ONNX Runtime intra-op threads.
    pub intra_threads: usize,
}

impl Default for ReidConfig {
    fn default() -> Self {
        ReidConfig { model: PathBuf::new(), runtime: None, mean: [0.0; 3], std: [1.0; 3], intra_threads: 1 }
    }
}

impl ReidConfig {
    /// The default settings (plain RGB / 255) for `model`.
    pub fn new(model: impl Into<PathBuf>) -> Self {
        ReidConfig { model: model.into(), ..Default::default() }
    }

    /// Refuses a zero or non-finite `std`, a non-finite `mean`, zero threads.
    pub fn validate(&self) -> Result<(), DetectorError> {
        if self.std.iter().any(|s| !s.is_finite() || *s == 0.0) || self.mean.iter().any(|m| !m.is_finite()) {
            return Err(DetectorError::Config(format!("ReID mean {:?} / std {:?} must be finite, std non-zero", self.mean, self.std)));
        }
        validate_threads(self.intra_threads)
    }
}

fn validate_threads(threads: usize) -> Result<(), DetectorError> {
    if threads == 0 {
        return Err(DetectorError::Config("intra_threads must be at least 1".into()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_ultralytics_predict_and_unknown_keys_are_refused() {
        let c: DetectorConfig = toml::from_str("model = \"m.onnx\"\nclasses = [\"person\"]").unwrap();
        assert_eq!(c, DetectorConfig::new("m.onnx").with_classes(["person"]));
        assert_eq!((c.conf_threshold, c.iou_threshold, c.max_detections, c.intra_threads), (0.25, 0.7, 300, 1));
        c.validate().unwrap();
        assert!(toml::from_str::<DetectorConfig>("model = \"m.onnx\"\nconf = 0.5").is_err());
    }

    #[test]
    fn meaningless_values_are_refused() {
        let bad = DetectorConfig { iou_threshold: 0.0, ..DetectorConfig::new("m") };
        assert!(bad.validate().unwrap_err().to_string().contains("iou_threshold"));
        let bad = DetectorConfig { conf_threshold: 1.5, ..DetectorConfig::new("m") };
        assert!(bad.validate().is_err());
        let bad = DetectorConfig::new("m").with_classes(Vec::<String>::new());
        assert!(bad.validate().unwrap_err().to_string().contains("classes is empty"));
        let bad = ReidConfig { std: [1.0, 0.0, 1.0], ..ReidConfig::new("r") };
        assert!(bad.validate().is_err());
    }
}
