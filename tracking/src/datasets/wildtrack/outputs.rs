//! Building the importer's outputs from the annotations: detections (with optional drop-out and
//! jitter), truth, calibration correspondences and the ground map.

use nalgebra::Point3;
use serde::Serialize;
use sitetwin_registration::PointCloud;

use super::noise::Noise;
use super::{AnnotatedFrame, CAMERAS, FPS, GRID_COLS, GRID_ORIGIN, GRID_ROWS, GRID_SPACING, HEIGHT, ImportCounts, MAP_MARGIN, MAX_MAP_POINTS, WIDTH, WildtrackOptions};
use crate::camera::Correspondence;
use crate::error::{Result, TrackingError};
use crate::io::objects::{FusedObject, ObjectsLine, method};

/// One detection of `detections.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectionRecord {
    /// `[x1, y1, x2, y2]`, pixels, inside the image.
    pub bbox: [f64; 4],
    /// Always 1 (annotations).
    pub score: f64,
    /// Always `person`.
    pub class: String,
}

/// One line of `detections.jsonl` (DESIGN.md format).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectionsLine {
    /// Camera name.
    pub camera: String,
    /// Frame index (see the module docs).
    pub frame: u64,
    /// Seconds.
    pub t: f64,
    /// The boxes.
    pub detections: Vec<DetectionRecord>,
}

impl DetectionsLine {
    /// One JSON line (no newline).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// Seconds of an annotated frame.
fn time_of(f: &AnnotatedFrame) -> f64 {
    f.number as f64 / FPS
}

/// Clips a box to the image's pixel extent `[0, W−1] × [0, H−1]`.
fn clip(b: [f64; 4]) -> [f64; 4] {
    let (w, h) = ((WIDTH - 1) as f64, (HEIGHT - 1) as f64);
    [b[0].clamp(0.0, w), b[1].clamp(0.0, h), b[2].clamp(0.0, w), b[3].clamp(0.0, h)]
}

/// All detection lines, sorted by `t` then camera (view order). The generator is consumed in a
/// fixed order (frames, views, people), one drop draw per box and four jitter draws per kept box
/// when jittering, so a seed always gives the same files.
pub(crate) fn detections(frames: &[AnnotatedFrame], o: &WildtrackOptions, counts: &mut ImportCounts) -> Vec<DetectionsLine> {
    let mut noise = Noise::new(o.seed);
    let step5 = frames.iter().all(|f| f.number % 5 == 0);
    let mut out = Vec::with_capacity(frames.len() * CAMERAS.len());
    for f in frames {
        for (view, camera) in CAMERAS.iter().enumerate() {
            let mut dets = Vec::new();
            for p in &f.people {
                let Some(b) = p.boxes[view] else { continue };
                counts.boxes += 1;
                if o.drop > 0.0 && noise.uniform() < o.drop {
                    counts.dropped += 1;
                    continue;
                }
                let mut b = b;
                if o.jitter > 0.0 {
                    b = b.map(|c| c + o.jitter * noise.normal());
                }
                let mut c = clip(b);
                // Jitter may cross the sides; keep a valid (possibly thin) box.
                if c[2] < c[0] {
                    c.swap(0, 2);
                }
                if c[3] < c[1] {
                    c.swap(1, 3);
                }
                dets.push(DetectionRecord { bbox: c, score: 1.0, class: "person".into() });
            }
            counts.detections += dets.len() as u64;
            out.push(DetectionsLine {
                camera: camera.to_string(),
                frame: if step5 { f.number / 5 } else { f.number },
                t: time_of(f),
                detections: dets,
            });
        }
    }
    out
}

/// The truth stream.
pub(crate) fn truth(frames: &[AnnotatedFrame]) -> Vec<ObjectsLine> {
    frames
        .iter()
        .map(|f| ObjectsLine {
            t: time_of(f),
            objects: f
                .people
                .iter()
                .map(|p| FusedObject {
                    id: format!("p{}", p.person_id),
                    class: "person".into(),
                    position: p.position,
                    covariance: None,
                    velocity: None,
                    method: method::TRUTH.into(),
                    predicted: false,
                    degraded: false,
                    sources: Vec::new(),
                })
                .collect(),
        })
        .collect()
}

/// Whether a box is clear of the image border by a pixel (its bottom is the person's, not the
/// border's).
pub(crate) fn clear_of_border(b: &[f64; 4]) -> bool {
    b[0] >= 1.0 && b[1] >= 1.0 && b[2] <= (WIDTH - 2) as f64 && b[3] <= (HEIGHT - 2) as f64
}

/// Box bottom-centre, the foot point.
pub(crate) fn foot(b: &[f64; 4]) -> [f64; 2] {
    [0.5 * (b[0] + b[2]), b[3]]
}

/// `k` correspondences of one view by farthest-point sampling in pixel space (module docs).
pub(crate) fn correspondences(frames: &[AnnotatedFrame], view: usize, k: usize) -> Vec<Correspondence> {
    let mut cands: Vec<Correspondence> = Vec::new();
    for f in frames {
        for p in &f.people {
            if let Some(b) = p.boxes[view].filter(clear_of_border) {
                cands.push(Correspondence { pixel: foot(&b), site: p.position });
            }
        }
    }
    let d2 = |a: &[f64; 2], b: &[f64; 2]| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
    let centre = [(WIDTH as f64 - 1.0) / 2.0, (HEIGHT as f64 - 1.0) / 2.0];
    let mut chosen: Vec<Correspondence> = Vec::with_capacity(k);
    // Squared pixel distance of each candidate to the nearest chosen one.
    let mut nearest: Vec<f64> = cands.iter().map(|c| -d2(&c.pixel, &centre)).collect();
    while chosen.len() < k {
        // First pick: the candidate nearest the centre (largest −d²); then the farthest from all
        // chosen. Ties go to the earliest candidate, so the result is deterministic.
        let Some((best, &score)) = nearest.iter().enumerate().fold(None, |acc: Option<(usize, &f64)>, (i, v)| match acc {
            Some((_, b)) if *b >= *v => acc,
            _ => Some((i, v)),
        }) else {
            break;
        };
        if !chosen.is_empty() && score <= 0.0 {
            break; // only duplicates of chosen pixels remain
        }
        let pick = cands[best];
        chosen.push(pick);
        for (c, n) in cands.iter().zip(nearest.iter_mut()) {
            let d = d2(&c.pixel, &pick.pixel);
            *n = if chosen.len() == 1 { d } else { n.min(d) };
        }
    }
    chosen
}

/// The z = 0 ground grid over the dataset grid and every annotated position, plus the margin.
pub(crate) fn ground_map(frames: &[AnnotatedFrame], spacing: f64) -> Result<PointCloud> {
    let mut lo = GRID_ORIGIN;
    let mut hi = [GRID_ORIGIN[0] + GRID_SPACING * (GRID_COLS - 1) as f64, GRID_ORIGIN[1] + GRID_SPACING * (GRID_ROWS - 1) as f64];
    for p in frames.iter().flat_map(|f| &f.people) {
        for c in 0..2 {
            lo[c] = lo[c].min(p.position[c]);
            hi[c] = hi[c].max(p.position[c]);
        }
    }
    let (x0, y0) = (lo[0] - MAP_MARGIN, lo[1] - MAP_MARGIN);
    let nx = ((hi[0] + MAP_MARGIN - x0) / spacing).floor() + 1.0;
    let ny = ((hi[1] + MAP_MARGIN - y0) / spacing).floor() + 1.0;
    if nx * ny > MAX_MAP_POINTS as f64 {
        return Err(TrackingError::Input(format!("map spacing {spacing} m gives {} points, more than {MAX_MAP_POINTS}", nx * ny)));
    }
    let (nx, ny) = (nx as usize, ny as usize);
    let mut points = Vec::with_capacity(nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            points.push(Point3::new(x0 + i as f64 * spacing, y0 + j as f64 * spacing, 0.0));
        }
    }
    Ok(PointCloud::from_points(points))
}
