//! Generator settings. The noise defaults are a contract: other stages' targets are scored on them,
//! so they change only when a flag asks, and the manifest records the values used.

use serde::Serialize;

use super::error::SynthError;

/// Scenario size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Scale {
    /// Demo and tests: 300 k UAV + 2 × 300 k TLS points.
    Small,
    /// The paper's sizes: 10.8 M UAV + 74.2 M TLS points over 4 stations.
    Paper,
}

/// Noise levels (the defaults are the contract of issue #3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NoiseConfig {
    /// Box corner jitter σ as a fraction of box height. Default 0.02.
    pub box_jitter: f64,
    /// Keypoint σ, pixels. Default 3.
    pub keypoint_px: f64,
    /// Fraction of detectable people (and machines) missed per frame. Default 0.10.
    pub miss_rate: f64,
    /// False positives per frame per camera (Poisson mean). Default 0.05.
    pub fp_per_frame: f64,
    /// Correspondence click σ, pixels. Default 1.5.
    pub click_px: f64,
    /// GPS σ per horizontal axis, metres (UAV image fixes and TLS stations). Default 2.
    pub gps_h: f64,
    /// GPS σ vertical, metres. Default 4.
    pub gps_v: f64,
    /// Fraction of UAV image GPS fixes that are wild (15–40 m off). Default 0.02.
    pub gps_wild_fraction: f64,
    /// TLS heading error bound, degrees (uniform in ±). Default 3.
    pub tls_heading_deg: f64,
    /// UAV point noise σ per axis, metres. Default 0.03.
    pub uav_sigma: f64,
    /// Fraction of UAV points that are outliers. Default 0.003.
    pub uav_outlier_fraction: f64,
    /// TLS range noise σ, metres. Default 0.005.
    pub tls_sigma: f64,
    /// Camera clock offsets bound, seconds (uniform in ±). Default 0.040.
    pub clock_offset_max: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            box_jitter: 0.02,
            keypoint_px: 3.0,
            miss_rate: 0.10,
            fp_per_frame: 0.05,
            click_px: 1.5,
            gps_h: 2.0,
            gps_v: 4.0,
            gps_wild_fraction: 0.02,
            tls_heading_deg: 3.0,
            uav_sigma: 0.03,
            uav_outlier_fraction: 0.003,
            tls_sigma: 0.005,
            clock_offset_max: 0.040,
        }
    }
}

/// Everything the generator needs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthConfig {
    /// Seed of every random stream. Default 1.
    pub seed: u64,
    /// Scale. Default small.
    pub scale: Scale,
    /// CCTV cameras. Default 4.
    pub cameras: usize,
    /// Workers. Default 12.
    pub workers: usize,
    /// Scenario length, seconds. Default 20.
    pub seconds: f64,
    /// Camera frame rate (and truth rate), frames per second. Default 10.
    pub fps: f64,
    /// CCTV image width. Default 640.
    pub width: u32,
    /// CCTV image height. Default 360.
    pub height: u32,
    /// UAV points (default by scale: 300 000 / 10 800 000).
    pub uav_points: usize,
    /// TLS stations (default by scale: 2 / 4).
    pub tls_stations: usize,
    /// TLS points over all stations (default by scale: 600 000 / 74 200 000).
    pub tls_points: usize,
    /// Voxel size of the fused `map.laz` thinning, metres (one point kept per voxel). Default 0.05.
    pub map_voxel: f64,
    /// Noise levels.
    pub noise: NoiseConfig,
}

impl SynthConfig {
    /// Defaults for a scale.
    pub fn for_scale(scale: Scale) -> Self {
        let (uav, st, tls) = match scale {
            Scale::Small => (300_000, 2, 600_000),
            Scale::Paper => (10_800_000, 4, 74_200_000),
        };
        SynthConfig {
            seed: 1,
            scale,
            cameras: 4,
            workers: 12,
            seconds: 20.0,
            fps: 10.0,
            width: 640,
            height: 360,
            uav_points: uav,
            tls_stations: st,
            tls_points: tls,
            map_voxel: 0.05,
            noise: NoiseConfig::default(),
        }
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<(), SynthError> {
        let bad = |m: String| Err(SynthError::Setting(m));
        if self.cameras == 0 || self.cameras > 64 {
            return bad(format!("cameras must be 1–64, got {}", self.cameras));
        }
        if self.workers > 500 {
            return bad(format!("workers must be at most 500, got {}", self.workers));
        }
        if !(self.seconds > 0.0 && self.seconds <= 3600.0) {
            return bad(format!("seconds must be in (0, 3600], got {}", self.seconds));
        }
        if !(self.fps > 0.0 && self.fps <= 60.0) {
            return bad(format!("fps must be in (0, 60], got {}", self.fps));
        }
        if self.width < 64 || self.height < 64 || self.width > 8192 || self.height > 8192 {
            return bad(format!("image size {}×{} must be 64–8192 per side", self.width, self.height));
        }
        if self.uav_points < 1000 || self.uav_points > 200_000_000 || self.tls_points > 500_000_000 {
            return bad("point counts out of range (UAV 1 000–200 M, TLS ≤ 500 M)".into());
        }
        if self.tls_stations == 0 || self.tls_stations > 16 {
            return bad(format!("tls stations must be 1–16, got {}", self.tls_stations));
        }
        if !(self.map_voxel > 0.0 && self.map_voxel < 10.0) {
            return bad(format!("map voxel must be in (0, 10) m, got {}", self.map_voxel));
        }
        let n = &self.noise;
        let all = [n.box_jitter, n.keypoint_px, n.miss_rate, n.fp_per_frame, n.click_px, n.gps_h, n.gps_v, n.gps_wild_fraction, n.tls_heading_deg, n.uav_sigma, n.uav_outlier_fraction, n.tls_sigma, n.clock_offset_max];
        if all.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || n.miss_rate > 1.0 || n.gps_wild_fraction > 1.0 || n.uav_outlier_fraction > 1.0 || n.fp_per_frame > 50.0 {
            return bad("noise levels must be finite and non-negative (rates ≤ 1)".into());
        }
        Ok(())
    }
}
