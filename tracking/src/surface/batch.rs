//! Many rays at once, marched in an order that keeps neighbouring rays together.
//!
//! One march reads a handful of places in a structure of 100+ MB on a paper-scale map (the brick
//! index, a brick, its points, a plane), and in a random order each of them is a cache miss: the
//! march is bound by memory latency more than by arithmetic (240–280 k random rays per
//! CPU-second there on a quiet machine, against about twice that when each ray finds its data
//! cached). Rays that leave one camera in nearly the same direction, or that land near each other
//! from different cameras, read the same bricks, points and planes near where they land. So a batch — a camera's depth image, a coverage
//! map, a frame's foot rays from every camera — is marched sorted by roughly where each ray lands
//! (where it comes down to the ground under its origin), along a Z-order curve of 0.5 m cells, and
//! each thread takes a contiguous run of that order: the next ray mostly finds its bricks already
//! cached. This is ray reordering as renderers do it (Pharr et al. 1997, "Rendering complex
//! scenes with memory-coherent ray tracing"); the keys, the sort and the two gathers cost about a
//! tenth of the march.
//!
//! Each ray is marched by [`SurfaceMap::march`] itself, so a batch returns exactly what marching
//! its rays one by one returns, in the caller's order.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::{RayOutcome, SurfaceMap};

/// Side (metres) of the cells the landing points are ordered by: rays landing in one cell share
/// most of their bricks (0.8 m) and plane cells (0.2 m); 0.25 m and 1 m cells measured the same
/// within the bench's run-to-run noise (±10 %).
const LANDING_CELL: f64 = 0.5;
/// Below this many rays a batch is marched in the caller's order: too few to share a cache.
const MIN_SORTED: usize = 64;

impl SurfaceMap {
    /// Marches every `(origin, direction)` ray (see [`SurfaceMap::march`]) on the current rayon
    /// pool, and returns their outcomes in the order given: the same outcomes as marching them one
    /// by one, about twice as fast for large batches of coherent rays (see [`super::batch`]).
    pub fn march_batch(&self, rays: &[(Point3<f64>, Vector3<f64>)]) -> Vec<RayOutcome> {
        if rays.len() < MIN_SORTED {
            return rays.iter().map(|(o, d)| self.march(o, d)).collect();
        }
        let mut order: Vec<(u64, u32)> = rays.par_iter().enumerate().map(|(i, (o, d))| (self.landing_key(o, d), i as u32)).collect();
        order.par_sort_unstable();
        // The rays in marching order, gathered first: independent reads the core overlaps, where
        // reading each ray as it is marched would add a miss to the march's own.
        let sorted_rays: Vec<(Point3<f64>, Vector3<f64>)> = order.par_iter().map(|&(_, i)| rays[i as usize]).collect();
        let sorted: Vec<RayOutcome> = sorted_rays.par_iter().with_min_len(256).map(|(o, d)| self.march(o, d)).collect();
        drop(sorted_rays);
        // Back to the caller's order the same way: each output gathers its outcome by its rank.
        let mut rank = vec![0u32; rays.len()];
        for (k, &(_, i)) in order.iter().enumerate() {
            rank[i as usize] = k as u32;
        }
        rank.par_iter().map(|&k| sorted[k as usize]).collect()
    }

    /// Roughly where the ray lands: where it comes down to the ground height under its origin
    /// (or the map's floor), or where it leaves the bounds when it does not come down; that
    /// point's cell on a 3D Z-order curve.
    fn landing_key(&self, o: &Point3<f64>, d: &Vector3<f64>) -> u64 {
        let Some(d) = d.try_normalize(1e-12) else { return 0 };
        let diagonal = (Vector3::from(self.max) - Vector3::from(self.min)).norm();
        let ground = self.ground_height(o.x, o.y).unwrap_or(self.min[2]);
        let t = if d.z < -1e-3 { ((o.z - ground) / -d.z).clamp(0.0, diagonal) } else { diagonal };
        let p = o + d * t;
        let cell = |a: usize| ((p[a].clamp(self.min[a], self.max[a]) - self.min[a]) / LANDING_CELL).clamp(0.0, ((1u32 << 21) - 1) as f64) as u64;
        spread3(cell(0)) | spread3(cell(1)) << 1 | spread3(cell(2)) << 2
    }
}

/// The low 21 bits of `v` spread to every third bit.
fn spread3(v: u64) -> u64 {
    let mut v = v & 0x1F_FFFF;
    v = (v | v << 32) & 0x001F_0000_0000_FFFF;
    v = (v | v << 16) & 0x001F_0000_FF00_00FF;
    v = (v | v << 8) & 0x100F_00F0_0F00_F00F;
    v = (v | v << 4) & 0x10C3_0C30_C30C_30C3;
    (v | v << 2) & 0x1249_2492_4924_9249
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::SurfaceConfig;

    #[test]
    fn spreading_puts_every_bit_at_three_times_its_place() {
        assert_eq!(spread3(0x1F_FFFF), 0x1249_2492_4924_9249);
        for b in 0..21 {
            assert_eq!(spread3(1 << b), 1 << (3 * b));
        }
        assert_eq!(spread3(1 << 21), 0);
    }

    #[test]
    fn a_batch_returns_what_marching_one_by_one_returns_in_the_callers_order() {
        // Uneven ground with a wall, sampled at 5 cm.
        let mut pts = Vec::new();
        for i in 0..=400 {
            for j in 0..=400 {
                let (x, y) = (i as f64 * 0.05 - 10.0, j as f64 * 0.05 - 10.0);
                pts.push(Point3::new(x, y, 0.3 * (0.4 * x).sin() * (0.3 * y).cos()));
            }
        }
        for j in 0..=100 {
            for k in 0..=60 {
                pts.push(Point3::new(3.0, j as f64 * 0.05 - 2.5, k as f64 * 0.05));
            }
        }
        let map = SurfaceMap::build(&pts, SurfaceConfig::default()).unwrap();
        let origins = [Point3::new(-9.0, -9.0, 8.0), Point3::new(9.0, 8.5, 9.0), Point3::new(0.0, 30.0, 5.0)];
        let mut s = 7u64;
        let mut rnd = move || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut rays: Vec<(Point3<f64>, Vector3<f64>)> = (0..3000)
            .map(|i| {
                let o = origins[i % origins.len()];
                (o, Point3::new(rnd() * 19.0 - 9.5, rnd() * 19.0 - 9.5, rnd() - 0.5) - o)
            })
            .collect();
        // Rays that are refused, point away, or start outside.
        rays.push((Point3::new(0.0, 0.0, 2.0), Vector3::zeros()));
        rays.push((Point3::new(f64::NAN, 0.0, 2.0), Vector3::z()));
        rays.push((Point3::new(0.0, 0.0, 50.0), Vector3::z()));
        rays.push((Point3::new(0.0, 0.0, 2.0), Vector3::z()));
        // Landing keys: rays landing close together get keys closer than one landing far away, and
        // rays the march refuses get a key all the same.
        let o = origins[0];
        let [near, close, far] = [(2.0, 2.0), (2.1, 2.05), (-7.0, 8.0)].map(|(x, y)| map.landing_key(&o, &(Point3::new(x, y, 0.0) - o)));
        assert!(near.abs_diff(close) < near.abs_diff(far));
        for (o, d) in &rays[rays.len() - 4..] {
            let _ = map.landing_key(o, d);
        }
        let _ = map.landing_key(&Point3::new(f64::INFINITY, -1e300, 0.0), &Vector3::new(1.0, f64::NAN, 0.0));

        let batch = map.march_batch(&rays);
        assert_eq!(batch.len(), rays.len());
        let hits = batch.iter().filter(|o| o.hit().is_some()).count();
        assert!(hits > 2500, "{hits} hits");
        for (k, ((o, d), got)) in rays.iter().zip(&batch).enumerate() {
            assert_eq!(*got, map.march(o, d), "ray {k}");
        }
        assert!(map.march_batch(&[]).is_empty());
        assert_eq!(map.march_batch(&rays[..3]), rays[..3].iter().map(|(o, d)| map.march(o, d)).collect::<Vec<_>>());
    }
}
