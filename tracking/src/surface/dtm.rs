//! The terrain model (DTM): the ground under equipment and buildings, not their roofs.
//!
//! The rule, on a grid of `ground_cell` cells over the map's x–y bounds:
//! 1. **Level** per cell: from the k-th lowest z of its n points, k = min(⌊n/10⌋, [`LOW_OUTLIERS`])
//!    (the lowest, bar a few taken as noise below the surface), the mean of the points up to
//!    [`GROUND_BAND`] above it (a quantile would put a cell with a
//!    3 m wall in it at a tenth of the wall's height). Under a truck the UAV sees only the roof, so that cell's level is
//!    the roof; a cell with a wall in it gets the wall's foot.
//! 2. **Objects**: a cell is an object when some other cell q is lower than it by more than
//!    `SLOPE · dist + STEP` ([`SLOPE`] = 1.0, i.e. terrain up to 45° — the synthetic pit's 1:1 walls —
//!    is ground; [`STEP`] = 0.3 m). It is one lower-envelope computation: a two-pass chamfer
//!    transform of `level_q + SLOPE·dist(p, q)` with the 8-neighbour metric.
//! 3. **Fill**: object cells and empty cells take the mean of their already-known 8-neighbours, ring
//!    by ring inward from the ground around them. Empty cells more than [`MAX_HOLE_RINGS`] rings
//!    from the ground stay unknown (`None`: far from data).
//!
//! Limits: an object is recognised only where its height exceeds `SLOPE · (distance to its edge) +
//! STEP`, so the middle of a roof wider than about twice its height (a large building) stays; a
//! worker is never on such a roof in the camera's view of the ground, but the lead's occlusion
//! check should use the hit normal there too. Terrain steeper than 45° (a vertical retaining wall)
//! reads as an object on its upper side.

use rayon::prelude::*;

/// At most this many lowest points of a cell are skipped as outliers.
pub const LOW_OUTLIERS: usize = 3;
/// The level is the mean of the points within this band above the lowest one, metres: the lowest
/// point alone sits about one noise σ under the surface (UAV σ 3 cm, a few points per cell), and a
/// foot ray meeting the ground at 10° lands σ / tan 10° ≈ 0.17 m too far for it. The band holds
/// the ground's noise and keeps a wall's points out of its foot's cell.
pub const GROUND_BAND: f32 = 0.15;
/// Maximal ground slope (dz per metre) between two cells.
pub const SLOPE: f64 = 1.0;
/// Height above that slope envelope beyond which a cell is an object, metres.
pub const STEP: f64 = 0.3;
/// Empty cells up to this many rings from known ground are filled.
pub const MAX_HOLE_RINGS: u32 = 4;

/// The DTM grid.
pub(crate) struct Dtm {
    x0: f64,
    y0: f64,
    cell: f64,
    nx: usize,
    ny: usize,
    /// Ground height per cell (row-major, y rows), NaN where unknown.
    z: Vec<f32>,
}

impl Dtm {
    /// Builds the DTM of `points` (site frame; `min`/`max` their bounds).
    pub fn build(points: &[nalgebra::Point3<f64>], cell: f64, min: [f64; 3], max: [f64; 3]) -> Dtm {
        let nx = ((max[0] - min[0]) / cell).floor() as usize + 1;
        let ny = ((max[1] - min[1]) / cell).floor() as usize + 1;
        let index = |x: f64, y: f64| -> usize {
            let i = (((x - min[0]) / cell) as usize).min(nx - 1);
            let j = (((y - min[1]) / cell) as usize).min(ny - 1);
            j * nx + i
        };
        let mut keyed: Vec<(u32, f32)> = points.par_iter().map(|p| (index(p.x, p.y) as u32, p.z as f32)).collect();
        keyed.par_sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut level = vec![f32::NAN; nx * ny];
        let mut start = 0;
        while start < keyed.len() {
            let c = keyed[start].0;
            let end = start + keyed[start..].partition_point(|&(k, _)| k == c);
            let low = start + ((end - start) / 10).min(LOW_OUTLIERS);
            let floor = keyed[low].1;
            let (sum, n) = keyed[low..end].iter().take_while(|&&(_, z)| z <= floor + GROUND_BAND).fold((0.0f64, 0u32), |(s, n), &(_, z)| (s + z as f64, n + 1));
            level[c as usize] = (sum / n as f64) as f32;
            start = end;
        }
        drop(keyed);
        let mut dtm = Dtm { x0: min[0], y0: min[1], cell, nx, ny, z: level };
        let objects = dtm.objects();
        dtm.fill(&objects);
        dtm
    }

    /// Which cells are objects (rule 2 of the module docs).
    fn objects(&self) -> Vec<bool> {
        let (nx, ny) = (self.nx, self.ny);
        let (a, b) = ((SLOPE * self.cell) as f32, (SLOPE * self.cell * std::f64::consts::SQRT_2) as f32);
        let mut env: Vec<f32> = self.z.iter().map(|&z| if z.is_nan() { f32::INFINITY } else { z }).collect();
        let forward = [(-1i64, 0i64, a), (-1, -1, b), (0, -1, a), (1, -1, b)];
        for pass in 0..2 {
            for k in 0..nx * ny {
                let k = if pass == 0 { k } else { nx * ny - 1 - k };
                let (i, j) = ((k % nx) as i64, (k / nx) as i64);
                let mut best = env[k];
                for &(di, dj, w) in &forward {
                    let (di, dj) = if pass == 0 { (di, dj) } else { (-di, -dj) };
                    let (ii, jj) = (i + di, j + dj);
                    if ii >= 0 && jj >= 0 && (ii as usize) < nx && (jj as usize) < ny {
                        best = best.min(env[jj as usize * nx + ii as usize] + w);
                    }
                }
                env[k] = best;
            }
        }
        self.z.iter().zip(&env).map(|(&z, &e)| !z.is_nan() && e < z - STEP as f32).collect()
    }

    /// Fills object and empty cells from the ground around them (rule 3).
    fn fill(&mut self, objects: &[bool]) {
        let (nx, ny) = (self.nx, self.ny);
        let known: Vec<bool> = self.z.iter().zip(objects).map(|(z, &o)| !z.is_nan() && !o).collect();
        for (z, &k) in self.z.iter_mut().zip(&known) {
            if !k {
                *z = f32::NAN;
            }
        }
        let neighbours = |k: usize| {
            let (i, j) = ((k % nx) as i64, (k / nx) as i64);
            (-1..=1i64).flat_map(move |dj| (-1..=1i64).map(move |di| (i + di, j + dj))).filter_map(move |(ii, jj)| {
                (ii >= 0 && jj >= 0 && (ii as usize) < nx && (jj as usize) < ny && (ii, jj) != (i, j)).then(|| jj as usize * nx + ii as usize)
            })
        };
        let mut frontier: Vec<usize> =
            (0..nx * ny).filter(|&k| self.z[k].is_nan() && neighbours(k).any(|n| !self.z[n].is_nan())).collect();
        let mut ring = 0u32;
        let mut queued = vec![false; nx * ny];
        while !frontier.is_empty() {
            ring += 1;
            let values: Vec<f32> = frontier
                .iter()
                .map(|&k| {
                    let (s, c) = neighbours(k).filter_map(|n| self.z[n].is_finite().then(|| self.z[n])).fold((0.0f32, 0u32), |(s, c), z| (s + z, c + 1));
                    s / c as f32
                })
                .collect();
            let mut next = Vec::new();
            for (&k, &v) in frontier.iter().zip(&values) {
                if ring <= MAX_HOLE_RINGS || objects[k] {
                    self.z[k] = v;
                } else {
                    self.z[k] = f32::INFINITY; // reached, but too far from ground: unknown
                }
            }
            for &k in &frontier {
                for n in neighbours(k) {
                    if self.z[n].is_nan() && !queued[n] {
                        queued[n] = true;
                        next.push(n);
                    }
                }
            }
            // Far empty cells propagate nothing further unless an object lies beyond them.
            next.retain(|&n| ring < MAX_HOLE_RINGS || objects[n]);
            frontier = next;
        }
        for z in &mut self.z {
            if z.is_infinite() {
                *z = f32::NAN;
            }
        }
    }

    fn at(&self, i: i64, j: i64) -> Option<f64> {
        if i < 0 || j < 0 || i as usize >= self.nx || j as usize >= self.ny {
            return None;
        }
        let z = self.z[j as usize * self.nx + i as usize];
        (!z.is_nan()).then_some(z as f64)
    }

    /// Bilinear interpolation between cell centres; the containing cell's value where a corner is
    /// unknown; `None` outside the grid or in an unknown cell.
    pub fn height(&self, x: f64, y: f64) -> Option<f64> {
        let (fx, fy) = ((x - self.x0) / self.cell, (y - self.y0) / self.cell);
        if !(fx >= 0.0 && fy >= 0.0 && fx < self.nx as f64 && fy < self.ny as f64) {
            return None;
        }
        let own = self.at(fx as i64, fy as i64)?;
        let (gx, gy) = (fx - 0.5, fy - 0.5);
        let (i, j) = (gx.floor() as i64, gy.floor() as i64);
        let (u, v) = (gx - i as f64, gy - j as f64);
        match (self.at(i, j), self.at(i + 1, j), self.at(i, j + 1), self.at(i + 1, j + 1)) {
            (Some(a), Some(b), Some(c), Some(d)) => Some((a * (1.0 - u) + b * u) * (1.0 - v) + (c * (1.0 - u) + d * u) * v),
            _ => Some(own),
        }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.z.len() * 4
    }
}
