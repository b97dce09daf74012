//! How well the shipped calibration explains the annotations, per camera: the annotated ground
//! position projected into the image against the box bottom-centre (pixels), and the box
//! bottom-centre's ray intersected with z = 0 against the annotated position (metres, ground
//! plane). Boxes cut by the image border are left out (their bottom is the border's).

use nalgebra::{Point3, Vector2};
use serde::Serialize;

use super::outputs::{clear_of_border, foot};
use super::{CAMERAS, WildtrackImport};
use crate::error::{Result, TrackingError};
use crate::metrics3d::percentile;

/// One camera's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraCheck {
    /// Camera name.
    pub camera: String,
    /// Boxes compared.
    pub boxes: u64,
    /// Median pixel distance, projected ground position ↔ box bottom-centre.
    pub median_projection_px: f64,
    /// Median ground-plane distance, back-projected box bottom-centre ↔ annotated position, metres.
    pub median_ground_m: f64,
    /// 90th percentile of the same, metres.
    pub p90_ground_m: f64,
}

/// Percentile of unsorted data; NaN when empty.
fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    percentile(&v, q)
}

/// The figures for every camera of an import (using its cameras' extrinsics).
pub fn check_calibration(import: &WildtrackImport) -> Result<Vec<CameraCheck>> {
    let mut out = Vec::new();
    for (view, record) in import.cameras.cameras.iter().enumerate().take(CAMERAS.len()) {
        let cam = record.camera()?.ok_or_else(|| TrackingError::Input(format!("camera {} has no extrinsics", record.id)))?;
        let (mut px, mut ground) = (Vec::new(), Vec::new());
        for p in import.frames.iter().flat_map(|f| &f.people) {
            let Some(b) = p.boxes[view].filter(clear_of_border) else { continue };
            let f = foot(&b);
            let site = Point3::from(p.position);
            if let Some(q) = cam.project(&site) {
                px.push(((q.x - f[0]).powi(2) + (q.y - f[1]).powi(2)).sqrt());
            }
            if let Some((o, d)) = cam.pixel_to_ray(&Vector2::new(f[0], f[1]))
                && d.z < -1e-9
            {
                let s = -o.z / d.z;
                let hit = o + d * s;
                ground.push(((hit.x - site.x).powi(2) + (hit.y - site.y).powi(2)).sqrt());
            }
        }
        out.push(CameraCheck {
            camera: record.id.clone(),
            boxes: px.len() as u64,
            median_projection_px: quantile(px, 0.5),
            median_ground_m: quantile(ground.clone(), 0.5),
            p90_ground_m: quantile(ground, 0.9),
        });
    }
    Ok(out)
}
