//! Column tops: how high the map reaches over each patch of the site, for skipping the air above it.
//!
//! A CCTV ray descends at a shallow angle (8–30°) and spends most of its march just above the
//! surface, where the brick clearance of [`super::clearance`] is 1 or 2: the walk then visits every
//! brick, several per brick of descent, and each visit reads the large per-brick index. Above the
//! surface, though, whole columns are empty: a max-mipmap of the highest set voxel per brick column
//! (the heightfield acceleration of Tevs et al. 2008, "Maximum mipmaps for fast, accurate, and
//! scalable dynamic height field rendering") says, for the `2^l × 2^l` block of brick columns
//! around the ray, up to which height everything is empty, so the walk jumps to where the ray leaves
//! that block or comes down to its top. The tops are kept in fine voxels, not bricks: over flat
//! ground the set voxels fill only the lowest few slices of a brick, and a top rounded up to the
//! brick would stop a grazing ray several metres early, in bricks the walk would then have to read.
//! It is conservative for any map (overhangs and walls only make a column's top higher) and small,
//! and read before the brick index, so the air costs no index reads: 2 bytes per brick column at
//! level 0, 2.7 with the whole pyramid.

/// A top too high for 16 bits: such a block is never taken as empty.
const UNKNOWN: u16 = u16::MAX;
/// Most levels kept: a block of 2^12 columns (3.3 km at 0.8 m bricks) is past any site.
const MAX_LEVELS: usize = 13;

/// The max-mipmap of the column tops.
pub(crate) struct ColumnTops {
    /// Per level, per block of `2^level × 2^level` brick columns (x fastest): one more than the
    /// highest set fine voxel's z in the block, 0 when the block is empty, [`UNKNOWN`] when too high
    /// to say.
    levels: Vec<Vec<u16>>,
    /// Blocks per axis at each level.
    dims: Vec<[usize; 2]>,
}

impl ColumnTops {
    /// Builds the tops over a dense `bdims` brick grid (x fastest) of `brick`³ fine voxels, where
    /// `top(i)` is one more than the highest set voxel's local z in linear brick `i` (0 when the
    /// brick is empty).
    pub fn build(bdims: [i64; 3], brick: i64, top: impl Fn(usize) -> i64) -> ColumnTops {
        let [nx, ny, nz] = bdims.map(|v| v as usize);
        let mut base = vec![0u16; nx * ny];
        for z in 0..nz {
            for column in 0..nx * ny {
                let local = top(z * nx * ny + column);
                if local > 0 {
                    base[column] = u16::try_from(z as i64 * brick + local).ok().filter(|&t| t < UNKNOWN).unwrap_or(UNKNOWN);
                }
            }
        }
        let mut levels = vec![base];
        let mut dims = vec![[nx, ny]];
        while levels.len() < MAX_LEVELS && dims[dims.len() - 1].iter().any(|&v| v > 1) {
            let [px, py] = dims[dims.len() - 1];
            let (qx, qy) = (px.div_ceil(2), py.div_ceil(2));
            let prev = &levels[levels.len() - 1];
            let mut next = vec![0u16; qx * qy];
            for y in 0..py {
                for x in 0..px {
                    let up = &mut next[(y / 2) * qx + x / 2];
                    *up = (*up).max(prev[y * px + x]);
                }
            }
            levels.push(next);
            dims.push([qx, qy]);
        }
        ColumnTops { levels, dims }
    }

    /// The largest block of columns around brick column (`x`, `y`) that is empty from fine voxel
    /// height `z` up: its level, or `None` when the column itself reaches `z` or higher.
    #[inline]
    pub fn empty_above(&self, x: i64, y: i64, z: i64) -> Option<u32> {
        let (x, y) = (x as usize, y as usize);
        let mut found = None;
        for (level, (tops, &[nx, _])) in self.levels.iter().zip(&self.dims).enumerate() {
            let top = tops[(y >> level) * nx + (x >> level)];
            if top == UNKNOWN || i64::from(top) > z {
                break;
            }
            found = Some(level as u32);
        }
        found
    }

    /// One more than the highest set fine voxel's z in the `level` block holding column (`x`, `y`).
    #[inline]
    pub fn top(&self, level: u32, x: i64, y: i64) -> i64 {
        let l = level as usize;
        i64::from(self.levels[l][((y as usize) >> l) * self.dims[l][0] + ((x as usize) >> l)])
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.levels.iter().map(|l| l.len() * 2).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_empty_above_their_highest_voxel() {
        let bdims = [6i64, 5, 4];
        // Set voxels: (brick, one more than the highest local z set in it).
        let full = [([1i64, 1, 0], 3i64), ([4, 3, 2], 8), ([5, 0, 1], 1), ([4, 3, 1], 5)];
        let index = |c: [i64; 3]| ((c[2] * bdims[1] + c[1]) * bdims[0] + c[0]) as usize;
        let tops = ColumnTops::build(bdims, 8, |i| full.iter().find(|(c, _)| index(*c) == i).map_or(0, |&(_, t)| t));
        for y in 0..bdims[1] {
            for x in 0..bdims[0] {
                for z in 0..bdims[2] * 8 {
                    let reaches = |c: &[i64; 3], t: i64| c[2] * 8 + t > z;
                    match tops.empty_above(x, y, z) {
                        None => assert!(full.iter().any(|(c, t)| c[0] == x && c[1] == y && reaches(c, *t)), "{x},{y},{z}"),
                        Some(level) => {
                            let top = tops.top(level, x, y);
                            assert!(top <= z);
                            let side = 1i64 << level;
                            let (x0, y0) = (x / side * side, y / side * side);
                            for (c, t) in &full {
                                if c[0] >= x0 && c[0] < x0 + side && c[1] >= y0 && c[1] < y0 + side {
                                    assert!(c[2] * 8 + t <= top, "{c:?} in the block of {x},{y} at level {level}");
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}
