//! An optional appearance-embedding (ReID) model run on each detection's crop, filling
//! [`Detection::embedding`] for the tracker's appearance cue.
//!
//! A ReID model (FastReID, OSNet, … exported to ONNX) takes `[N, 3, H, W]` RGB crops (typically
//! 256×128, a person's aspect ratio) and returns `[N, D]`. Crops are the detection boxes clipped to
//! the frame, stretched to the input size (no letterbox: that is how these models are trained)
//! with the same OpenCV-exact bilinear resize, then `(x / 255 − mean) / std`. All crops of a frame
//! go in one run when the batch axis is dynamic. Boxes less than a pixel wide or high after
//! clipping have no appearance and keep `embedding: None`.

use ort::session::Session;

use super::config::ReidConfig;
use super::error::DetectorError;
use super::letterbox::{resize_linear, rgb_to_planar};
use super::onnx::BatchSize;
use super::runtime;
use crate::detection::{BBox, Detection};
use crate::image::RgbImage;

/// A ReID model ready to embed crops.
pub struct OnnxReid {
    session: Session,
    input_name: String,
    input_width: u32,
    input_height: u32,
    batch: BatchSize,
    mean: [f32; 3],
    std: [f32; 3],
}

impl std::fmt::Debug for OnnxReid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "OnnxReid({}×{}, {:?})", self.input_width, self.input_height, self.batch)
    }
}

impl OnnxReid {
    /// Loads the runtime (once per process) and the model; its input must be `[N, 3, H, W]` with
    /// fixed `H, W`, its first output `[N, D]`.
    pub fn load(config: &ReidConfig) -> Result<Self, DetectorError> {
        config.validate()?;
        let model = config.model.as_path();
        let session = runtime::open_session(model, config.runtime.as_deref(), config.intra_threads)?;
        let (input_name, shape) = runtime::image_input(&session, model)?;
        let bad = |message: String| DetectorError::Model { path: model.to_path_buf(), message };
        if shape[2] <= 0 || shape[3] <= 0 {
            return Err(bad(format!("ReID input shape {shape:?} needs a fixed height and width")));
        }
        let (_, out) = runtime::first_output(&session, model)?;
        if out.len() != 2 {
            return Err(DetectorError::Layout { shape: out, reason: "a ReID model returns [N, D] embeddings".into() });
        }
        Ok(OnnxReid {
            session,
            input_name,
            input_width: shape[3] as u32,
            input_height: shape[2] as u32,
            batch: runtime::batch_of(&shape).map_or(BatchSize::Dynamic, BatchSize::Fixed),
            mean: config.mean,
            std: config.std,
        })
    }

    /// Fills `embedding` of every detection of `frame` whose clipped box is at least a pixel.
    pub fn embed(&mut self, frame: &RgbImage, detections: &mut [Detection]) -> Result<(), DetectorError> {
        let (w, h) = (self.input_width as usize, self.input_height as usize);
        let plane = 3 * w * h;
        let crops: Vec<(usize, RgbImage)> = detections.iter().enumerate().filter_map(|(i, d)| crop(frame, &d.bbox).map(|c| (i, c))).collect();
        let group = match self.batch {
            BatchSize::Dynamic => crops.len().max(1),
            BatchSize::Fixed(n) => n,
        };
        for chunk in crops.chunks(group) {
            let batch = if let BatchSize::Fixed(n) = self.batch { n } else { chunk.len() };
            let mut input = vec![0.0f32; batch * plane];
            for (k, (_, c)) in chunk.iter().enumerate() {
                let resized = resize_linear(c, self.input_width, self.input_height);
                rgb_to_planar(resized.as_bytes(), &mut input[k * plane..(k + 1) * plane], self.mean, self.std);
            }
            let embeddings = runtime::run(&mut self.session, &self.input_name, [batch, 3, h, w], &input, |shape, values| match shape {
                [n, d] if *n == batch as i64 && *d > 0 => {
                    Ok(values.chunks_exact(*d as usize).take(chunk.len()).map(<[f32]>::to_vec).collect::<Vec<_>>())
                }
                _ => Err(DetectorError::Layout { shape: shape.to_vec(), reason: format!("a ReID run of {batch} crop(s) must return [{batch}, D]") }),
            })?;
            for ((i, _), e) in chunk.iter().zip(embeddings) {
                detections[*i].embedding = Some(e);
            }
        }
        Ok(())
    }
}

/// The pixels of `bbox` (clipped to the frame, rounded outwards to whole pixels); `None` when
/// less than a pixel remains.
fn crop(frame: &RgbImage, bbox: &BBox) -> Option<RgbImage> {
    let (fw, fh) = (frame.width() as f64, frame.height() as f64);
    if !(bbox.x1.is_finite() && bbox.y1.is_finite() && bbox.x2.is_finite() && bbox.y2.is_finite()) {
        return None;
    }
    let x1 = bbox.x1.clamp(0.0, fw).floor() as u32;
    let y1 = bbox.y1.clamp(0.0, fh).floor() as u32;
    let x2 = bbox.x2.clamp(0.0, fw).ceil() as u32;
    let y2 = bbox.y2.clamp(0.0, fh).ceil() as u32;
    if x2 <= x1 || y2 <= y1 || bbox.width() < 1.0 || bbox.height() < 1.0 {
        return None;
    }
    let (cw, ch) = (x2 - x1, y2 - y1);
    let row = 3 * frame.width() as usize;
    let mut data = Vec::with_capacity(3 * cw as usize * ch as usize);
    for y in y1..y2 {
        let start = y as usize * row + 3 * x1 as usize;
        data.extend_from_slice(&frame.as_bytes()[start..start + 3 * cw as usize]);
    }
    RgbImage::new(cw, ch, data).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crops_are_clipped_and_degenerate_boxes_have_none() {
        let mut frame = RgbImage::filled(10, 8, [0; 3]);
        frame.set_pixel(9, 7, [9, 9, 9]);
        let c = crop(&frame, &BBox { x1: 7.5, y1: 6.2, x2: 30.0, y2: 30.0 }).unwrap();
        assert_eq!((c.width(), c.height()), (3, 2));
        assert_eq!(c.pixel(2, 1), [9, 9, 9]);
        assert!(crop(&frame, &BBox { x1: 20.0, y1: 0.0, x2: 30.0, y2: 5.0 }).is_none());
        assert!(crop(&frame, &BBox { x1: 2.0, y1: 2.0, x2: 2.5, y2: 5.0 }).is_none());
        assert!(crop(&frame, &BBox { x1: f64::NAN, y1: 0.0, x2: 3.0, y2: 3.0 }).is_none());
    }
}
