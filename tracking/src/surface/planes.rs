//! Local planes for the hit refinement and [`super::SurfaceMap::normal_at`], precomputed once.
//!
//! Fitting a plane to the ~100 points within 0.3 m of every hit would cost more than the whole
//! march, so the map is cut into cubic cells of side `2·normal_radius/3`, each cell keeps the
//! first and second moments of its points, and each cell's plane is the PCA of the moments of its
//! 3×3×3 block: the points of a cube of side `2·normal_radius` around the cell, i.e. roughly the
//! points within `normal_radius` of anything in the cell. A lookup is one probe of a
//! [`PlaneTable`], mostly one cache miss.
//!
//! Memory: see [`super::plane_table`] (~30 bytes per cell with a plane); the moments are
//! transient.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;

use super::grid::floor_index;
use super::plane_table::PlaneTable;

/// A fitted local plane, in grid coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Plane {
    pub centroid: [f32; 3],
    pub normal: [f32; 3],
    /// `(λ₁ − λ₀) / λ₂`, see [`super::RayHit::planarity`].
    pub planarity: f32,
}

impl Plane {
    pub fn normal(&self) -> Vector3<f64> {
        Vector3::new(self.normal[0] as f64, self.normal[1] as f64, self.normal[2] as f64)
    }

    pub fn centroid(&self) -> Vector3<f64> {
        Vector3::new(self.centroid[0] as f64, self.centroid[1] as f64, self.centroid[2] as f64)
    }
}

/// First and second moments of a point set (sums, not means).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Moments {
    n: f64,
    s: Vector3<f64>,
    ss: Matrix3<f64>,
}

impl Moments {
    pub fn add(&mut self, p: &Vector3<f64>) {
        self.n += 1.0;
        self.s += p;
        self.ss += p * p.transpose();
    }

    fn merge(&mut self, o: &Moments) {
        self.n += o.n;
        self.s += o.s;
        self.ss += o.ss;
    }

    /// The PCA plane; `None` with fewer than 3 points or no spread in two directions.
    pub fn plane(&self) -> Option<Plane> {
        if self.n < 3.0 {
            return None;
        }
        let mean = self.s / self.n;
        let cov = self.ss / self.n - mean * mean.transpose();
        let eig = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let l: [f64; 3] = order.map(|i| eig.eigenvalues[i].max(0.0));
        if !(l[2] > 0.0) || !(l[1] > 1e-12 * l[2]) {
            return None;
        }
        let n = eig.eigenvectors.column(order[0]).normalize();
        if !n.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(Plane {
            centroid: [mean.x as f32, mean.y as f32, mean.z as f32],
            normal: [n.x as f32, n.y as f32, n.z as f32],
            planarity: ((l[1] - l[0]) / l[2]).clamp(0.0, 1.0) as f32,
        })
    }
}

/// Cells of side `cell` with their block planes.
pub(crate) struct PlaneCells {
    cell: f64,
    planes: PlaneTable,
}

const BITS: u32 = 21;
const MASK: i64 = (1 << BITS) - 1;

impl PlaneCells {
    /// Builds the planes of `points` (grid coordinates, all ≥ 0) for `normal_radius`.
    pub fn build(points: &[Vector3<f64>], normal_radius: f64) -> PlaneCells {
        let cell = 2.0 * normal_radius / 3.0;
        let mut keyed: Vec<(u64, u32)> = points.par_iter().enumerate().map(|(i, p)| (Self::key_of(cell, p), i as u32)).collect();
        keyed.par_sort_unstable_by_key(|&(k, _)| k);
        let mut cells: Vec<(u64, Moments)> = Vec::new();
        for &(k, i) in &keyed {
            if cells.last().is_none_or(|(lk, _)| *lk != k) {
                cells.push((k, Moments::default()));
            }
            if let Some((_, m)) = cells.last_mut() {
                m.add(&points[i as usize]);
            }
        }
        drop(keyed);
        let planes: Vec<([i64; 3], Plane)> = cells
            .par_iter()
            .filter_map(|&(k, _)| {
                let c = Self::unpack(k);
                let mut m = Moments::default();
                for dz in -1..=1 {
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            let Some(nk) = Self::pack([c[0] + dx, c[1] + dy, c[2] + dz]) else { continue };
                            if let Ok(j) = cells.binary_search_by_key(&nk, |&(key, _)| key) {
                                m.merge(&cells[j].1);
                            }
                        }
                    }
                }
                m.plane().map(|p| (c, p))
            })
            .collect();
        PlaneCells { cell, planes: PlaneTable::new(&planes) }
    }

    fn key_of(cell: f64, p: &Vector3<f64>) -> u64 {
        let c = [0, 1, 2].map(|a| ((p[a] / cell).floor() as i64).clamp(0, MASK));
        Self::pack(c).unwrap_or(0)
    }

    fn pack(c: [i64; 3]) -> Option<u64> {
        c.iter().all(|&v| (0..=MASK).contains(&v)).then(|| ((c[2] as u64) << (2 * BITS)) | ((c[1] as u64) << BITS) | c[0] as u64)
    }

    fn unpack(k: u64) -> [i64; 3] {
        [(k as i64) & MASK, (k >> BITS) as i64 & MASK, (k >> (2 * BITS)) as i64 & MASK]
    }

    /// The plane of the cell holding `p` (grid coordinates). Only cells with points of their own
    /// have planes, and a point on a surface can sit a hair across a cell face from the points
    /// (quantisation, or a plane at z = 1.0 whose points land on a face): then the neighbour
    /// across the nearest face is tried, then the other 25 neighbours.
    #[inline]
    pub fn at(&self, p: &Vector3<f64>) -> Option<Plane> {
        if !p.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return None;
        }
        let f = p / self.cell;
        let c = [0, 1, 2].map(|a| floor_index(f[a]).clamp(0, MASK));
        let get = |c: [i64; 3]| Self::pack(c).and_then(|_| self.planes.get(c));
        if let Some(plane) = get(c) {
            return Some(plane);
        }
        let frac = [0, 1, 2].map(|a| f[a] - c[a] as f64);
        let axis = (0..3).min_by(|&a, &b| frac[a].min(1.0 - frac[a]).total_cmp(&frac[b].min(1.0 - frac[b])))?;
        let mut face = c;
        face[axis] += if frac[axis] < 0.5 { -1 } else { 1 };
        if let Some(plane) = get(face) {
            return Some(plane);
        }
        let mut best: Option<(f64, Plane)> = None;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    if let Some(plane) = get([c[0] + dx, c[1] + dy, c[2] + dz]) {
                        let d = (plane.centroid() - p).norm_squared();
                        if best.is_none_or(|(bd, _)| d < bd) {
                            best = Some((d, plane));
                        }
                    }
                }
            }
        }
        best.map(|(_, plane)| plane)
    }

    /// Number of cells with a plane.
    pub fn len(&self) -> usize {
        self.planes.len()
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.planes.memory_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_patch_gives_its_normal_and_full_planarity() {
        let mut m = Moments::default();
        for i in 0..10 {
            for j in 0..10 {
                m.add(&Vector3::new(5.0 + 0.05 * i as f64, 7.0 + 0.05 * j as f64, 0.2));
            }
        }
        let p = m.plane().expect("a plane");
        assert!(p.normal[2].abs() > 0.9999, "{p:?}");
        assert!(p.planarity > 0.95, "{p:?}");
    }
}

