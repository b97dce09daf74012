//! Marching many rays at once: a handful in flight per thread, advanced in turns.
//!
//! The march is bound by memory latency, not arithmetic: on a map much larger than the caches,
//! each brick's index entry, header, offsets and point runs that a ray reads is a likely miss, and
//! one ray's reads depend on each other (the entry says where the brick is, the brick where its
//! points are), so a ray alone waits for them one after another. Marching [`IN_FLIGHT`] rays in
//! turns, each [`Marcher`] step prefetching what its next step reads, lets the misses of different
//! rays overlap (memory-level parallelism, the way a GPU hides latency behind many threads). Each
//! ray still makes the same tests in the same order, so the outcomes are [`SurfaceMap::march`]'s
//! bit for bit.

use nalgebra::{Point3, Vector3};

use super::dda::Marcher;
use super::{RayOutcome, SurfaceMap};

/// Rays in flight per thread. A step of one ray takes long enough for its prefetches to land
/// after about this many other rays' steps; more would only crowd the L1 cache.
const IN_FLIGHT: usize = 12;

impl SurfaceMap {
    /// The first hits of many rays (origin, direction; site frame), the same outcomes as
    /// [`SurfaceMap::march`] ray by ray, in the same order, faster: see the module docs. Runs on
    /// the calling thread; split a large set over threads in chunks of a few hundred rays or more.
    pub fn march_many(&self, rays: &[(Point3<f64>, Vector3<f64>)]) -> Vec<RayOutcome> {
        let tau = self.config.hit_threshold;
        let mut outcomes = vec![RayOutcome::InvalidRay; rays.len()];
        let mut flights = Vec::with_capacity(IN_FLIGHT);
        let mut queue = rays.iter().enumerate();
        loop {
            while flights.len() < IN_FLIGHT {
                let Some((i, (origin, dir))) = queue.next() else { break };
                match self.prepare(origin, dir, 0.0) {
                    Ok(ray) => {
                        let march = Marcher::new(&self.grid, &ray.o, &ray.d, tau, (ray.t0, ray.t1), true);
                        flights.push((i, ray, march));
                    }
                    Err(outcome) => outcomes[i] = outcome,
                }
            }
            if flights.is_empty() {
                return outcomes;
            }
            let mut k = 0;
            while k < flights.len() {
                let Some(found) = flights[k].2.step(&self.grid) else {
                    k += 1;
                    continue;
                };
                let (i, ray, _) = flights.swap_remove(k);
                outcomes[i] = self.finish(&ray, found.map(|hit| self.refined(&ray, hit)));
            }
        }
    }
}
