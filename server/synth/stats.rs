//! Realism statistics: surface density (points per m²) on a horizontal and a vertical reference
//! patch, per sensor. Points are counted within a slab of ±10 cm (3σ of the UAV noise) about the
//! patch's true surface.

use serde::Serialize;
use sitetwin_registration::PointCloud;

use super::layout::BUILDING;
use super::scene::Scene;

/// A reference patch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Patch {
    /// Name in reports.
    pub name: &'static str,
    /// Area, m².
    pub area: f64,
}

/// Densities on the reference patches.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Density {
    /// Open ground in the yard (10 × 10 m), points/m².
    pub horizontal: f64,
    /// Solid part of the building's east wall between a window and the door (3 × 2.7 m), points/m².
    pub vertical: f64,
}

/// Counts `clouds` (site frame) on the two patches.
pub fn density(scene: &Scene, clouds: &[&PointCloud]) -> Density {
    let base = scene.terrain.height(BUILDING.centre().0, BUILDING.centre().1).unwrap_or(0.0);
    let (mut g, mut v) = (0usize, 0usize);
    for c in clouds {
        for p in &c.points {
            if (-30.0..=-20.0).contains(&p.x) && (-15.0..=-5.0).contains(&p.y) {
                if let Some(z) = scene.terrain.height(p.x, p.y) {
                    if (p.z - z).abs() <= 0.1 {
                        g += 1;
                    }
                }
            }
            if (17.5..=20.5).contains(&p.y) && (p.x - BUILDING.x1).abs() <= 0.1 && p.z >= base + 0.2 && p.z <= base + 2.9 {
                v += 1;
            }
        }
    }
    Density { horizontal: g as f64 / 100.0, vertical: v as f64 / 8.1 }
}
