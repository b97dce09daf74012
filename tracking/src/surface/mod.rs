//! Ray marching into the site map: where a camera ray first meets the map's surfaces.
//!
//! A foot-point ray (camera centre, unit direction in the site frame) is marched into the map, a
//! point cloud of 0.05 m-thinned UAV + TLS points. The paper's rule is the reference behaviour:
//! the hit is the first place along the ray closer than τ to a map point. [`SurfaceMap`] is built
//! once from the points and answers that question two ways:
//!
//! - [`SurfaceMap::march`], the fast path: one fine-voxel DDA with empty-space skipping by brick
//!   clearance and column tops ([`grid`], [`dda`], [`columns`]) whose occupancy is dilated by τ, an exact ray–ball test in the first set
//!   voxels (so the range is the rule's exact first range, not a sample), then sub-voxel
//!   refinement ([`refine`]) against precomputed local planes ([`planes`]);
//! - [`SurfaceMap::march_reference`], the rule by k-d tree sphere tracing ([`reference`]), for
//!   tests and as the benchmark's baseline.
//!
//! [`SurfaceMap::march_batch`] marches many rays at once in an order that keeps neighbouring rays
//! together, so that they share cached bricks ([`batch`]): the same outcomes, about twice as fast.
//!
//! It also holds the terrain model ([`dtm`]) behind [`SurfaceMap::ground_height`], so the 3D
//! stage can tell a hit on the ground from one on a truck roof, and the local normals behind
//! [`SurfaceMap::normal_at`].
//!
//! Memory (see [`SurfaceMap::memory_bytes`]): about 8 bytes per point for the points and their
//! voxel offsets, plus 136 bytes per non-empty 0.8 m brick, plus ~31 bytes per plane cell, plus
//! the coarse index (4 bytes per brick of the bounds) and DTM; on the synthetic small site
//! (0.57 M points) that is ≈ 51 bytes per map point, on the paper-scale site (11.6 M) ≈ 12. The reference's k-d tree,
//! built only when first used, adds ~40 bytes per point.
//!
//! Coordinates inside are relative to the grid corner (f64), so UTM-sized site offsets cost no
//! precision.

mod batch;
mod clearance;
mod columns;
pub mod config;
mod dda;
pub mod dtm;
mod grid;
pub mod outcome;
mod plane_table;
mod planes;
pub mod reference;
mod refine;

use std::sync::OnceLock;

use nalgebra::{Point3, Vector3};

pub use config::SurfaceConfig;
pub use outcome::{RayHit, RayOutcome};

use crate::error::{Result, TrackingError};
use grid::Grid;
use planes::PlaneCells;

/// The map's surfaces, built once, immutable, shared between threads.
pub struct SurfaceMap {
    config: SurfaceConfig,
    min: [f64; 3],
    max: [f64; 3],
    grid: Grid,
    planes: PlaneCells,
    dtm: dtm::Dtm,
    reference: OnceLock<reference::Reference>,
}

/// A ray prepared for marching: grid-frame origin, unit direction, range interval in the bounds.
struct Prepared {
    o: Vector3<f64>,
    d: Vector3<f64>,
    t0: f64,
    t1: f64,
    exit: f64,
}

impl SurfaceMap {
    /// Builds the surface structure from the map's points (site frame). Errors when `points` is
    /// empty or holds a non-finite point, when `config` is invalid, or when the bounds are too
    /// large for the voxel or a brick holds more than 65 535 points. Runs on rayon.
    pub fn build(points: &[Point3<f64>], config: SurfaceConfig) -> Result<SurfaceMap> {
        config.validate()?;
        if points.is_empty() {
            return Err(TrackingError::Input("the map has no points".into()));
        }
        if let Some(i) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Err(TrackingError::Input(format!("map point {i} is not finite: {:?}", points[i].coords.as_slice())));
        }
        let (mut min, mut max) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in points {
            for a in 0..3 {
                min[a] = min[a].min(p[a]);
                max[a] = max[a].max(p[a]);
            }
        }
        let grid = Grid::build(points, config.hit_threshold, config.voxel, min, max)?;
        let local: Vec<Vector3<f64>> = points.iter().map(|p| p.coords - grid.origin).collect();
        let (planes, dtm) =
            rayon::join(|| PlaneCells::build(&local, config.normal_radius), || dtm::Dtm::build(points, config.ground_cell, min, max));
        let tau = config.hit_threshold;
        Ok(SurfaceMap {
            config,
            min: min.map(|v| v - tau),
            max: max.map(|v| v + tau),
            grid,
            planes,
            dtm,
            reference: OnceLock::new(),
        })
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &SurfaceConfig {
        &self.config
    }

    /// The bounds: the points' bounding box grown by τ (where a hit can be). Site frame.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        (self.min, self.max)
    }

    /// Number of map points.
    pub fn len(&self) -> usize {
        self.grid.len()
    }

    /// True when the map has no points (never: [`SurfaceMap::build`] refuses that).
    pub fn is_empty(&self) -> bool {
        self.grid.len() == 0
    }

    /// Bytes held by the fast path, the planes and the DTM (not the lazily built reference).
    pub fn memory_bytes(&self) -> usize {
        self.grid.memory_bytes() + self.planes.memory_bytes() + self.dtm.memory_bytes()
    }

    /// Number of plane cells (for figures).
    pub fn plane_cells(&self) -> usize {
        self.planes.len()
    }

    /// Normalises the ray and clips it to the bounds and `[from, max_range]`.
    fn prepare(&self, origin: &Point3<f64>, dir: &Vector3<f64>, from: f64) -> std::result::Result<Prepared, RayOutcome> {
        if !origin.iter().chain(dir.iter()).all(|v| v.is_finite()) || from.is_nan() {
            return Err(RayOutcome::InvalidRay);
        }
        let Some(d) = dir.try_normalize(1e-12) else { return Err(RayOutcome::InvalidRay) };
        let o = origin.coords - self.grid.origin;
        let lo = Vector3::from(self.min) - self.grid.origin;
        let hi = Vector3::from(self.max) - self.grid.origin;
        let Some((enter, exit)) = dda::clip_to_box(&o, &d, &lo, &hi) else { return Err(RayOutcome::StartsOutside) };
        let t0 = enter.max(from.max(0.0));
        let t1 = exit.min(self.config.max_range);
        if t0 > exit {
            return Err(RayOutcome::LeftMap { range: exit });
        }
        if t0 > t1 {
            return Err(RayOutcome::OutOfRange);
        }
        Ok(Prepared { o, d, t0, t1, exit })
    }

    fn finish(&self, ray: &Prepared, hit: Option<RayHit>) -> RayOutcome {
        match hit {
            Some(mut h) => {
                h.point += self.grid.origin;
                RayOutcome::Hit(h)
            }
            None if ray.exit <= self.config.max_range => RayOutcome::LeftMap { range: ray.exit },
            None => RayOutcome::OutOfRange,
        }
    }

    /// The first hit along the ray (fast path). `dir` need not be unit; ranges are metres along it.
    pub fn march(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> RayOutcome {
        self.march_from(origin, dir, 0.0)
    }

    /// The first hit at range ≥ `from`, to look past an occluder. If the ray is within τ of a map
    /// point at `from` that is the hit, so to look through a surface hit at range `r` with normal
    /// `n`, pass `from ≥ r + 2τ / |n·dir|` (beyond the surface's τ-band).
    pub fn march_from(&self, origin: &Point3<f64>, dir: &Vector3<f64>, from: f64) -> RayOutcome {
        let ray = match self.prepare(origin, dir, from) {
            Ok(r) => r,
            Err(outcome) => return outcome,
        };
        let tau = self.config.hit_threshold;
        let hit = dda::first_hit(&self.grid, &ray.o, &ray.d, tau, ray.t0, ray.t1)
            .map(|(t, p)| refine::refine(&ray.o, &ray.d, t, &p, tau, |q| self.planes.at(q)));
        self.finish(&ray, hit)
    }

    /// The paper's rule by k-d tree sphere tracing (see [`reference`]); builds the tree on first use.
    pub fn march_reference(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> RayOutcome {
        let ray = match self.prepare(origin, dir, 0.0) {
            Ok(r) => r,
            Err(outcome) => return outcome,
        };
        let reference = self.reference.get_or_init(|| {
            reference::Reference::new(self.grid.site_points().into_iter().map(|p| Point3::from(p.coords - self.grid.origin)).collect())
        });
        let c = &self.config;
        let hit = reference.march(&ray.o, &ray.d, c.hit_threshold, c.normal_radius, ray.t0, ray.t1);
        self.finish(&ray, hit)
    }

    /// Terrain height (DTM, see [`dtm`]) at site (x, y): the ground under equipment, not its roof.
    /// `None` outside the map's x–y bounds and in holes far from data.
    pub fn ground_height(&self, x: f64, y: f64) -> Option<f64> {
        self.dtm.height(x, y)
    }

    /// The local surface normal near `p` (unit, with z ≥ 0: up-ish; a vertical wall's normal has
    /// an arbitrary sign) and its planarity (see [`RayHit::planarity`]). `None` where no plane
    /// cell holds enough points (far from the map).
    pub fn normal_at(&self, p: &Point3<f64>) -> Option<(Vector3<f64>, f64)> {
        let plane = self.planes.at(&(p.coords - self.grid.origin))?;
        let n = plane.normal();
        Some((if n.z < 0.0 { -n } else { n }, plane.planarity as f64))
    }
}
