//! Nearest neighbour within a small fixed radius by a hashed two-level voxel grid (small_gicp's
//! voxel maps, with sub-cells for dense scans).
//!
//! Why not the k-d tree: ICP asks, for every source point and every iteration, for the nearest target
//! point within the stage's maximum correspondence distance r. kiddo's bounded query cost ~0.3-1.6 µs
//! per call on the 16-70 k-point test pairs (it collects into a vector and backtracks through the
//! tree), and on the small pairs those queries were three quarters of the whole registration. When r
//! is known in advance a grid answers the same question exactly with a few hash lookups.
//!
//! Layout: cubic cells of edge 2 R for a grid built for radius R, anchored at the minimum corner of
//! the points. The box [q − r, q + r] of a query at r ≤ R overlaps at most 2 cells per axis, so a
//! query costs at most 8 hash lookups, and a miss (no point within r, a third of 3DMatch's queries)
//! costs only those. Points are sorted by cell key ([`cell_hash::pack`]) so each occupied cell is one
//! contiguous run; exact copies of a point are kept once. A cell holding more than [`DENSE_CELL`] points (a Velodyne ring next to the car
//! puts hundreds in a 0.5 m cell) is also sorted by its 4×4×4 sub-cells of edge R / 2, with a table of
//! where each sub-cell starts. A query scans the cell, and in it the sub-cell, holding q first; the
//! rest it visits only within the best distance found so far (in a dense scan that is a few
//! millimetres, one or two sub-cells), skipping any whose box lies farther. Larger radii stay exact,
//! only slower.
//!
//! Distances are computed in `f64` from the points as given, so results equal the k-d tree's
//! ([`crate::search::KdTree::nearest_within`]) up to ties between equidistant points.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::cell_hash::{floor_index, grid_bounds, pack, CellHashBuilder, AXIS_MAX};
use super::Neighbour;
use crate::error::{RegistrationError, Result};

/// Sub-cells per cell edge.
const SUB: i64 = 4;

/// Sub-cells per cell.
const SUB_CELLS: usize = (SUB * SUB * SUB) as usize;

/// Cells holding more points than this get a sub-cell table. Below it scanning the run is cheaper
/// than visiting sub-cells: a query that finds nothing near checks up to 64 sub-cells per cell,
/// which made ICP's coarse stages against a downsampled target (one point per voxel, ~64 in a
/// planar cell of 8 voxels) 3× slower at 32. At most one table per this many points bounds the
/// tables' memory to ~2 bytes a point.
pub const DENSE_CELL: u32 = 128;

/// No sub-cell table.
const NO_TABLE: u32 = u32::MAX;

/// One occupied cell: its run in the sorted points and, for a dense cell, where its sub-cell table
/// starts in the grid's tables.
#[derive(Debug, Clone, Copy)]
struct Run {
    start: u32,
    end: u32,
    table: u32,
}

/// A hashed two-level voxel grid over points (see the module docs).
pub struct NearGrid {
    radius: f64,
    cell: f64,
    sub: f64,
    anchor: Vector3<f64>,
    runs: HashMap<u64, Run, CellHashBuilder>,
    /// Per dense cell, `SUB_CELLS + 1` starts (absolute slots in `points`) of its sub-cells.
    tables: Vec<u32>,
    /// The points, sorted by cell, then sub-cell, then input order.
    points: Vec<Point3<f64>>,
    /// Index of each sorted point in the slice the grid was built from.
    indices: Vec<u32>,
}

impl NearGrid {
    /// The grid for queries within `radius` metres (cells of edge 2 × `radius`); neighbour indices
    /// refer to `points`.
    ///
    /// Errors on a radius that is not a positive finite number, one so small that the cloud spans
    /// more than 2²¹ cells along an axis, and clouds of 2³² points or more. An empty cloud gives an
    /// empty grid whose queries return nothing.
    pub fn new(points: &[Point3<f64>], radius: f64) -> Result<Self> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(RegistrationError::InvalidParameter(format!("grid radius must be a positive number, got {radius}")));
        }
        let cell = 2.0 * radius;
        let empty = NearGrid {
            radius,
            cell,
            sub: cell / SUB as f64,
            anchor: Vector3::zeros(),
            runs: HashMap::default(),
            tables: Vec::new(),
            points: Vec::new(),
            indices: Vec::new(),
        };
        let Some((min, _)) = grid_bounds(points, cell, 0, "grid cell")? else { return Ok(empty) };
        let grid = NearGrid { anchor: min, ..empty };
        let bits = |p: &Point3<f64>| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        let mut keyed: Vec<(u64, u8, [u64; 3], u32)> = points
            .par_iter()
            .with_min_len(PARALLEL_CHUNK)
            .enumerate()
            .map(|(i, p)| {
                let c = grid.cell_of(p);
                (pack(c[0], c[1], c[2]), grid.sub_of(&(p.coords - grid.anchor), &c), bits(p), i as u32)
            })
            .collect();
        // Sorted by (cell, sub-cell, coordinates, index), copies of one point are neighbours and the
        // first kept is the lowest index: the grid does not depend on the thread count. Copies are
        // dropped: they answer no query differently, and a scanner's invalid returns (KITTI's 5 000
        // points at the sensor origin) would otherwise be scanned by every query near them.
        keyed.par_sort_unstable();
        keyed.dedup_by(|b, a| a.2 == b.2);
        let keyed: Vec<(u64, u8, u32)> = keyed.into_iter().map(|(c, s, _, i)| (c, s, i)).collect();
        let mut runs: HashMap<u64, Run, CellHashBuilder> = HashMap::default();
        let mut tables = Vec::new();
        let mut start = 0;
        for i in 1..=keyed.len() {
            if i < keyed.len() && keyed[i].0 == keyed[start].0 {
                continue;
            }
            let mut table = NO_TABLE;
            if (i - start) as u32 > DENSE_CELL {
                table = tables.len() as u32;
                let mut at = start;
                for s in 0..=SUB_CELLS {
                    while at < i && (keyed[at].1 as usize) < s {
                        at += 1;
                    }
                    tables.push(at as u32);
                }
            }
            runs.insert(keyed[start].0, Run { start: start as u32, end: i as u32, table });
            start = i;
        }
        let sorted = keyed.iter().map(|&(_, _, i)| points[i as usize]).collect();
        let indices = keyed.into_iter().map(|(_, _, i)| i).collect();
        Ok(NearGrid { runs, tables, points: sorted, indices, ..grid })
    }

    /// Radius the grid was built for, metres.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Number of distinct points in the grid.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the grid holds no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Cell indices of `p` (unclamped: outside the grid they may be negative or past [`AXIS_MAX`]).
    #[inline]
    fn cell_of(&self, p: &Point3<f64>) -> [i64; 3] {
        let r = (p.coords - self.anchor) / self.cell;
        [floor_index(r.x), floor_index(r.y), floor_index(r.z)]
    }

    /// Sub-cell of a point at `local` (= p − anchor) in cell `c`, as `x·SUB² + y·SUB + z`, clamped
    /// into the cell (rounding can put a point on a cell's far face).
    #[inline]
    fn sub_of(&self, local: &Vector3<f64>, c: &[i64; 3]) -> u8 {
        let s = |x: f64, i: i64| (floor_index(x / self.sub) - i * SUB).clamp(0, SUB - 1);
        (s(local.x, c[0]) * SUB * SUB + s(local.y, c[1]) * SUB + s(local.z, c[2])) as u8
    }

    /// The nearest point to `q` if one lies within `radius` (metres). Exact for any radius; fastest
    /// up to the grid's own radius (at most 8 cells).
    #[inline]
    pub fn nearest_within(&self, q: &Point3<f64>, radius: f64) -> Option<Neighbour> {
        if !(radius >= 0.0) || self.points.is_empty() {
            return None;
        }
        let query = Query { q, local: q.coords - self.anchor };
        let mut best = Best { slot: None, dist_sq: radius * radius };
        // The cell holding q first: its nearest point prunes most of the others, and the cells left
        // to visit are those within the best distance so far, not within the radius.
        let own = self.cell_of(q);
        self.visit(own, &query, &mut best);
        let reach = Vector3::repeat(best.dist_sq.sqrt());
        let (lo, hi) = (self.cell_of(&(q - reach)), self.cell_of(&(q + reach)));
        for i in lo[0].max(0)..=hi[0].min(AXIS_MAX) {
            for j in lo[1].max(0)..=hi[1].min(AXIS_MAX) {
                for k in lo[2].max(0)..=hi[2].min(AXIS_MAX) {
                    // Compared per axis: an array compare stored the three indices and read them
                    // back as one vector, a store-forwarding stall per cell.
                    if (i, j, k) != (own[0], own[1], own[2]) {
                        self.visit([i, j, k], &query, &mut best);
                    }
                }
            }
        }
        best.slot.map(|s| Neighbour { index: self.indices[s as usize] as usize, dist_sq: best.dist_sq })
    }

    /// Scans cell `c` for a point nearer the query than `best`, unless it lies outside the key
    /// range, is empty or its box is already farther than `best`; a dense cell sub-cell by sub-cell.
    #[inline]
    fn visit(&self, c: [i64; 3], query: &Query, best: &mut Best) {
        if c.iter().any(|&i| !(0..=AXIS_MAX).contains(&i)) {
            return;
        }
        let corner = Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64) * self.cell;
        if box_gap_sq(&query.local, &corner, self.cell) > best.dist_sq {
            return;
        }
        let Some(run) = self.runs.get(&pack(c[0], c[1], c[2])) else { return };
        if run.table == NO_TABLE {
            self.scan(run.start, run.end, query.q, best);
            return;
        }
        let table = &self.tables[run.table as usize..run.table as usize + SUB_CELLS + 1];
        let sub_cell = |s: usize, best: &mut Best| {
            let (sx, sy, sz) = ((s as i64) / (SUB * SUB), (s as i64) / SUB % SUB, (s as i64) % SUB);
            let at = corner + Vector3::new(sx as f64, sy as f64, sz as f64) * self.sub;
            if table[s] < table[s + 1] && box_gap_sq(&query.local, &at, self.sub) <= best.dist_sq {
                self.scan(table[s], table[s + 1], query.q, best);
            }
        };
        let own = self.sub_of(&query.local, &c) as usize;
        sub_cell(own, best);
        // Sub-cells within the best distance so far of the query, per axis, within this cell.
        let reach = best.dist_sq.sqrt();
        let range = |a: usize| {
            let lo = floor_index((query.local[a] - reach) / self.sub) - c[a] * SUB;
            let hi = floor_index((query.local[a] + reach) / self.sub) - c[a] * SUB;
            (lo.clamp(0, SUB - 1), hi.clamp(0, SUB - 1))
        };
        let (rx, ry, rz) = (range(0), range(1), range(2));
        for x in rx.0..=rx.1 {
            for y in ry.0..=ry.1 {
                for z in rz.0..=rz.1 {
                    let s = (x * SUB * SUB + y * SUB + z) as usize;
                    if s != own {
                        sub_cell(s, best);
                    }
                }
            }
        }
    }

    /// Points in slots `a..b` nearer `q` than `best` replace it.
    #[inline]
    fn scan(&self, a: u32, b: u32, q: &Point3<f64>, best: &mut Best) {
        for s in a..b {
            let d = (self.points[s as usize] - q).norm_squared();
            if d <= best.dist_sq {
                *best = Best { slot: Some(s), dist_sq: d };
            }
        }
    }
}

/// One query: the point and its coordinates relative to the anchor.
struct Query<'a> {
    q: &'a Point3<f64>,
    local: Vector3<f64>,
}

/// The best point found so far (its slot in the sorted points) and its squared distance, or the
/// squared radius while there is none.
struct Best {
    slot: Option<u32>,
    dist_sq: f64,
}

/// Squared distance from `x` to the axis-aligned cube with minimum corner `corner` and edge `edge`
/// (0 inside it).
#[inline]
fn box_gap_sq(x: &Vector3<f64>, corner: &Vector3<f64>, edge: f64) -> f64 {
    let g = |a: usize| (corner[a] - x[a]).max(x[a] - corner[a] - edge).max(0.0);
    let (gx, gy, gz) = (g(0), g(1), g(2));
    gx * gx + gy * gy + gz * gz
}

/// Fewest points a parallel job gets when keying a grid.
const PARALLEL_CHUNK: usize = 4096;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::search::test_clouds::floor_wall_blob;
    use crate::search::KdTree;

    fn cloud(n: usize, seed: u64) -> Vec<Point3<f64>> {
        floor_wall_blob(n, seed)
    }

    #[test]
    fn nearest_within_matches_the_kd_tree() {
        let pts = cloud(6000, 3);
        let tree = KdTree::new(&pts);
        let mut queries = cloud(3000, 99);
        // Queries outside the grid's bounds, on both sides.
        queries.extend([Point3::new(-0.05, 0.5, 0.0), Point3::new(4.04, 3.02, -0.03), Point3::new(-1e3, 0.0, 0.0)]);
        for built in [0.02, 0.05, 0.2, 0.5] {
            let grid = NearGrid::new(&pts, built).unwrap();
            // The blob holds ~1000 points per 0.4 m cell: sub-cell tables are exercised.
            assert_eq!(!grid.tables.is_empty(), built >= 0.2, "built for {built}");
            // At, below and above the radius the grid was built for.
            for radius in [built, 0.5 * built, 3.0 * built] {
                for q in &queries {
                    let a = grid.nearest_within(q, radius);
                    let b = tree.nearest_within(q, radius);
                    assert_eq!(a.is_some(), b.is_some(), "radius {radius} grid {built} at {q}");
                    if let (Some(a), Some(b)) = (a, b) {
                        assert!((a.dist_sq - b.dist_sq).abs() < 1e-15, "{} vs {}", a.dist_sq, b.dist_sq);
                        assert_eq!((pts[a.index] - q).norm_squared(), a.dist_sq);
                    }
                }
            }
        }
    }

    #[test]
    fn radius_is_inclusive_and_empty_grids_answer_nothing() {
        let pts = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(1.0, 0.0, 0.0)];
        let grid = NearGrid::new(&pts, 0.25).unwrap();
        assert_eq!(grid.radius(), 0.25);
        let n = grid.nearest_within(&Point3::new(0.75, 0.0, 0.0), 0.25).unwrap();
        assert_eq!((n.index, n.dist_sq), (1, 0.0625));
        assert!(grid.nearest_within(&Point3::new(0.5, 0.0, 0.0), 0.25).is_none());
        assert!(grid.nearest_within(&Point3::new(0.5, 0.0, 0.0), f64::NAN).is_none());
        let empty = NearGrid::new(&[], 0.1).unwrap();
        assert!(empty.is_empty());
        assert!(empty.nearest_within(&Point3::origin(), 1.0).is_none());
    }

    #[test]
    fn a_dense_cell_finds_its_nearest_in_any_sub_cell() {
        // 500 points at one spot, plus one point per sub-cell: one dense cell.
        let mut pts: Vec<Point3<f64>> = (0..500).map(|i| Point3::new(0.1, 0.1, 0.1 + i as f64 * 1e-5)).collect();
        pts.extend((0..64).map(|s| Point3::new((s / 16) as f64 * 0.125 + 0.06, (s / 4 % 4) as f64 * 0.125 + 0.06, (s % 4) as f64 * 0.125 + 0.06)));
        let grid = NearGrid::new(&pts, 0.25).unwrap();
        assert_eq!(grid.tables.len(), SUB_CELLS + 1);
        for (i, p) in pts.iter().enumerate().skip(500) {
            let n = grid.nearest_within(&(p + Vector3::new(0.001, -0.001, 0.0)), 0.25).unwrap();
            assert_eq!(n.index, i);
        }
    }

    #[test]
    fn copies_of_a_point_answer_with_the_first() {
        let mut pts = vec![Point3::new(0.3, 0.0, 0.0); 1000];
        pts.insert(0, Point3::new(0.0, 0.0, 0.0));
        pts.push(Point3::new(0.3, 0.0, 0.0));
        let grid = NearGrid::new(&pts, 0.5).unwrap();
        assert_eq!(grid.len(), 2);
        let n = grid.nearest_within(&Point3::new(0.25, 0.0, 0.0), 0.5).unwrap();
        assert_eq!(n.index, 1);
        assert!((n.dist_sq - 0.0025).abs() < 1e-15);
    }

    #[test]
    fn bad_radii_are_errors() {
        let pts = vec![Point3::origin(), Point3::new(1e6, 0.0, 0.0)];
        assert!(NearGrid::new(&pts, 0.0).is_err());
        assert!(NearGrid::new(&pts, f64::INFINITY).is_err());
        assert!(NearGrid::new(&pts, 0.01).is_err());
        assert_eq!(NearGrid::new(&pts, 1.0).unwrap().len(), 2);
    }
}
