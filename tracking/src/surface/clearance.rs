//! Empty-space clearance of the bricks: how far the walk may jump through empty space at once.
//!
//! A ray from a CCTV mast crosses tens of metres of air before it reaches the ground, and the
//! brick walk would visit every 0.8 m brick of it (~80 per ray on the synthetic site, most of the
//! march's time). Each brick instead stores its chessboard distance, in bricks, to the nearest
//! non-empty brick (capped at 255): a brick at distance `k` sits at the centre of a
//! `(2k − 1)`-brick cube of empty bricks, and the walk jumps to where the ray leaves that cube
//! (proximity clouds; Cohen & Sheffer 1994). The transform is the classic two-pass raster scan
//! with the 26-neighbour unit-weight mask, which is exact for the chessboard metric.
//!
//! Memory: one byte per brick of the bounds.

/// Chessboard distances over a dense `dims` brick grid (x fastest) where `occupied(i)` says
/// whether linear brick `i` is non-empty.
pub(crate) fn chessboard_distances(dims: [i64; 3], occupied: impl Fn(usize) -> bool) -> Vec<u8> {
    let [nx, ny, nz] = dims;
    let n = (nx * ny * nz) as usize;
    let mut dist: Vec<u8> = (0..n).map(|i| if occupied(i) { 0 } else { u8::MAX }).collect();
    // The half of the 26-neighbourhood that precedes a brick in raster order.
    let mut before: Vec<[i64; 3]> = Vec::with_capacity(13);
    for dz in -1..=1i64 {
        for dy in -1..=1i64 {
            for dx in -1..=1i64 {
                if dz < 0 || (dz == 0 && (dy < 0 || (dy == 0 && dx < 0))) {
                    before.push([dx, dy, dz]);
                }
            }
        }
    }
    let linear = |x: i64, y: i64, z: i64| ((z * ny + y) * nx + x) as usize;
    let mut relax = |x: i64, y: i64, z: i64, sign: i64| {
        let i = linear(x, y, z);
        if dist[i] == 0 {
            return;
        }
        let mut m = dist[i];
        for o in &before {
            let (qx, qy, qz) = (x + sign * o[0], y + sign * o[1], z + sign * o[2]);
            if qx >= 0 && qx < nx && qy >= 0 && qy < ny && qz >= 0 && qz < nz {
                m = m.min(dist[linear(qx, qy, qz)].saturating_add(1));
            }
        }
        dist[i] = m;
    };
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                relax(x, y, z, 1);
            }
        }
    }
    for z in (0..nz).rev() {
        for y in (0..ny).rev() {
            for x in (0..nx).rev() {
                relax(x, y, z, -1);
            }
        }
    }
    dist
}

/// For tests: the occupancy of a raster `dims` brick grid where exactly the bricks `full` are set,
/// and the raster index of a brick.
#[cfg(test)]
pub(crate) fn occupied_in(dims: [i64; 3], full: &[[i64; 3]]) -> (impl Fn(usize) -> bool, impl Fn([i64; 3]) -> usize) {
    let index = move |c: [i64; 3]| ((c[2] * dims[1] + c[1]) * dims[0] + c[0]) as usize;
    let set: Vec<usize> = full.iter().map(|&c| index(c)).collect();
    (move |i| set.contains(&i), index)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_match_brute_force_chessboard() {
        let dims = [9i64, 7, 5];
        let full = [[1i64, 2, 0], [7, 6, 4], [4, 3, 2]];
        let (occupied, index) = occupied_in(dims, &full);
        let dist = chessboard_distances(dims, occupied);
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let want = full.iter().map(|c| (c[0] - x).abs().max((c[1] - y).abs()).max((c[2] - z).abs())).min().unwrap_or(0);
                    assert_eq!(dist[index([x, y, z])] as i64, want, "at {x},{y},{z}");
                }
            }
        }
    }
}
