//! The fast path's coarse stage: one 3D DDA (Amanatides & Woo) over the fine voxels, skipping
//! empty bricks by their clearance, and in each set voxel the exact paper rule — the first range
//! at which the ray comes within τ of a stored point, solved in closed form per candidate point
//! (ray ∩ τ-ball).
//!
//! Because the voxel bits are dilated conservatively (see [`super::grid`]), the first range found
//! this way is the exact first range of the continuous rule, not a sample of it; the reference's
//! sphere tracing finds the same range up to its minimum step.
//!
//! The walk is a single fine-voxel walk per ray: it looks at a brick only when it crosses a brick
//! face. Where the ray is above everything in the block of columns around it ([`super::columns`])
//! it jumps to where it leaves that block or comes down to its top, without reading the brick
//! index; otherwise it reads the brick's index entry and jumps the cube of empty bricks the
//! clearance gives, crosses a non-empty brick whose set z-slices the ray does not pass through in
//! one step, or walks the brick's voxels. A jump sets the exit axis' cell exactly, so it makes
//! progress whatever the rounding. The direction's reciprocals are computed once, so the walk does
//! no division.

use nalgebra::Vector3;

use super::grid::{floor_index, Brick, Entry, Grid, BRICK};

/// A box of fine voxels, `lo..=hi` per axis.
type Voxels = ([i64; 3], [i64; 3]);

/// The fine voxels of the box of bricks `lo..=hi`.
#[inline]
fn of_bricks(lo: [i64; 3], hi: [i64; 3]) -> Voxels {
    (lo.map(|c| c * BRICK), hi.map(|c| c * BRICK + BRICK - 1))
}

/// The fine-voxel walk of one ray.
struct Walk {
    cell: [i64; 3],
    step: [i64; 3],
    /// Range at which the ray crosses the next voxel face on each axis.
    t_max: [f64; 3],
    t_delta: [f64; 3],
    /// Reciprocal direction (infinite on an axis the ray is parallel to).
    inv: [f64; 3],
}

/// What a step of the walk did.
enum Step {
    /// Moved into a voxel of the same brick.
    Within,
    /// Moved into another brick.
    NewBrick,
    /// Left the grid.
    Left,
}

impl Walk {
    /// Starts in the voxel holding the ray at range `t` (clamped into the grid).
    fn new(grid: &Grid, o: &Vector3<f64>, d: &Vector3<f64>, t: f64) -> Walk {
        let inv = [0, 1, 2].map(|a| 1.0 / d[a]);
        let step = [0, 1, 2].map(|a| i64::from(d[a] > 0.0) - i64::from(d[a] < 0.0));
        let t_delta = [0, 1, 2].map(|a| if step[a] == 0 { f64::INFINITY } else { grid.voxel * inv[a].abs() });
        let cell = grid.voxel_of(&(o + d * t));
        let mut w = Walk { cell, step, t_max: [f64::INFINITY; 3], t_delta, inv };
        w.reset_t_max(grid, o);
        w
    }

    fn reset_t_max(&mut self, grid: &Grid, o: &Vector3<f64>) {
        for a in 0..3 {
            if self.step[a] != 0 {
                let face = self.cell[a] + i64::from(self.step[a] > 0);
                self.t_max[a] = (face as f64 * grid.voxel - o[a]) * self.inv[a];
            }
        }
    }

    /// The brick holding the current voxel.
    #[inline]
    fn brick(&self) -> [i64; 3] {
        self.cell.map(|c| c / BRICK)
    }

    /// Range at which the ray leaves the current voxel.
    #[inline]
    fn exit(&self) -> f64 {
        self.t_max[0].min(self.t_max[1]).min(self.t_max[2])
    }

    /// Steps into the next voxel.
    #[inline]
    fn advance(&mut self, grid: &Grid) -> Step {
        let a = if self.t_max[0] <= self.t_max[1] && self.t_max[0] <= self.t_max[2] {
            0
        } else if self.t_max[1] <= self.t_max[2] {
            1
        } else {
            2
        };
        let c = self.cell[a] + self.step[a];
        if c < 0 || c >= grid.dims[a] {
            return Step::Left;
        }
        self.cell[a] = c;
        self.t_max[a] += self.t_delta[a];
        let entered = if self.step[a] > 0 { 0 } else { BRICK - 1 };
        if c % BRICK == entered { Step::NewBrick } else { Step::Within }
    }

    /// Range at which the ray leaves the box `(lo, hi)` (which holds the current voxel), and
    /// through which axis' face.
    #[inline]
    fn box_exit(&self, grid: &Grid, o: &Vector3<f64>, (lo, hi): Voxels) -> (f64, usize) {
        let (mut t, mut axis) = (f64::INFINITY, 3);
        for a in 0..3 {
            if self.step[a] != 0 {
                let face = if self.step[a] > 0 { hi[a] + 1 } else { lo[a] };
                let ta = (face as f64 * grid.voxel - o[a]) * self.inv[a];
                if ta < t {
                    (t, axis) = (ta, a);
                }
            }
        }
        (t, axis)
    }

    /// Moves to the first voxel past the box `(lo, hi)` (which holds the current voxel); the range
    /// at which it left, or `None` when that leaves the grid.
    fn leave_box(&mut self, grid: &Grid, o: &Vector3<f64>, d: &Vector3<f64>, (lo, hi): Voxels) -> Option<f64> {
        let (t, axis) = self.box_exit(grid, o, (lo, hi));
        if axis == 3 {
            return None;
        }
        let across = if self.step[axis] > 0 { hi[axis] + 1 } else { lo[axis] - 1 };
        if across < 0 || across >= grid.dims[axis] {
            return None;
        }
        for a in 0..3 {
            self.cell[a] = if a == axis {
                across
            } else {
                // Never behind the current voxel: the cells only move forward, so the walk ends.
                let c = floor_index((o[a] + d[a] * t) / grid.voxel);
                let c = match self.step[a] {
                    1 => c.max(self.cell[a]),
                    -1 => c.min(self.cell[a]),
                    _ => self.cell[a],
                };
                c.clamp(lo[a], hi[a]).clamp(0, grid.dims[a] - 1)
            };
        }
        self.reset_t_max(grid, o);
        Some(t)
    }

    /// Whether the ray, from the current voxel of brick `b` to where it leaves the brick (or
    /// `t_end`), passes through one of the z-slices in `slices` (bit z: local z = z). The exit
    /// height is widened by a hair so rounding never skips a slice the ray touches.
    #[inline]
    fn meets_slices(&self, grid: &Grid, o: &Vector3<f64>, d: &Vector3<f64>, b: [i64; 3], slices: u8, t_end: f64) -> bool {
        if slices == u8::MAX {
            return true;
        }
        let t = self.box_exit(grid, o, of_bricks(b, b)).0.min(t_end);
        let z = (o[2] + d[2] * t) / grid.voxel - b[2] as f64 * BRICK as f64;
        let here = self.cell[2] - b[2] * BRICK;
        let lo = floor_index(z - 1e-6).clamp(0, BRICK - 1).min(here);
        let hi = floor_index(z + 1e-6).clamp(0, BRICK - 1).max(here);
        let span = ((1u32 << (hi - lo + 1)) - 1) << lo;
        span & u32::from(slices) != 0
    }

    /// The largest block of brick columns around `b`'s that is empty from the current voxel's
    /// height up ([`super::columns`]), if there is one.
    #[inline]
    fn air_above(&self, grid: &Grid, b: [i64; 3]) -> Option<Voxels> {
        let level = grid.columns.empty_above(b[0], b[1], self.cell[2])?;
        let side = 1i64 << level;
        let (x, y) = ((b[0] & !(side - 1)) * BRICK, (b[1] & !(side - 1)) * BRICK);
        let top = grid.columns.top(level, b[0], b[1]);
        Some(([x, y, top], [x + side * BRICK - 1, y + side * BRICK - 1, grid.dims[2] - 1]))
    }

    /// What to do in brick `b`, just entered. The air over the map is told first, from the small
    /// column tops, so that it costs no index read.
    #[inline]
    fn visit<'g>(&self, grid: &'g Grid, o: &Vector3<f64>, d: &Vector3<f64>, b: [i64; 3], t_end: f64) -> Visit<'g> {
        if let Some(air) = self.air_above(grid, b) {
            return Visit::Jump(air);
        }
        match grid.entry(b) {
            Entry::Full(brick, slices) if self.meets_slices(grid, o, d, b, slices, t_end) => Visit::Voxels(brick),
            Entry::Full(..) => Visit::Jump(of_bricks(b, b)),
            Entry::Empty(clearance) => {
                let reach = (clearance.max(1) - 1) as i64;
                Visit::Jump(of_bricks(b.map(|c| c - reach), b.map(|c| c + reach)))
            }
        }
    }
}

/// What the walk does in a brick it enters.
enum Visit<'g> {
    /// Walk the brick's voxels.
    Voxels(&'g Brick),
    /// Jump to where the ray leaves this empty box around the current voxel: the block of columns
    /// empty from its height up, the cube of empty bricks the brick's clearance gives, or the brick
    /// itself when the ray misses its set slices.
    Jump(Voxels),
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
    let mut walk = Walk::new(grid, o, d, t_start);
    let mut search = Candidates { best: None, last: None };
    let done = |search: &Candidates| search.best.filter(|&(bt, _)| bt <= t_end);
    'bricks: loop {
        let b = walk.brick();
        let brick = match walk.visit(grid, o, d, b, t_end) {
            Visit::Voxels(brick) => {
                grid.prefetch(brick);
                brick
            }
            Visit::Jump(empty) => match walk.leave_box(grid, o, d, empty) {
                Some(t) if t < t_end => continue 'bricks,
                _ => return done(&search),
            },
        };
        loop {
            let exit = walk.exit().min(t_end);
            if Grid::is_set(brick, walk.cell) {
                search.test_around(grid, o, d, tau, t_start, walk.cell, (b, brick));
                if let Some(hit) = search.best.filter(|&(bt, _)| bt <= exit) {
                    return Some(hit);
                }
            }
            if exit >= t_end {
                return done(&search);
            }
            match walk.advance(grid) {
                Step::Within => {}
                Step::NewBrick => continue 'bricks,
                Step::Left => return done(&search),
            }
        }
    }
}

/// The earliest τ-ball entry among the points tested so far along one ray.
struct Candidates {
    best: Option<(f64, Vector3<f64>)>,
    /// The set voxel whose neighbourhood was tested last.
    last: Option<[i64; 3]>,
}

impl Candidates {
    /// Tests the points within reach of voxel `v` (in `brick`) that the last tested voxel's
    /// neighbourhood did not cover.
    #[allow(clippy::too_many_arguments)]
    fn test_around(&mut self, grid: &Grid, o: &Vector3<f64>, d: &Vector3<f64>, tau: f64, t_min: f64, v: [i64; 3], brick: ([i64; 3], &Brick)) {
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
        let lo = [0, 1, 2].map(|a| v[a] + lo[a]);
        let hi = [0, 1, 2].map(|a| v[a] + hi[a]);
        grid.for_points_in_box(lo, hi, brick, |p| {
            if let Some(t) = ball_entry(o, d, &p, tau, t_min) {
                if self.best.is_none_or(|(bt, _)| t < bt) {
                    self.best = Some((t, p));
                }
            }
        });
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
