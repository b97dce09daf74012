//! Every point within a radius, by vertical columns of a horizontal grid sorted by height.
//!
//! Why not the k-d tree: normals and FPFH ask, for every point of a downsampled cloud, for its
//! nearest ~100 points within a radius of a few voxels. kiddo's bounded k-nearest query keeps a heap
//! and backtracks through the tree per query; with the radius known for the whole batch a grid
//! answers the same question by scanning a few contiguous runs of points.
//!
//! Layout: the x-y plane is cut into square columns of edge r (the radius the grid is built for);
//! points are sorted by column, then by z. A query at radius ρ visits the columns within ρ of it in
//! x-y (at most 3 × 3 at ρ = r) and in each one, by two binary searches on z, only the run of points
//! inside the ball's slab over that column (half-height √(ρ² − gap²)). What it scans is a few times
//! the ball's volume, in order in memory; the exact distance test in `f64` decides. Edges of r/1.5,
//! r/2, r/3 and r/4 (more, thinner columns) were 10 %, 20 %, 50 % and 80 % slower on 3DMatch.
//!
//! The edge is only a speed parameter: every answer is exact for any ρ. A cloud so wide that the
//! columns would overflow the packed keys gets wider columns (slower, still exact), so building never
//! fails on geometry. Non-finite points are left out: they lie within no finite radius of anything.

use std::collections::HashMap;

use nalgebra::Point3;
use rayon::prelude::*;

use super::Neighbour;
use super::cell_hash::{AXIS_MAX, CellHashBuilder, pack};
use crate::error::{RegistrationError, Result};

/// Columns per radius along each horizontal axis.
const COLUMNS_PER_RADIUS: f64 = 1.0;

/// A grid of vertical columns over points, each column sorted by z (see the module docs).
pub struct ColumnGrid {
    edge: f64,
    anchor: [f64; 2],
    /// Column indices of the points' largest x and y: queries never look past them.
    last: [i64; 2],
    /// Run of each occupied column in `points`, keyed by [`pack`]`(i, j, 0)`.
    columns: HashMap<u64, (u32, u32), CellHashBuilder>,
    /// The finite points, sorted by column, then z, then input order.
    points: Vec<[f64; 3]>,
    /// Index of each sorted point in the slice the grid was built from.
    indices: Vec<u32>,
}

impl ColumnGrid {
    /// The grid for queries within about `radius` metres (columns of edge `radius`, wider for a
    /// cloud too wide for the keys); neighbour indices refer to `points`.
    ///
    /// Errors on a radius that is not a positive finite number and on clouds of 2³² points or more.
    pub fn new(points: &[Point3<f64>], radius: f64) -> Result<Self> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(RegistrationError::InvalidParameter(format!("column grid radius must be a positive number, got {radius}")));
        }
        if u32::try_from(points.len()).is_err() {
            return Err(RegistrationError::InvalidInput(format!("{} points are more than one grid takes (2^32)", points.len())));
        }
        let finite = |p: &&Point3<f64>| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
        let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in points.iter().filter(finite) {
            min = [min[0].min(p.x), min[1].min(p.y)];
            max = [max[0].max(p.x), max[1].max(p.y)];
        }
        if min[0] > max[0] {
            return Ok(ColumnGrid {
                edge: radius,
                anchor: [0.0; 2],
                last: [0; 2],
                columns: HashMap::default(),
                points: Vec::new(),
                indices: Vec::new(),
            });
        }
        // Wide enough that the extent spans fewer than AXIS_MAX − 1 columns (margin for rounding).
        let span = (max[0] - min[0]).max(max[1] - min[1]);
        let edge = (radius / COLUMNS_PER_RADIUS).max(span / (AXIS_MAX - 2) as f64);
        let mut grid = ColumnGrid { edge, anchor: min, last: [0; 2], columns: HashMap::default(), points: Vec::new(), indices: Vec::new() };
        grid.last = [grid.column(max[0], 0), grid.column(max[1], 1)];
        let mut keyed: Vec<(u64, f64, u32)> = points
            .par_iter()
            .enumerate()
            .filter(|(_, p)| finite(p))
            .map(|(i, p)| (pack(grid.column(p.x, 0), grid.column(p.y, 1), 0), p.z, i as u32))
            .collect();
        keyed.par_sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut start = 0;
        for i in 1..=keyed.len() {
            if i == keyed.len() || keyed[i].0 != keyed[start].0 {
                grid.columns.insert(keyed[start].0, (start as u32, i as u32));
                start = i;
            }
        }
        grid.points = keyed.iter().map(|&(_, _, i)| points[i as usize].coords.into()).collect();
        grid.indices = keyed.into_iter().map(|(_, _, i)| i).collect();
        Ok(grid)
    }

    /// Number of points in the grid (the finite ones).
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the grid holds no point.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Column index of coordinate `x` along horizontal axis `axis`, clamped into the key range.
    /// Truncation is the floor here: the two differ only below 0, which clamps to 0 either way
    /// (and `floor` is a library call on the baseline x86-64 target).
    #[inline]
    fn column(&self, x: f64, axis: usize) -> i64 {
        (((x - self.anchor[axis]) / self.edge) as i64).clamp(0, AXIS_MAX)
    }

    /// Appends to `out` every point within `radius` (inclusive) of `q`, in no particular order, with
    /// its exact squared distance. Exact for any radius.
    pub fn within(&self, q: &Point3<f64>, radius: f64, out: &mut Vec<Neighbour>) {
        let r2 = radius * radius;
        if !(r2 >= 0.0) || self.points.is_empty() {
            return;
        }
        // Column boxes are widened by a hair so that rounding in `column` never prunes a column
        // holding a point at the radius; the distance test below is exact.
        let slack = self.edge * 1e-6;
        let (i0, i1) = (self.column(q.x - radius, 0), self.column(q.x + radius, 0).min(self.last[0]));
        let (j0, j1) = (self.column(q.y - radius, 1), self.column(q.y + radius, 1).min(self.last[1]));
        for i in i0..=i1 {
            let gx = self.gap(q.x, i, 0, slack);
            for j in j0..=j1 {
                let gy = self.gap(q.y, j, 1, slack);
                let g2 = gx * gx + gy * gy;
                if g2 > r2 {
                    continue;
                }
                let Some(&(start, end)) = self.columns.get(&pack(i, j, 0)) else { continue };
                let half = (r2 - g2).sqrt() + slack;
                let run = &self.points[start as usize..end as usize];
                let lo = run.partition_point(|p| p[2] < q.z - half);
                let hi = lo + run[lo..].partition_point(|p| p[2] <= q.z + half);
                for (s, p) in run[lo..hi].iter().enumerate() {
                    let d = [p[0] - q.x, p[1] - q.y, p[2] - q.z];
                    let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    if d2 <= r2 {
                        out.push(Neighbour { index: self.indices[start as usize + lo + s] as usize, dist_sq: d2 });
                    }
                }
            }
        }
    }

    /// Distance along `axis` from `x` to column `i`'s extent, widened by `slack` (0 inside it).
    #[inline]
    fn gap(&self, x: f64, i: i64, axis: usize, slack: f64) -> f64 {
        let lo = self.anchor[axis] + i as f64 * self.edge - slack;
        let hi = lo + self.edge + 2.0 * slack;
        (lo - x).max(x - hi).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::search::test_clouds::floor_wall_blob;

    fn cloud(n: usize, seed: u64) -> Vec<Point3<f64>> {
        floor_wall_blob(n, seed)
    }

    fn brute(points: &[Point3<f64>], q: &Point3<f64>, radius: f64) -> Vec<(usize, f64)> {
        let mut v: Vec<(usize, f64)> =
            points.iter().enumerate().map(|(i, p)| (i, (p - q).norm_squared())).filter(|&(_, d)| d <= radius * radius).collect();
        v.sort_by_key(|&(i, _)| i);
        v
    }

    #[test]
    fn within_matches_brute_force_at_any_radius() {
        let pts = cloud(3000, 7);
        let mut queries = cloud(300, 11);
        queries.extend([Point3::new(-0.3, 0.5, 0.0), Point3::new(4.1, 3.05, -0.02), Point3::new(-1e3, 0.0, 0.0)]);
        for built in [0.05, 0.2] {
            let grid = ColumnGrid::new(&pts, built).unwrap();
            assert_eq!(grid.len(), pts.len());
            for radius in [0.0, 0.5 * built, built, 4.0 * built] {
                for q in &queries {
                    let mut got = Vec::new();
                    grid.within(q, radius, &mut got);
                    let mut got: Vec<(usize, f64)> = got.into_iter().map(|n| (n.index, n.dist_sq)).collect();
                    got.sort_by_key(|&(i, _)| i);
                    assert_eq!(got, brute(&pts, q, radius), "radius {radius} grid {built} at {q}");
                }
            }
        }
    }

    #[test]
    fn a_point_exactly_at_the_radius_on_a_column_edge_is_found() {
        // Columns of 0.1 m: the neighbours sit on column boundaries, exactly 0.1 m away.
        let pts = vec![Point3::new(0.0, 0.0, 0.0), Point3::new(0.1, 0.0, 0.0), Point3::new(0.0, 0.0, 0.1), Point3::new(0.05, 0.05, 0.0)];
        let grid = ColumnGrid::new(&pts, 0.1).unwrap();
        let mut got = Vec::new();
        grid.within(&pts[0], 0.1, &mut got);
        got.sort_by_key(|n| n.index);
        assert_eq!(got.iter().map(|n| n.index).collect::<Vec<_>>(), vec![0, 1, 2, 3]);
    }

    #[test]
    fn hostile_clouds_build_and_answer_exactly() {
        // Non-finite points are never neighbours; a cloud too wide for columns of r gets wider ones.
        let pts =
            vec![Point3::new(f64::NAN, 0.0, 0.0), Point3::new(0.0, 0.0, 0.0), Point3::new(1e9, 0.0, f64::INFINITY), Point3::new(1e9, 1e-3, 0.0)];
        let grid = ColumnGrid::new(&pts, 1e-2).unwrap();
        assert_eq!(grid.len(), 2);
        let mut got = Vec::new();
        grid.within(&Point3::new(1e9, 0.0, 0.0), 1e-2, &mut got);
        assert_eq!(got.iter().map(|n| n.index).collect::<Vec<_>>(), vec![3]);
        got.clear();
        grid.within(&Point3::new(f64::NAN, 0.0, 0.0), 1.0, &mut got);
        assert!(got.is_empty());
        assert!(ColumnGrid::new(&pts, 0.0).is_err());
        assert!(ColumnGrid::new(&pts, f64::NAN).is_err());
        let empty = ColumnGrid::new(&[], 1.0).unwrap();
        assert!(empty.is_empty());
        empty.within(&Point3::origin(), 1.0, &mut got);
        assert!(got.is_empty());
    }
}
