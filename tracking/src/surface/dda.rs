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
pub(crate) fn first_hit(grid: &Grid, o: &Vector3<f64>, d: &Vector3<f64>, tau: f64, t_start: f64, t_end: f64) -> Option<(f64, Vector3<f64>)> {
    let side = BRICK as f64 * grid.voxel;
    let top = [grid.dims[0] / BRICK - 1, grid.dims[1] / BRICK - 1, grid.dims[2] / BRICK - 1];
    let mut bricks = Walk::new(o, d, t_start, side, [0; 3], top);
    let mut t = t_start;
    loop {
        let exit = bricks.exit().max(t).min(t_end);
        if let Some(brick) = grid.brick(bricks.cell) {
            let lo = bricks.cell.map(|c| c * BRICK);
            let hi = lo.map(|c| c + BRICK - 1);
            let mut voxels = Walk::new(o, d, t, grid.voxel, lo, hi);
            let mut tv = t;
            loop {
                let tv_exit = voxels.exit().max(tv).min(exit);
                if grid.is_set(brick, voxels.cell) {
                    if let Some(hit) = exact_in_voxel(grid, o, d, tau, voxels.cell, tv, tv_exit) {
                        return Some(hit);
                    }
                }
                if tv_exit >= exit || !voxels.advance() {
                    break;
                }
                tv = tv_exit;
            }
        }
        if exit >= t_end || !bricks.advance() {
            return None;
        }
        t = exit;
    }
}

/// The earliest entry into a τ-ball of a point near voxel `v` within `[ta, tb]`.
fn exact_in_voxel(grid: &Grid, o: &Vector3<f64>, d: &Vector3<f64>, tau: f64, v: [i64; 3], ta: f64, tb: f64) -> Option<(f64, Vector3<f64>)> {
    let r = grid.reach;
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for dz in -r..=r {
        for dy in -r..=r {
            for dx in -r..=r {
                grid.for_points_in([v[0] + dx, v[1] + dy, v[2] + dz], |p| {
                    if let Some(t) = ball_entry(o, d, &p, tau, ta) {
                        if t <= tb && best.is_none_or(|(bt, _)| t < bt) {
                            best = Some((t, p));
                        }
                    }
                });
            }
        }
    }
    best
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
