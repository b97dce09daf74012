//! A hasher for packed voxel-cell keys.
//!
//! The standard library's SipHash guards maps against keys an attacker picks; cell keys are
//! computed from coordinates, and at tens of millions of lookups per ICP iteration SipHash costs
//! more than the memory access it precedes. This is the splitmix64 finaliser: one multiply-xorshift
//! chain that spreads every key bit into both the low bits (hashbrown's bucket) and the high bits
//! (its control byte). Keys are `u64`s packed from three cell indices ([`pack`]).

use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::error::{RegistrationError, Result};

/// Hasher of `u64` cell keys (see the module docs).
#[derive(Debug, Default, Clone, Copy)]
pub struct CellHasher(u64);

impl Hasher for CellHasher {
    fn write(&mut self, bytes: &[u8]) {
        // Only reached by key types other than `u64`; fold the bytes in, then mix once in `finish`.
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.0 = self.0.rotate_left(23) ^ u64::from_le_bytes(word);
        }
    }

    #[inline]
    fn write_u64(&mut self, key: u64) {
        self.0 ^= key;
    }

    #[inline]
    fn finish(&self) -> u64 {
        let mut x = self.0;
        x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        x ^ (x >> 31)
    }
}

/// `HashMap<u64, V, CellHashBuilder>` hashes with [`CellHasher`].
pub type CellHashBuilder = BuildHasherDefault<CellHasher>;

/// Bits per axis of a packed key: 2²¹ cells per axis.
pub const AXIS_BITS: u32 = 21;

/// Largest cell index per axis.
pub const AXIS_MAX: i64 = (1 << AXIS_BITS) - 1;

/// `v.floor() as i64`, for every input (NaN → 0, saturating beyond the `i64` range), by truncation
/// and a compare: a baseline x86-64 build has no rounding instruction and calls libm's `floor` out
/// of line, and the grids take several per query.
#[inline]
pub fn floor_index(v: f64) -> i64 {
    let i = v as i64;
    i.saturating_sub(i64::from(i as f64 > v))
}

/// Packs three non-negative cell indices, each at most [`AXIS_MAX`], into one key.
#[inline]
pub fn pack(i: i64, j: i64, k: i64) -> u64 {
    ((i as u64) << (2 * AXIS_BITS)) | ((j as u64) << AXIS_BITS) | k as u64
}

/// The three cell indices of a key made by [`pack`].
#[inline]
pub fn unpack(key: u64) -> (i64, i64, i64) {
    let m = AXIS_MAX as u64;
    ((key >> (2 * AXIS_BITS) & m) as i64, (key >> AXIS_BITS & m) as i64, (key & m) as i64)
}

/// The bounds (min, max corner) of `points` for a grid of cells of edge `cell` packed into keys, or
/// `None` for no points. `what` names the grid in errors ("plane-map cell", "grid cell"); `margin`
/// cells per axis are kept free of the key range for neighbours of edge cells.
///
/// Errors on a cell that is not a positive finite number, one so small that the cloud spans more
/// than 2²¹ − `margin` cells along an axis, and on clouds of 2³² points or more (point indices are
/// stored in `u32`).
pub fn grid_bounds(points: &[Point3<f64>], cell: f64, margin: i64, what: &str) -> Result<Option<(Vector3<f64>, Vector3<f64>)>> {
    if !(cell.is_finite() && cell > 0.0) {
        return Err(RegistrationError::InvalidParameter(format!("{what} must be a positive number, got {cell}")));
    }
    if u32::try_from(points.len()).is_err() {
        return Err(RegistrationError::InvalidInput(format!("{} points are more than one grid takes (2^32)", points.len())));
    }
    let Some(first) = points.first() else { return Ok(None) };
    let (min, max) = points
        .par_iter()
        .fold(|| (first.coords, first.coords), |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)))
        .reduce(|| (first.coords, first.coords), |a, b| (a.0.inf(&b.0), a.1.sup(&b.1)));
    let span = ((max - min) / cell).max();
    if !(span.is_finite() && span < (AXIS_MAX - margin) as f64) {
        return Err(RegistrationError::InvalidParameter(format!("{what} {cell} m is too small for a cloud {:.1} m across", (max - min).max())));
    }
    Ok(Some((min, max)))
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    #[test]
    fn floor_index_is_floor_for_every_kind_of_input() {
        let values = [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.999_999_999, -2.000_000_001, 1e-300, -1e-300, 4.5e15, -4.5e15, 9.3e18, -9.3e18];
        let special = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN, f64::MIN_POSITIVE];
        for v in values.into_iter().chain(special) {
            assert_eq!(floor_index(v), v.floor() as i64, "{v}");
        }
    }

    #[test]
    fn packed_keys_are_distinct_and_hash_apart() {
        let mut map: HashMap<u64, (i64, i64, i64), CellHashBuilder> = HashMap::default();
        for i in [0, 1, 2, AXIS_MAX] {
            for j in [0, 1, 2, AXIS_MAX] {
                for k in [0, 1, 2, AXIS_MAX] {
                    assert!(map.insert(pack(i, j, k), (i, j, k)).is_none());
                }
            }
        }
        assert_eq!(map.len(), 64);
        assert_eq!(map[&pack(AXIS_MAX, 0, 1)], (AXIS_MAX, 0, 1));
        assert!(map.iter().all(|(k, v)| unpack(*k) == *v));
        let h = |k: u64| {
            let mut s = CellHasher::default();
            s.write_u64(k);
            s.finish()
        };
        // Neighbouring cells land far apart in both the low and the high bits.
        assert_ne!(h(pack(0, 0, 1)) & 0xff, h(pack(0, 0, 2)) & 0xff);
        assert_ne!(h(pack(0, 0, 1)) >> 57, h(pack(0, 1, 1)) >> 57);
    }
}
