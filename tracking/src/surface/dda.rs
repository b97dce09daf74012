//! The fast path's coarse stage: a two-level 3D DDA (Amanatides & Woo) through the bricks and
//! their fine voxels, and in each set voxel the exact paper rule — the first range at which the ray
//! comes within τ of a stored point, solved in closed form per candidate point (ray ∩ τ-ball).
//!
//! Because the voxel bits are dilated conservatively (see [`super::grid`]), the first range found
//! this way is the exact first range of the continuous rule, not a sample of it; the reference's
//! sphere tracing finds the same range up to its minimum step.

use nalgebra::Vector3;

use super::grid::{Grid, BRICK};

/// A DDA walk over cells of side `size` restricted to cells `lo..=hi` per axis.
struct Walk {
    cell: [i64; 3],
    step: [i64; 3],
    t_max: [f64; 3],
    t_delta: [f64; 3],
    lo: [i64; 3],
    hi: [i64; 3],
}

impl Walk {
    fn new(o: &Vector3<f64>, d: &Vector3<f64>, t: f64, size: f64, lo: [i64; 3], hi: [i64; 3]) -> Walk {
        let p = o + d * t;
        let mut w = Walk { cell: [0; 3], step: [0; 3], t_max: [f64::INFINITY; 3], t_delta: [f64::INFINITY; 3], lo, hi };
        for a in 0..3 {
            let c = ((p[a] / size).floor() as i64).clamp(lo[a], hi[a]);
            w.cell[a] = c;
            if d[a] > 0.0 {
                w.step[a] = 1;
                w.t_max[a] = ((c + 1) as f64 * size - o[a]) / d[a];
                w.t_delta[a] = size / d[a];
            } else if d[a] < 0.0 {
                w.step[a] = -1;
                w.t_max[a] = (c as f64 * size - o[a]) / d[a];
                w.t_delta[a] = -size / d[a];
            }
        }
        w
    }

    /// Range at which the walk leaves the current cell.
    #[inline]
    fn exit(&self) -> f64 {
        self.t_max[0].min(self.t_max[1]).min(self.t_max[2])
    }

    /// Steps into the next cell; false when that leaves `lo..=hi`.
    #[inline]
    fn advance(&mut self) -> bool {
        let a = if self.t_max[0] <= self.t_max[1] && self.t_max[0] <= self.t_max[2] {
            0
        } else if self.t_max[1] <= self.t_max[2] {
            1
        } else {
            2
        };
        self.cell[a] += self.step[a];
        self.t_max[a] += self.t_delta[a];
        self.cell[a] >= self.lo[a] && self.cell[a] <= self.hi[a]
    }
}

/// The first range in `[t_start, t_end]` at which the ray (grid coordinates, unit `d`) is within
/// `tau` of a stored point, with that point.
///
/// Every point whose τ-ball the ray enters at range `t` lies within the reach of the set voxel
/// holding the ray at `t`, so once the neighbourhoods of all set voxels up to the current one are
/// tested, the earliest entry found is final as soon as it falls in the current voxel. Consecutive
/// set voxels usually share a face, and then only the slab of neighbours new to the second one is
/// tested: a third of the cube at reach 1, which is most of the march on a grazing ray through a
/// surface's dilated shell.
pub(crate) fn first_hit(grid: &Grid, o: &Vector3<f64>, d: &Vector3<f64>, tau: f64, t_start: f64, t_end: f64) -> Option<(f64, Vector3<f64>)> {
    let side = BRICK as f64 * grid.voxel;
    let top = [grid.dims[0] / BRICK - 1, grid.dims[1] / BRICK - 1, grid.dims[2] / BRICK - 1];
    let mut bricks = Walk::new(o, d, t_start, side, [0; 3], top);
    let mut search = Candidates { best: None, last: None };
    let mut t = t_start;
    loop {
        let exit = bricks.exit().max(t).min(t_end);
        // The clearance byte says "empty" without touching the 4× larger index.
        let clearance = grid.clearance(bricks.cell);
        if let Some(brick) = if clearance == 0 { grid.brick(bricks.cell) } else { None } {
            let lo = bricks.cell.map(|c| c * BRICK);
            let hi = lo.map(|c| c + BRICK - 1);
            let mut voxels = Walk::new(o, d, t, grid.voxel, lo, hi);
            let mut tv = t;
            loop {
                let tv_exit = voxels.exit().max(tv).min(exit);
                if grid.is_set(brick, voxels.cell) {
                    search.test_around(grid, o, d, tau, t_start, voxels.cell);
                    if let Some(hit) = search.best.filter(|&(bt, _)| bt <= tv_exit) {
                        return Some(hit);
                    }
                }
                if tv_exit >= exit || !voxels.advance() {
                    break;
                }
                tv = tv_exit;
            }
        }
        if exit >= t_end {
            return search.best.filter(|&(bt, _)| bt <= t_end);
        }
        let jump = match clearance {
            k if k >= 2 => {
                let reach = (k - 1) as i64;
                let lo = bricks.cell.map(|c| (c - reach) as f64 * side);
                let hi = bricks.cell.map(|c| (c + reach + 1) as f64 * side);
                clip_to_box(o, d, &Vector3::from(lo), &Vector3::from(hi)).map_or(exit, |(_, out)| out.min(t_end))
            }
            _ => exit,
        };
        if jump > exit {
            if jump >= t_end {
                return search.best.filter(|&(bt, _)| bt <= t_end);
            }
            bricks = Walk::new(o, d, jump, side, [0; 3], top);
            t = jump;
            continue;
        }
        if !bricks.advance() {
            return search.best.filter(|&(bt, _)| bt <= t_end);
        }
        t = exit;
    }
}

/// The earliest τ-ball entry among the points tested so far along one ray.
struct Candidates {
    best: Option<(f64, Vector3<f64>)>,
    /// The set voxel whose neighbourhood was tested last.
    last: Option<[i64; 3]>,
}

impl Candidates {
    /// Tests the points within reach of voxel `v` that the last tested voxel's neighbourhood did
    /// not cover.
    fn test_around(&mut self, grid: &Grid, o: &Vector3<f64>, d: &Vector3<f64>, tau: f64, t_min: f64, v: [i64; 3]) {
        let r = grid.reach;
        let mut lo = [-r; 3];
        let mut hi = [r; 3];
        if let Some(p) = self.last {
            let diff = [v[0] - p[0], v[1] - p[1], v[2] - p[2]];
            let moved = diff.iter().filter(|&&c| c != 0).count();
            if let Some(a) = (0..3).find(|&a| diff[a].abs() == 1).filter(|_| moved == 1) {
                lo[a] = diff[a] * r;
                hi[a] = diff[a] * r;
            }
        }
        self.last = Some(v);
        for dz in lo[2]..=hi[2] {
            for dy in lo[1]..=hi[1] {
                for dx in lo[0]..=hi[0] {
                    grid.for_points_in([v[0] + dx, v[1] + dy, v[2] + dz], |p| {
                        if let Some(t) = ball_entry(o, d, &p, tau, t_min) {
                            if self.best.is_none_or(|(bt, _)| t < bt) {
                                self.best = Some((t, p));
                            }
                        }
                    });
                }
            }
        }
    }
}

/// The first range ≥ `t_min` at which the ray is within `tau` of `p`, if any: the entry of the
/// ray into the ball, or `t_min` itself when the ray is already inside there.
#[inline]
pub(crate) fn ball_entry(o: &Vector3<f64>, d: &Vector3<f64>, p: &Vector3<f64>, tau: f64, t_min: f64) -> Option<f64> {
    let w = p - o;
    let b = w.dot(d);
    let disc = b * b - (w.norm_squared() - tau * tau);
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    if b + s < t_min {
        return None;
    }
    Some((b - s).max(t_min))
}

/// The ranges over which the ray is inside the box `[lo, hi]`, if it meets it at a range ≥ 0.
pub(crate) fn clip_to_box(o: &Vector3<f64>, d: &Vector3<f64>, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        if d[a] == 0.0 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return None;
            }
            continue;
        }
        let (mut ta, mut tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
    }
    (t0 <= t1).then_some((t0, t1))
}
