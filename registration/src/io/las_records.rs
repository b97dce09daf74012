//! Decoding raw LAS point records (the on-disk layout, also what the LAZ decoder produces) in bulk.
//!
//! This is the hot loop of an upload scan: fixed offsets per point format, little-endian loads from
//! a slice, no per-point allocation or dispatch. `las`'s per-point `Point` path builds a full struct
//! per record and is several times slower.

use nalgebra::Point3;

use crate::cloud::PointCloud;

/// Where the fields we read sit inside one record of a point format.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Layout {
    pub record_len: usize,
    pub gps: Option<usize>,
    pub rgb: Option<usize>,
}

impl Layout {
    pub(crate) fn new(format_id: u8, record_len: u16) -> Layout {
        let (gps, rgb) = match format_id {
            0 => (None, None),
            1 | 4 => (Some(20), None),
            2 => (None, Some(20)),
            3 | 5 => (Some(20), Some(28)),
            6 | 9 => (Some(22), None),
            _ => (Some(22), Some(30)), // 7, 8, 10
        };
        Layout { record_len: usize::from(record_len), gps, rgb }
    }
}

#[inline(always)]
fn i32_at(r: &[u8], at: usize) -> i32 {
    i32::from_le_bytes([r[at], r[at + 1], r[at + 2], r[at + 3]])
}
#[inline(always)]
fn u16_at(r: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([r[at], r[at + 1]])
}

/// Appends every record of `bytes` (a whole number of records) to `out`, whose attribute vectors
/// must already be `Some` for the attributes wanted (intensity, gps_time, colours).
pub(crate) fn decode(bytes: &[u8], layout: &Layout, scale: &[f64; 3], offset: &[f64; 3], out: &mut PointCloud) {
    let rl = layout.record_len;
    let n = bytes.len() / rl;
    out.points.reserve(n);
    for r in bytes.chunks_exact(rl) {
        out.points.push(Point3::new(
            f64::from(i32_at(r, 0)) * scale[0] + offset[0],
            f64::from(i32_at(r, 4)) * scale[1] + offset[1],
            f64::from(i32_at(r, 8)) * scale[2] + offset[2],
        ));
    }
    if let Some(v) = out.intensity.as_mut() {
        v.extend(bytes.chunks_exact(rl).map(|r| u16_at(r, 12)));
    }
    if let (Some(v), Some(at)) = (out.gps_time.as_mut(), layout.gps) {
        v.extend(bytes.chunks_exact(rl).map(|r| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&r[at..at + 8]);
            f64::from_le_bytes(a)
        }));
    }
    if let (Some(v), Some(at)) = (out.colors.as_mut(), layout.rgb) {
        v.extend(bytes.chunks_exact(rl).map(|r| [u16_at(r, at), u16_at(r, at + 2), u16_at(r, at + 4)]));
    }
}

/// Widens `lo`/`hi` to the raw integer coordinates of every record in `bytes`.
pub(crate) fn raw_min_max(bytes: &[u8], record_len: usize, lo: &mut [i32; 3], hi: &mut [i32; 3]) {
    let (mut l, mut h) = (*lo, *hi);
    for r in bytes.chunks_exact(record_len) {
        let x = i32_at(r, 0);
        let y = i32_at(r, 4);
        let z = i32_at(r, 8);
        l[0] = l[0].min(x);
        h[0] = h[0].max(x);
        l[1] = l[1].min(y);
        h[1] = h[1].max(y);
        l[2] = l[2].min(z);
        h[2] = h[2].max(z);
    }
    *lo = l;
    *hi = h;
}

/// Encodes one point as a LAS 1.4 format 6 (30 bytes) or 7 (36 bytes) record: coordinates
/// quantised with `scale`/`offset` (caller guarantees they fit i32), return 1 of 1.
#[allow(clippy::too_many_arguments)]
pub(crate) fn encode_6_7(
    out: &mut Vec<u8>,
    p: &Point3<f64>,
    scale: &[f64; 3],
    offset: &[f64; 3],
    intensity: u16,
    gps: f64,
    rgb: Option<[u16; 3]>,
) {
    for i in 0..3 {
        let q = ((p[i] - offset[i]) / scale[i]).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        out.extend_from_slice(&q.to_le_bytes());
    }
    out.extend_from_slice(&intensity.to_le_bytes());
    out.push(0x11); // return number 1, number of returns 1
    out.push(0); // flags
    out.push(0); // classification: never classified
    out.push(0); // user data
    out.extend_from_slice(&0i16.to_le_bytes()); // scan angle
    out.extend_from_slice(&0u16.to_le_bytes()); // point source id
    out.extend_from_slice(&gps.to_le_bytes());
    if let Some(c) = rgb {
        for v in c {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}
