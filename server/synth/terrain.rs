//! The terrain: an analytic height function (gentle slopes, spoil mounds, the building pad, the
//! excavation pit with 1:1 walls and a ramp) sampled on a regular grid, and the parry3d
//! [`HeightField`] built from exactly that grid.
//!
//! parry heightfields are y-up in their local frame; the terrain's pose rotates them +90° about x
//! (local y → site z, local z → site −y), so local row i runs from the site's north edge south.
//! [`Terrain::height`] interpolates the same two triangles per cell that parry ray-casts (split along
//! the (i+1, j)–(i, j+1) diagonal), so a point placed "on the ground" is on the ray-cast surface to
//! float precision — workers' feet are exactly where a ray from a camera meets the ground.

use parry3d::math::{Pose, Rotation, Vector};
use parry3d::shape::HeightField;
use parry3d::utils::Array2;

use super::layout::{Rect, MOUNDS, PAD_MARGIN, PIT_DEPTH, PIT_FLOOR, RAMP, ROAD, SITE, BUILDING};

/// Grid spacing of the terrain, metres.
pub const CELL: f64 = 0.5;

/// What the ground is made of at a place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ground {
    /// Topsoil.
    Soil,
    /// Excavated clay (pit and ramp).
    Clay,
    /// Gravel (road, building pad).
    Gravel,
}

/// The terrain grid and its heightfield.
pub struct Terrain {
    nx: usize,
    ny: usize,
    /// Heights in parry row order: index `i * nx + j`, row i at y = y1 − i·CELL, column j at
    /// x = x0 + j·CELL.
    h: Vec<f64>,
    /// The parry shape (local frame, see the module docs).
    pub shape: HeightField,
    /// The shape's pose in the site frame.
    pub pose: Pose,
    extent: Rect,
}

/// The analytic "design" height before gridding.
pub fn analytic_height(x: f64, y: f64) -> f64 {
    let mut z = 0.012 * x + 0.008 * y + 0.35 * (x / 23.0).sin() * (y / 31.0).cos() + 0.15 * (x / 9.0 + y / 13.0).sin();
    for (mx, my, mh, ms) in MOUNDS {
        let d2 = (x - mx).powi(2) + (y - my).powi(2);
        z += mh * (-d2 / (2.0 * ms * ms)).exp();
    }
    // Building pad: flat at the design height of the building's centre, blended over 4 m.
    let (bx, by) = BUILDING.centre();
    let pad_z = 0.012 * bx + 0.008 * by;
    let d = BUILDING.grown(PAD_MARGIN).distance(x, y);
    let w = (1.0 - d / 4.0).clamp(0.0, 1.0);
    z = w * pad_z + (1.0 - w) * z;
    // Pit: floor PIT_DEPTH down, 1:1 walls; ramp strip rising east with 1:1 side slopes.
    let pit = PIT_DEPTH - PIT_FLOOR.distance(x, y);
    let ramp_along = ((RAMP.x1 - x) / (RAMP.x1 - RAMP.x0)).clamp(0.0, 1.0) * PIT_DEPTH;
    let ramp_side = (RAMP.y0 - y).max(0.0).max(y - RAMP.y1);
    let ramp = if x >= RAMP.x0 - 1.0 && x <= RAMP.x1 { ramp_along - ramp_side } else { 0.0 };
    let depth = pit.max(ramp).max(0.0);
    // The pit is dug from the rim level (the local surface at the floor's centre), so the floor is flat.
    let (px, py) = PIT_FLOOR.centre();
    let rim = 0.012 * px + 0.008 * py;
    if depth > 0.0 {
        let blend = (depth / 1.0).min(1.0);
        z = blend * (rim - depth) + (1.0 - blend) * (z - depth);
    }
    z
}

/// The ground material at (x, y).
pub fn ground_at(x: f64, y: f64) -> Ground {
    if ROAD.contains(x, y) || BUILDING.grown(PAD_MARGIN).contains(x, y) {
        Ground::Gravel
    } else if PIT_FLOOR.grown(PIT_DEPTH).contains(x, y) || RAMP.grown(1.0).contains(x, y) {
        Ground::Clay
    } else {
        Ground::Soil
    }
}

impl Terrain {
    /// Samples the analytic heights over the site at [`CELL`] spacing.
    pub fn new() -> Self {
        let extent = SITE;
        let nx = ((extent.x1 - extent.x0) / CELL).round() as usize + 1;
        let ny = ((extent.y1 - extent.y0) / CELL).round() as usize + 1;
        let mut h = vec![0.0; nx * ny];
        for i in 0..ny {
            for j in 0..nx {
                let (x, y) = (extent.x0 + j as f64 * CELL, extent.y1 - i as f64 * CELL);
                h[i * nx + j] = analytic_height(x, y);
            }
        }
        let mut heights = Array2::repeat(ny, nx, 0.0f32);
        for i in 0..ny {
            for j in 0..nx {
                heights[(i, j)] = h[i * nx + j] as f32;
            }
        }
        let (w, d) = ((extent.x1 - extent.x0) as f32, (extent.y1 - extent.y0) as f32);
        let shape = HeightField::new(heights, Vector::new(w, 1.0, d));
        let (cx, cy) = extent.centre();
        let pose = Pose::from_parts(Vector::new(cx as f32, cy as f32, 0.0), Rotation::from_rotation_x(std::f32::consts::FRAC_PI_2));
        Terrain { nx, ny, h, shape, pose, extent }
    }

    /// The site rectangle the terrain covers.
    pub fn extent(&self) -> Rect {
        self.extent
    }

    /// Ground height at (x, y) on the gridded surface (`None` outside the site). Heights are
    /// rounded to f32 as the heightfield stores them.
    pub fn height(&self, x: f64, y: f64) -> Option<f64> {
        let e = &self.extent;
        if !e.contains(x, y) {
            return None;
        }
        let fj = (x - e.x0) / CELL;
        let fi = (e.y1 - y) / CELL;
        let j = (fj.floor() as usize).min(self.nx - 2);
        let i = (fi.floor() as usize).min(self.ny - 2);
        let (u, w) = (fj - j as f64, fi - i as f64);
        let g = |i: usize, j: usize| self.h[i * self.nx + j] as f32 as f64;
        let (h00, h10, h01, h11) = (g(i, j), g(i + 1, j), g(i, j + 1), g(i + 1, j + 1));
        Some(if u + w <= 1.0 {
            h00 + u * (h01 - h00) + w * (h10 - h00)
        } else {
            h11 + (1.0 - u) * (h10 - h11) + (1.0 - w) * (h01 - h11)
        })
    }

    /// Upward unit normal of the gridded surface at (x, y), by central differences.
    pub fn normal(&self, x: f64, y: f64) -> [f64; 3] {
        let e = 0.25;
        let hz = |x: f64, y: f64| self.height(x, y).unwrap_or(0.0);
        let gx = (hz(x + e, y) - hz(x - e, y)) / (2.0 * e);
        let gy = (hz(x, y + e) - hz(x, y - e)) / (2.0 * e);
        let n = (gx * gx + gy * gy + 1.0).sqrt();
        [-gx / n, -gy / n, 1.0 / n]
    }
}

impl Default for Terrain {
    fn default() -> Self {
        Self::new()
    }
}
