//! The surface structure's parameters, with documented defaults and validation.

use crate::error::{Result, TrackingError};

/// Parameters of a [`super::SurfaceMap`]. Every length is in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceConfig {
    /// τ: a ray sample closer than this to a map point is a hit (the paper's rule). Default 0.10 m,
    /// two point spacings of a 0.05 m-thinned map, so the τ-balls of a surface's points close up.
    pub hit_threshold: f64,
    /// Side of the fine occupancy voxels of the DDA walk. Default: equal to `hit_threshold`, so the
    /// τ-dilation of a point reaches one voxel around it. Smaller voxels mean more DDA steps, larger
    /// ones more candidate points per exact test.
    pub voxel: f64,
    /// Rays stop after this range: [`super::RayOutcome::OutOfRange`]. Default 300 m.
    pub max_range: f64,
    /// Neighbourhood for the local plane fit at a hit (see [`super::planes`]). Default 0.3 m.
    pub normal_radius: f64,
    /// Cell of the terrain model (DTM). Default 0.5 m.
    pub ground_cell: f64,
}

impl Default for SurfaceConfig {
    fn default() -> Self {
        SurfaceConfig { hit_threshold: 0.10, voxel: 0.10, max_range: 300.0, normal_radius: 0.3, ground_cell: 0.5 }
    }
}

impl SurfaceConfig {
    /// Sets τ and the voxel to the same value (the default relation).
    pub fn with_hit_threshold(mut self, tau: f64) -> Self {
        self.hit_threshold = tau;
        self.voxel = tau;
        self
    }

    /// Sets the fine voxel side.
    pub fn with_voxel(mut self, voxel: f64) -> Self {
        self.voxel = voxel;
        self
    }

    /// Sets the maximum range.
    pub fn with_max_range(mut self, range: f64) -> Self {
        self.max_range = range;
        self
    }

    /// Sets the plane-fit radius.
    pub fn with_normal_radius(mut self, radius: f64) -> Self {
        self.normal_radius = radius;
        self
    }

    /// Sets the DTM cell.
    pub fn with_ground_cell(mut self, cell: f64) -> Self {
        self.ground_cell = cell;
        self
    }

    /// Refuses non-finite, non-positive and absurd values (rather than clamping them): τ and the
    /// voxel in (0, 10] m with voxel ≥ τ/4 (the dilation reach stays ≤ 4 voxels), max range in
    /// (0, 100 km], normal radius in [τ, 100τ], DTM cell in [voxel, 100] m.
    pub fn validate(&self) -> Result<()> {
        let check = |name: &str, v: f64, lo: f64, hi: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(TrackingError::Input(format!("surface config: {name} = {v} must be a finite value in [{lo}, {hi}]")))
            }
        };
        let tau = self.hit_threshold;
        check("hit_threshold", tau, f64::MIN_POSITIVE, 10.0)?;
        check("voxel", self.voxel, tau / 4.0, 10.0)?;
        check("max_range", self.max_range, f64::MIN_POSITIVE, 100_000.0)?;
        check("normal_radius", self.normal_radius, tau, 100.0 * tau)?;
        check("ground_cell", self.ground_cell, self.voxel, 100.0)?;
        Ok(())
    }
}
