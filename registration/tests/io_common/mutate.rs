//! Mutations of valid point-cloud files for fuzzing the readers, shared by the proptest
//! (`tests/io_fuzz.rs`) and the long-running `examples/fuzz_readers.rs` (included by path).
//!
//! Generic byte mutations (flip, overwrite, insert, delete, duplicate, truncate) plus
//! format-aware ones that go straight for the fields readers trust: LAS header counts, offsets,
//! record length, scales (0, NaN, ±inf, huge), VLR bytes; and the counts in PLY/PCD text headers.
#![allow(dead_code)]

/// A tiny deterministic generator (xorshift64*), so every case is reproducible from its seed.
pub struct Rng(pub u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 { 0 } else { (self.next() % n as u64) as usize }
    }
}

/// Values that break parsers: zero, one, boundaries, and random.
fn interesting_u64(r: &mut Rng) -> u64 {
    match r.below(8) {
        0 => 0,
        1 => 1,
        2 => u64::MAX,
        3 => u32::MAX as u64,
        4 => 1 << 31,
        5 => r.next() % 1000,
        6 => r.next() % 1_000_000_000,
        _ => r.next(),
    }
}

fn put_le(b: &mut [u8], at: usize, v: u64, width: usize) {
    if at + width <= b.len() {
        b[at..at + width].copy_from_slice(&v.to_le_bytes()[..width]);
    }
}

/// One mutation of a LAS header field (the ones our reader must not trust).
fn las_field(b: &mut [u8], r: &mut Rng) {
    // (offset, width) of: header size, offset to points, #VLRs, point format, record length,
    // legacy count, start of EVLRs, #EVLRs, 64-bit count
    const FIELDS: [(usize, usize); 9] = [(94, 2), (96, 4), (100, 4), (104, 1), (105, 2), (107, 4), (235, 8), (243, 4), (247, 8)];
    match r.below(3) {
        0 => {
            let (at, w) = FIELDS[r.below(FIELDS.len())];
            let v = interesting_u64(r);
            put_le(b, at, v, w);
        }
        1 => {
            // scale (131..155) or offset (155..179)
            let at = 131 + 8 * r.below(6);
            let v = [0.0, f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -0.001, 1e-300, f64::MIN_POSITIVE][r.below(8)];
            put_le(b, at, v.to_bits(), 8);
        }
        _ => {
            // somewhere in the VLRs (LASzip VLR, CRS records)
            let end = b.len().min(2000);
            if end > 227 {
                let at = 227 + r.below(end - 227);
                b[at] = r.next() as u8;
            }
        }
    }
}

/// Replaces the number after one of `keys` in a text header.
fn text_count(b: &mut Vec<u8>, r: &mut Rng, keys: &[&[u8]]) {
    let key = keys[r.below(keys.len())];
    let head = &b[..b.len().min(4096)];
    if let Some(at) = head.windows(key.len()).position(|w| w == key) {
        let start = at + key.len();
        let end = start + b[start..].iter().take_while(|c| c.is_ascii_digit()).count();
        let v = match r.below(4) {
            0 => "0".to_string(),
            1 => "18446744073709551615".to_string(),
            2 => (r.next() % 100_000).to_string(),
            _ => "-1".to_string(),
        };
        b.splice(start..end, v.into_bytes());
    }
}

/// Applies 1–4 random mutations to `b`.
pub fn mutate(b: &mut Vec<u8>, r: &mut Rng) {
    for _ in 0..1 + r.below(4) {
        let len = b.len();
        match r.below(10) {
            0 if len > 0 => {
                let at = r.below(len);
                b[at] ^= 1 << r.below(8);
            }
            1 if len > 0 => {
                let at = r.below(len);
                b[at] = r.next() as u8;
            }
            2 => {
                b.truncate(r.below(len + 1));
            }
            3 => {
                let at = r.below(len + 1);
                let n = 1 + r.below(16);
                let bytes: Vec<u8> = (0..n).map(|_| r.next() as u8).collect();
                b.splice(at..at, bytes);
            }
            4 if len > 0 => {
                let at = r.below(len);
                let n = (1 + r.below(64)).min(len - at);
                b.drain(at..at + n);
            }
            5 if len > 0 => {
                let at = r.below(len);
                let n = (1 + r.below(256)).min(len - at);
                let copy = b[at..at + n].to_vec();
                let to = r.below(len + 1);
                b.splice(to..to, copy);
            }
            6 | 7 if b.starts_with(b"LASF") => las_field(b, r),
            6 | 7 if b.starts_with(b"ply") => text_count(b, r, &[b"element vertex ", b"element face "]),
            6 | 7 if b.windows(6).any(|w| w == b"FIELDS") => text_count(b, r, &[b"POINTS ", b"WIDTH ", b"HEIGHT ", b"COUNT "]),
            8 if len > 0 => {
                // a burst of damage in the first 4 KiB, where headers live
                let at = r.below(len.min(4096));
                let n = (1 + r.below(32)).min(len - at);
                for byte in &mut b[at..at + n] {
                    *byte = r.next() as u8;
                }
            }
            _ if len > 8 => {
                // cut near the end (a typical truncated upload)
                let keep = len - 1 - r.below(len.min(4096));
                b.truncate(keep);
            }
            _ => {}
        }
    }
}
