//! A fine voxel map of local planes: the target of fine registration on large clouds (VGICP-style).
//!
//! Why not every target point with a k-NN normal: on the paper-scale site the normals of the
//! 10.8 M-point UAV cloud (PCA over 20 neighbours from a k-d tree) took 98.7 s, and a photogrammetric
//! point carries its own noise (σ ≈ 3 cm), so a TLS point matched to its nearest UAV point inherits
//! that point's noise and a normal fitted to 20 noisy points a few centimetres apart.
//!
//! The map instead cuts space into cubic cells of edge `cell` (≤ 0.1 m for centimetre work) and
//! keeps, per occupied cell, the count, mean and covariance of its points, gathered by one parallel
//! sort of cell keys (no k-NN search). Each occupied cell then gets the **plane of its 3×3×3 block**:
//! the moments of the cell and its 26 neighbours merged, the plane through their mean with the
//! normal of least variance. That is a least-squares plane over a (3·cell)³ neighbourhood centred on
//! the cell, averaging the target's noise over all its points; a block that is not planar (an
//! isotropic blob: smallest eigenvalue over a third of the mean one) or holds under
//! [`MIN_BLOCK_POINTS`] points gets no plane.
//!
//! A query for a moved source point looks up the plane of the cell it falls in: one hash lookup,
//! where a k-d tree descends twenty levels. A cell without a plane answers nothing; sparse
//! surfaces (a photogrammetric wall holds a few points per 0.3 m block) have none, so fine
//! registration asks the target's own points there ([`crate::fine`]).

use std::collections::HashMap;

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

use super::cell_hash::{floor_index, grid_bounds, pack, unpack, CellHashBuilder, AXIS_MAX};
use crate::error::Result;
use crate::normals::smallest_eigenvector;

/// Fewest points a 3×3×3 block needs for its plane.
pub const MIN_BLOCK_POINTS: u32 = 6;

/// A local plane: a point on it (the block mean) and its unit normal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Mean of the block's points.
    pub point: Point3<f64>,
    /// Unit normal (sign arbitrary).
    pub normal: Vector3<f64>,
}

/// The plane a query found, with the squared distance from the query point to the plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneMatch {
    /// The plane.
    pub plane: Plane,
    /// Squared point-to-plane distance, square metres.
    pub dist_sq: f64,
}

/// Count, mean and covariance (divided by the count) of one cell's points.
#[derive(Debug, Clone, Copy)]
struct Moments {
    count: u32,
    mean: Vector3<f64>,
    cov: Matrix3<f64>,
}

/// The map (see the module docs).
pub struct PlaneMap {
    cell: f64,
    anchor: Vector3<f64>,
    index: HashMap<u64, u32, CellHashBuilder>,
    planes: Vec<Option<Plane>>,
}

impl PlaneMap {
    /// Builds the map of `points` with cells of edge `cell` metres.
    ///
    /// Errors on a cell that is not a positive finite number, or so small that the cloud spans more
    /// than 2²¹ − 8 cells along an axis, and on clouds of 2³² points or more. An empty cloud gives an empty map.
    pub fn new(points: &[Point3<f64>], cell: f64) -> Result<Self> {
        let Some((min, _)) = grid_bounds(points, cell, 8, "plane-map cell")? else {
            return Ok(PlaneMap { cell, anchor: Vector3::zeros(), index: HashMap::default(), planes: Vec::new() });
        };
        // Two cells of margin: every block neighbour keeps non-negative indices.
        let anchor = min - Vector3::repeat(2.0 * cell);
        let key_of = |p: &Point3<f64>| {
            let r = (p.coords - anchor) / cell;
            pack(floor_index(r.x), floor_index(r.y), floor_index(r.z))
        };
        let mut order: Vec<(u64, u32)> = points.par_iter().enumerate().map(|(i, p)| (key_of(p), i as u32)).collect();
        order.par_sort_unstable_by_key(|e| e.0);
        let mut runs = Vec::new();
        let mut start = 0;
        for i in 1..=order.len() {
            if i == order.len() || order[i].0 != order[start].0 {
                runs.push((order[start].0, start, i));
                start = i;
            }
        }
        let moments: Vec<Moments> = runs
            .par_iter()
            .map(|&(_, a, b)| {
                let base = points[order[a].1 as usize].coords;
                let n = (b - a) as f64;
                let mut sum = Vector3::zeros();
                for e in &order[a..b] {
                    sum += points[e.1 as usize].coords - base;
                }
                let mean_local = sum / n;
                let mut cov = Matrix3::zeros();
                for e in &order[a..b] {
                    let d = points[e.1 as usize].coords - base - mean_local;
                    cov += d * d.transpose();
                }
                Moments { count: (b - a) as u32, mean: base + mean_local - anchor, cov: cov / n }
            })
            .collect();
        drop(order);
        let mut index: HashMap<u64, u32, CellHashBuilder> = HashMap::with_capacity_and_hasher(runs.len(), CellHashBuilder::default());
        for (i, r) in runs.iter().enumerate() {
            index.insert(r.0, i as u32);
        }
        let planes = runs.par_iter().map(|&(key, _, _)| block_plane(key, &index, &moments).map(|p| p.shifted(&anchor))).collect();
        Ok(PlaneMap { cell, anchor, index, planes })
    }

    /// Cell edge, metres.
    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Occupied cells.
    pub fn len(&self) -> usize {
        self.planes.len()
    }

    /// True when no cell is occupied.
    pub fn is_empty(&self) -> bool {
        self.planes.is_empty()
    }

    /// Every plane of the map (one per occupied cell that has one), in no particular order.
    pub fn planes(&self) -> impl Iterator<Item = &Plane> {
        self.planes.iter().flatten()
    }

    /// The plane of the cell `q` falls in, if that cell has one, with `q`'s squared distance to it.
    #[inline]
    pub fn plane_of(&self, q: &Point3<f64>) -> Option<PlaneMatch> {
        let r = (q.coords - self.anchor) / self.cell;
        let (i, j, k) = (floor_index(r.x), floor_index(r.y), floor_index(r.z));
        if !((0..=AXIS_MAX).contains(&i) && (0..=AXIS_MAX).contains(&j) && (0..=AXIS_MAX).contains(&k)) {
            return None;
        }
        let plane = *self.plane_at(pack(i, j, k))?;
        let d = plane.normal.dot(&(q - plane.point));
        Some(PlaneMatch { plane, dist_sq: d * d })
    }

    #[inline]
    fn plane_at(&self, key: u64) -> Option<&Plane> {
        self.index.get(&key).and_then(|&i| self.planes[i as usize].as_ref())
    }
}

impl Plane {
    fn shifted(self, by: &Vector3<f64>) -> Plane {
        Plane { point: self.point + by, normal: self.normal }
    }
}

/// The plane of the 3×3×3 block centred on cell `key`, in anchor-relative coordinates.
fn block_plane(key: u64, index: &HashMap<u64, u32, CellHashBuilder>, moments: &[Moments]) -> Option<Plane> {
    let centre = &moments[index[&key] as usize];
    let (ci, cj, ck) = unpack(key);
    let mut n = 0.0;
    let mut sum = Vector3::zeros();
    let mut cells: [Option<&Moments>; 27] = [None; 27];
    let mut c = 0;
    for di in -1..=1 {
        for dj in -1..=1 {
            for dk in -1..=1 {
                if let Some(&m) = index.get(&pack(ci + di, cj + dj, ck + dk)) {
                    let m = &moments[m as usize];
                    n += m.count as f64;
                    sum += (m.mean - centre.mean) * m.count as f64;
                    cells[c] = Some(m);
                }
                c += 1;
            }
        }
    }
    if n < MIN_BLOCK_POINTS as f64 {
        return None;
    }
    // Merged covariance about the block mean: Σ nᵢ (Cᵢ + dᵢ dᵢᵀ) / N with dᵢ = meanᵢ − block mean.
    let mean_local = sum / n;
    let mut cov = Matrix3::zeros();
    for m in cells.iter().flatten() {
        let d = m.mean - centre.mean - mean_local;
        cov += (m.cov + d * d.transpose()) * m.count as f64;
    }
    let cov = cov / n;
    let normal = smallest_eigenvector(&cov)?;
    let least = (cov * normal).dot(&normal);
    if least > cov.trace() / 9.0 {
        return None;
    }
    Some(Plane { point: Point3::from(centre.mean + mean_local), normal })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noisy_plane(n: usize, sigma: f64) -> Vec<Point3<f64>> {
        let mut s = 7u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        // The plane z = 0.2 x + 0.1 y + 5, with uniform noise of standard deviation sigma along z.
        (0..n)
            .map(|_| {
                let (x, y) = (rnd() * 4.0, rnd() * 4.0);
                let e = (rnd() - 0.5) * sigma * 12f64.sqrt();
                Point3::new(x, y, 0.2 * x + 0.1 * y + 5.0 + e)
            })
            .collect()
    }

    #[test]
    fn planes_of_a_noisy_plane_average_the_noise() {
        let pts = noisy_plane(200_000, 0.03);
        let map = PlaneMap::new(&pts, 0.1).unwrap();
        let expect = Vector3::new(-0.2, -0.1, 1.0).normalize();
        let (mut worst_angle, mut worst_offset) = (0.0f64, 0.0f64);
        for p in map.planes() {
            worst_angle = worst_angle.max(p.normal.dot(&expect).abs().clamp(-1.0, 1.0).acos());
            let (x, y) = (p.point.x, p.point.y);
            worst_offset = worst_offset.max(((p.point.z - (0.2 * x + 0.1 * y + 5.0)) * expect.z).abs());
        }
        // A 3 cm noise averaged over a block of ~100 points: planes within a few mm and degrees.
        assert!(worst_offset < 0.015, "{worst_offset}");
        assert!(worst_angle.to_degrees() < 15.0, "{}", worst_angle.to_degrees());
        let q = Point3::new(2.0, 2.0, 0.2 * 2.0 + 0.1 * 2.0 + 5.0 + 0.02);
        let m = map.plane_of(&q).unwrap();
        assert!((m.dist_sq.sqrt() - 0.02 * expect.z).abs() < 0.01, "{}", m.dist_sq.sqrt());
        // Well above the surface, or outside the map: empty cells, no plane.
        assert!(map.plane_of(&Point3::new(2.0, 2.0, 0.2 * 2.0 + 0.1 * 2.0 + 5.0 + 0.5)).is_none());
        assert!(map.plane_of(&Point3::new(50.0, 0.0, 0.0)).is_none());
        assert!(map.plane_of(&Point3::new(-1e9, 0.0, 0.0)).is_none());
    }

    #[test]
    fn bad_cells_and_empty_clouds() {
        let pts = vec![Point3::origin(), Point3::new(1e6, 0.0, 0.0)];
        assert!(PlaneMap::new(&pts, 0.0).is_err());
        assert!(PlaneMap::new(&pts, f64::NAN).is_err());
        assert!(PlaneMap::new(&pts, 0.01).is_err());
        let empty = PlaneMap::new(&[], 0.1).unwrap();
        assert!(empty.is_empty());
        assert!(empty.plane_of(&Point3::origin()).is_none());
        // Too few points for any plane: a map without planes, no panic.
        let few = PlaneMap::new(&pts[..1], 0.1).unwrap();
        assert_eq!(few.len(), 1);
        assert_eq!(few.planes().count(), 0);
    }
}
