//! The sparse two-level occupancy grid the fast path walks, and the map points it refines against.
//!
//! Fine voxels of side `voxel` are grouped in bricks of 8³. A brick holds 512 occupancy bits,
//! **dilated by τ**: a voxel is set when its box lies within τ of some map point, so every place
//! where a ray comes within τ of a point lies in a set voxel and "first set voxel along the walk"
//! never skips a hit. Bricks that contain points also keep those points, sorted by voxel and
//! quantised to 16 bits per axis relative to the brick corner (resolution `8·voxel / 65535`,
//! 12 µm at the default 0.1 m), with a 512-bit mask of the voxels that hold points (a word per
//! z-slice) and one 16-bit offset per such voxel (found by rank: popcount), so the exact test in
//! a set voxel reads only the few points of the voxels within τ of it, and finds the filled ones
//! among its neighbours with a mask AND per slice. A dense offset table per brick (1 kB) would
//! dominate on a sparse UAV map, where a brick holds a handful of points.
//!
//! A dense index over the bounds, one 32-bit entry per brick, says which bricks hold anything.
//! An empty brick's entry holds its clearance ([`super::clearance`]), a non-empty one's its slot
//! and which of its 8 z-slices hold set voxels, so one read tells the walk how far it may jump, or
//! that the ray's slices through the brick miss everything in it (the air over a ground brick's
//! surface) without reading the brick. The index is laid out in tiles of 4×4 bricks in x–y, one
//! 64-byte cache line each: a CCTV ray runs nearly level over the surface, and in raster order
//! every step in y or z would be a new line. Over it, [`super::columns`] keeps how high the map
//! reaches per patch of columns.
//!
//! Memory: 6 bytes per point, 2 bytes per filled voxel (+2 per brick with points), 136 bytes per
//! non-empty brick, 4 bytes per brick of the bounds (the index, padded to whole tiles) and ~2.7
//! bytes per brick column ([`super::columns`]); [`Grid::memory_bytes`] adds them up. A brick may
//! hold at most 65 535 points (the map should be thinned; at 0.05 m a surface brick holds a few
//! hundred), and the map at most 2²⁴ non-empty bricks.

use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use super::columns::ColumnTops;
use crate::error::{Result, TrackingError};

/// Bricks per side of an index tile (x and y; a tile is one brick high).
const TILE: i64 = 4;
/// Fine voxels per brick side.
pub(crate) const BRICK: i64 = 8;
const EMPTY: u32 = u32::MAX;
/// Most non-empty bricks: a slot takes the low 24 bits of an index entry.
const MAX_SLOTS: usize = 1 << 24;
/// Largest coarse index we allocate (bricks over the bounds): 4 GiB of index would be absurd.
const MAX_BRICKS: usize = 1 << 29;

/// `v.floor() as i64`, without the call to libm's `floor` that a build for baseline x86-64 (no
/// SSE4.1 rounding instruction) makes of it: the walk takes a few floors per brick. The same value
/// for every input, saturating like `as`.
#[inline]
pub(crate) fn floor_index(v: f64) -> i64 {
    let i = v as i64;
    i.saturating_sub(i64::from(i as f64 > v))
}

/// What the index says about a brick.
pub(crate) enum Entry<'a> {
    /// Nothing within τ of it; the clearance of [`super::clearance`].
    Empty(u8),
    /// The brick, and a mask of its z-slices (bit z: local z = z) that hold set voxels.
    Full(&'a Brick, u8),
}

/// One non-empty brick.
#[derive(Clone)]
pub(crate) struct Brick {
    bits: [u64; 8],
    /// Which voxels hold points of their own (a subset of `bits`' support).
    filled: [u64; 8],
    first_point: u32,
    /// Start of this brick's run in `Grid::offsets`: per filled voxel in order, where its points
    /// start (relative to `first_point`), then one entry for the end.
    first_offset: u32,
}

/// See the module docs.
pub(crate) struct Grid {
    /// Site coordinates of the grid's minimum corner; every other coordinate here is relative to it.
    pub origin: Vector3<f64>,
    pub voxel: f64,
    /// Voxels within this many voxels of a set voxel can hold a point within τ of it.
    pub reach: i64,
    /// Size in fine voxels (multiples of [`BRICK`]).
    pub dims: [i64; 3],
    /// Size in bricks.
    pub bdims: [i64; 3],
    /// Index tiles per axis in x and y.
    tiles: [i64; 2],
    /// The highest set voxel over each patch of brick columns, see [`super::columns`].
    pub columns: ColumnTops,
    /// Per brick of the bounds: a slot (while building), then its [`Entry`] packed (see [`Grid::entry`]).
    coarse: Vec<u32>,
    bricks: Vec<Brick>,
    offsets: Vec<u16>,
    points: Vec<[u16; 3]>,
    quantum: f64,
}

impl Grid {
    /// Builds the grid over `points` (site frame; finite, non-empty: checked by the caller), with
    /// its corner `margin` below the points' minimum.
    pub fn build(points: &[Point3<f64>], tau: f64, voxel: f64, min: [f64; 3], max: [f64; 3]) -> Result<Grid> {
        let margin = tau + voxel;
        let origin = Vector3::new(min[0] - margin, min[1] - margin, min[2] - margin);
        let mut dims = [0i64; 3];
        for i in 0..3 {
            let n = ((max[i] - min[i] + 2.0 * margin) / voxel).ceil() as i64 + 1;
            dims[i] = (n + BRICK - 1) / BRICK * BRICK;
        }
        let bdims = [dims[0] / BRICK, dims[1] / BRICK, dims[2] / BRICK];
        let tiles = [(bdims[0] + TILE - 1) / TILE, (bdims[1] + TILE - 1) / TILE];
        let n_bricks = [tiles[0] * TILE, tiles[1] * TILE, bdims[2]].iter().try_fold(1usize, |a, &b| a.checked_mul(b as usize)).unwrap_or(usize::MAX);
        if n_bricks > MAX_BRICKS {
            return Err(TrackingError::Input(format!(
                "map bounds {:.0}×{:.0}×{:.0} m need {n_bricks} bricks of {:.2} m: too many; use a larger voxel",
                max[0] - min[0], max[1] - min[1], max[2] - min[2], BRICK as f64 * voxel
            )));
        }
        if points.len() >= EMPTY as usize {
            return Err(TrackingError::Input(format!("{} map points: at most {} are supported", points.len(), EMPTY - 1)));
        }
        let brick_side = BRICK as f64 * voxel;
        let quantum = brick_side / 65535.0;
        let mut grid = Grid {
            origin,
            voxel,
            reach: (tau / voxel).ceil() as i64,
            dims,
            bdims,
            tiles,
            coarse: vec![EMPTY; n_bricks],
            columns: ColumnTops::build([0; 3], BRICK, |_| 0),
            bricks: Vec::new(),
            offsets: Vec::new(),
            points: Vec::new(),
            quantum,
        };

        // Points sorted by (brick, voxel in brick).
        let mut keyed: Vec<(u64, u32)> = points
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                let v = grid.voxel_of(&(p.coords - origin));
                (grid.key(v), i as u32)
            })
            .collect();
        keyed.par_sort_unstable();

        // Bricks that can receive dilated bits: every brick with points and its 26 neighbours.
        let mut candidates: Vec<u64> = Vec::new();
        let mut last = u64::MAX;
        for &(k, _) in &keyed {
            let b = k >> 9;
            if b != last {
                last = b;
                let c = grid.brick_coords(b as usize);
                for dz in -1..=1 {
                    for dy in -1..=1 {
                        for dx in -1..=1 {
                            if let Some(l) = grid.brick_linear([c[0] + dx, c[1] + dy, c[2] + dz]) {
                                candidates.push(l as u64);
                            }
                        }
                    }
                }
            }
        }
        candidates.par_sort_unstable();
        candidates.dedup();
        for (slot, &l) in candidates.iter().enumerate() {
            grid.coarse[l as usize] = slot as u32;
        }
        let bits: Vec<[AtomicU64; 8]> = (0..candidates.len()).map(|_| Default::default()).collect();
        keyed.par_chunks(4096).for_each(|chunk| {
            for &(_, i) in chunk {
                grid.dilate(&(points[i as usize].coords - origin), tau, &bits);
            }
        });

        // Keep the bricks that got a bit, with their points and offset tables.
        let mut remap = vec![EMPTY; candidates.len()];
        for (slot, b) in bits.iter().enumerate() {
            let words: [u64; 8] = std::array::from_fn(|w| b[w].load(Ordering::Relaxed));
            if words.iter().any(|&w| w != 0) {
                remap[slot] = grid.bricks.len() as u32;
                grid.bricks.push(Brick { bits: words, filled: [0; 8], first_point: 0, first_offset: 0 });
            }
        }
        for &l in &candidates {
            let c = &mut grid.coarse[l as usize];
            *c = remap[*c as usize];
        }
        if grid.bricks.len() > MAX_SLOTS {
            return Err(TrackingError::Input(format!(
                "{} non-empty {brick_side:.2} m bricks (at most {MAX_SLOTS}): use a larger voxel or a smaller map",
                grid.bricks.len()
            )));
        }
        let occupied = |raster: usize| grid.brick_linear(grid.raster_coords(raster)).is_some_and(|l| grid.coarse[l] != EMPTY);
        let clearance = super::clearance::chessboard_distances(bdims, occupied);
        let top = |raster: usize| {
            let slot = grid.brick_linear(grid.raster_coords(raster)).map_or(EMPTY, |l| grid.coarse[l]);
            let bits = grid.bricks.get(slot as usize).map_or([0; 8], |b| b.bits);
            bits.iter().rposition(|&w| w != 0).map_or(0, |z| z as i64 + 1)
        };
        grid.columns = ColumnTops::build(bdims, BRICK, top);
        grid.points.reserve_exact(keyed.len());
        let mut start = 0;
        while start < keyed.len() {
            let b = keyed[start].0 >> 9;
            let end = start + keyed[start..].partition_point(|&(k, _)| k >> 9 == b);
            if end - start > u16::MAX as usize {
                return Err(TrackingError::Input(format!(
                    "{} map points in one {brick_side:.2} m brick (at most 65535): thin the map first (e.g. a 0.05 m voxel filter)",
                    end - start
                )));
            }
            let corner = grid.brick_corner(b as usize);
            let slot = grid.coarse[b as usize] as usize;
            let brick = &mut grid.bricks[slot];
            brick.first_point = start as u32;
            brick.first_offset = grid.offsets.len() as u32;
            let mut previous = u64::MAX;
            for (n, &(k, i)) in keyed[start..end].iter().enumerate() {
                let local = k & 511;
                if local != previous {
                    previous = local;
                    brick.filled[(local / 64) as usize] |= 1 << (local % 64);
                    grid.offsets.push(n as u16);
                }
                let rel = points[i as usize].coords - origin - corner;
                grid.points.push(std::array::from_fn(|a| (rel[a] / quantum).round().clamp(0.0, 65535.0) as u16));
            }
            grid.offsets.push((end - start) as u16);
            start = end;
        }
        for l in 0..grid.coarse.len() {
            let b = grid.brick_coords(l);
            let c = grid.contains_brick(b).then(|| clearance[((b[2] * bdims[1] + b[1]) * bdims[0] + b[0]) as usize]).unwrap_or(0);
            grid.coarse[l] = match grid.coarse[l] {
                EMPTY => u32::from(c),
                slot => {
                    let slices = grid.bricks[slot as usize].bits.iter().enumerate().fold(0u32, |m, (z, &w)| m | u32::from(w != 0) << z);
                    slices << 24 | slot
                }
            };
        }
        Ok(grid)
    }

    /// Sets the bits of the voxels whose box lies within τ of `p` (grid coordinates).
    fn dilate(&self, p: &Vector3<f64>, tau: f64, bits: &[[AtomicU64; 8]]) {
        let v = self.voxel_of(p);
        let r = self.reach;
        for dz in -r..=r {
            for dy in -r..=r {
                for dx in -r..=r {
                    let c = [v[0] + dx, v[1] + dy, v[2] + dz];
                    if !self.contains(c) {
                        continue;
                    }
                    let mut d2 = 0.0;
                    for a in 0..3 {
                        let lo = c[a] as f64 * self.voxel;
                        let gap = (lo - p[a]).max(p[a] - lo - self.voxel).max(0.0);
                        d2 += gap * gap;
                    }
                    if d2 <= tau * tau {
                        let b = self.brick_linear([c[0] / BRICK, c[1] / BRICK, c[2] / BRICK]).map(|l| self.coarse[l]);
                        if let Some(slot) = b.filter(|&s| s != EMPTY) {
                            let local = Self::local(c);
                            bits[slot as usize][local / 64].fetch_or(1 << (local % 64), Ordering::Relaxed);
                        }
                    }
                }
            }
        }
    }

    /// The fine voxel containing grid point `p`, clamped into the grid.
    #[inline]
    pub fn voxel_of(&self, p: &Vector3<f64>) -> [i64; 3] {
        std::array::from_fn(|a| floor_index(p[a] / self.voxel).clamp(0, self.dims[a] - 1))
    }

    #[inline]
    pub fn contains(&self, v: [i64; 3]) -> bool {
        (0..3).all(|a| v[a] >= 0 && v[a] < self.dims[a])
    }

    #[inline]
    fn local(v: [i64; 3]) -> usize {
        (((v[2] % BRICK) * BRICK + v[1] % BRICK) * BRICK + v[0] % BRICK) as usize
    }

    #[inline]
    fn key(&self, v: [i64; 3]) -> u64 {
        let b = self.brick_linear([v[0] / BRICK, v[1] / BRICK, v[2] / BRICK]).unwrap_or(0) as u64;
        (b << 9) | Self::local(v) as u64
    }

    #[inline]
    fn contains_brick(&self, b: [i64; 3]) -> bool {
        (0..3).all(|a| b[a] >= 0 && b[a] < self.bdims[a])
    }

    /// Where brick `b` sits in the tiled index (see the module docs).
    #[inline]
    fn brick_linear(&self, b: [i64; 3]) -> Option<usize> {
        let tiles = self.tiles;
        let tile = (b[2] * tiles[1] + b[1] / TILE) * tiles[0] + b[0] / TILE;
        self.contains_brick(b).then(|| (tile * TILE * TILE + (b[1] % TILE) * TILE + b[0] % TILE) as usize)
    }

    /// The brick at tiled index `l` (past the bounds for the tiles' padding).
    fn brick_coords(&self, l: usize) -> [i64; 3] {
        let l = l as i64;
        let tiles = self.tiles;
        let (tile, within) = (l / (TILE * TILE), l % (TILE * TILE));
        [tile % tiles[0] * TILE + within % TILE, tile / tiles[0] % tiles[1] * TILE + within / TILE, tile / (tiles[0] * tiles[1])]
    }

    /// The brick at raster index `l` (x fastest over the bounds).
    fn raster_coords(&self, l: usize) -> [i64; 3] {
        let l = l as i64;
        let d = self.bdims;
        [l % d[0], (l / d[0]) % d[1], l / (d[0] * d[1])]
    }

    fn brick_corner(&self, l: usize) -> Vector3<f64> {
        let c = self.brick_coords(l);
        Vector3::new(c[0] as f64, c[1] as f64, c[2] as f64) * (BRICK as f64 * self.voxel)
    }

    /// The index entry of brick `b` (inside the grid; outside it reads as empty with clearance 0).
    /// Packed: the top 8 bits are the slice mask, never 0 for a non-empty brick; with a mask the
    /// low 24 bits are the slot, without one the low 8 bits are the clearance.
    #[inline]
    pub fn entry(&self, b: [i64; 3]) -> Entry<'_> {
        let Some(l) = self.brick_linear(b) else { return Entry::Empty(0) };
        let e = self.coarse[l];
        match (e >> 24) as u8 {
            0 => Entry::Empty(e as u8),
            slices => Entry::Full(&self.bricks[(e & 0xFF_FFFF) as usize], slices),
        }
    }

    /// The brick at brick coordinates `b`, if it is non-empty.
    #[inline]
    pub fn brick(&self, b: [i64; 3]) -> Option<&Brick> {
        match self.entry(b) {
            Entry::Full(brick, _) => Some(brick),
            Entry::Empty(_) => None,
        }
    }

    /// Asks the cache for what a walk through `brick` reads after its bits: the filled-voxel masks,
    /// the offset table and the first points. In a random order of rays each of them is a miss, and
    /// each depends on the one before (bits → offsets → points); asked for together, they arrive
    /// together. A hint only: it changes no result.
    #[inline]
    pub fn prefetch(&self, brick: &Brick) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
            let lines = [
                brick.filled.as_ptr().cast::<i8>(),
                self.offsets.as_ptr().wrapping_add(brick.first_offset as usize).cast::<i8>(),
                self.points.as_ptr().wrapping_add(brick.first_point as usize).cast::<i8>(),
            ];
            for line in lines {
                // SAFETY: a prefetch is a hint; it never faults, whatever the address.
                unsafe { _mm_prefetch::<_MM_HINT_T0>(line) };
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = brick;
    }

    /// Whether fine voxel `v` (inside the grid, in `brick`) is set.
    #[inline]
    pub fn is_set(brick: &Brick, v: [i64; 3]) -> bool {
        let l = Self::local(v);
        brick.bits[l / 64] >> (l % 64) & 1 == 1
    }

    /// Calls `f` with every map point (grid coordinates) stored in the voxels `lo..=hi` (per axis,
    /// clipped to the grid). The box is cut along brick faces and each piece is read from its
    /// brick's `filled` mask, a word per z-slice, so empty voxels cost one AND per slice rather than
    /// a lookup each; `hint` is a brick the caller already holds, which saves the index lookup for
    /// the piece it covers (usually the whole box).
    #[inline]
    pub fn for_points_in_box(&self, lo: [i64; 3], hi: [i64; 3], hint: ([i64; 3], &Brick), mut f: impl FnMut(Vector3<f64>)) {
        let lo: [i64; 3] = std::array::from_fn(|a| lo[a].max(0));
        let hi: [i64; 3] = std::array::from_fn(|a| hi[a].min(self.dims[a] - 1));
        if (0..3).any(|a| lo[a] > hi[a]) {
            return;
        }
        let side = BRICK as f64 * self.voxel;
        for bz in lo[2] / BRICK..=hi[2] / BRICK {
            for by in lo[1] / BRICK..=hi[1] / BRICK {
                for bx in lo[0] / BRICK..=hi[0] / BRICK {
                    let b = [bx, by, bz];
                    let Some(brick) = (if b == hint.0 { Some(hint.1) } else { self.brick(b) }) else { continue };
                    // The piece in brick-local voxel coordinates.
                    let l: [i64; 3] = std::array::from_fn(|a| lo[a].max(b[a] * BRICK) - b[a] * BRICK);
                    let h: [i64; 3] = std::array::from_fn(|a| hi[a].min(b[a] * BRICK + BRICK - 1) - b[a] * BRICK);
                    let row = ((1u64 << (h[0] - l[0] + 1)) - 1) << l[0];
                    let slice = (l[1]..=h[1]).fold(0u64, |m, y| m | row << (BRICK * y));
                    let corner = Vector3::new(bx as f64, by as f64, bz as f64) * side;
                    let first = brick.first_point as usize;
                    // A voxel's rank among the filled ones: the popcount of the words before its own.
                    let mut before: usize = brick.filled[..l[2] as usize].iter().map(|w| w.count_ones() as usize).sum();
                    for z in l[2]..=h[2] {
                        let word = brick.filled[z as usize];
                        let mut m = word & slice;
                        while m != 0 {
                            let bit = m.trailing_zeros();
                            m &= m - 1;
                            let rank = before + (word & ((1u64 << bit) - 1)).count_ones() as usize;
                            let at = brick.first_offset as usize + rank;
                            let (a, b) = (self.offsets[at] as usize, self.offsets[at + 1] as usize);
                            for q in &self.points[first + a..first + b] {
                                f(corner + Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) * self.quantum);
                            }
                        }
                        before += word.count_ones() as usize;
                    }
                }
            }
        }
    }

    /// Every stored point, site frame (as quantised), in storage order.
    pub fn site_points(&self) -> Vec<Point3<f64>> {
        let mut out = Vec::with_capacity(self.points.len());
        for l in 0..self.coarse.len() {
            let Some(brick) = self.brick(self.brick_coords(l)) else { continue };
            let filled: usize = brick.filled.iter().map(|w| w.count_ones() as usize).sum();
            if filled == 0 {
                continue;
            }
            let n = self.offsets[brick.first_offset as usize + filled] as usize;
            let corner = self.brick_corner(l) + self.origin;
            for q in &self.points[brick.first_point as usize..brick.first_point as usize + n] {
                out.push(Point3::from(corner + Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64) * self.quantum));
            }
        }
        out
    }

    /// Number of stored points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Bytes held: see the module docs.
    pub fn memory_bytes(&self) -> usize {
        let index = self.coarse.len() * 4 + self.columns.memory_bytes();
        index + self.bricks.len() * std::mem::size_of::<Brick>() + self.offsets.len() * 2 + self.points.len() * 6
    }
}
