//! Deterministic random streams.
//!
//! Every random decision draws from a stream named by (seed, purpose, index), so work split into
//! chunks across threads gives the same bytes whatever the thread count or scheduling, and adding a
//! camera does not change the TLS cloud.

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A stream for `purpose` (a small constant per use) and `index` (chunk, camera, worker …).
pub fn stream(seed: u64, purpose: u64, index: u64) -> StdRng {
    // SplitMix64 finaliser over the three words: well-separated seeds for neighbouring indices.
    let mut z = seed ^ purpose.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    StdRng::seed_from_u64(z)
}

/// A standard normal deviate (Box–Muller; one of the pair is dropped for simplicity).
pub fn normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Uniform in `[lo, hi)`.
pub fn uniform(rng: &mut StdRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

/// A Poisson deviate with mean `lambda` (Knuth's method; small means only).
pub fn poisson(rng: &mut StdRng, lambda: f64) -> u32 {
    let l = (-lambda).exp();
    let mut k = 0;
    let mut p = 1.0;
    loop {
        p *= rng.random::<f64>();
        if p <= l || k > 1000 {
            return k;
        }
        k += 1;
    }
}

/// A cheap hash of a position to [0, 1), for stable surface texture.
pub fn hash01(x: f64, y: f64, z: f64) -> f64 {
    let q = |v: f64| (v * 7.0).floor() as i64 as u64;
    let mut h = q(x).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ q(y).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ q(z).wrapping_mul(0x1656_67B1_9E37_79F9);
    h = (h ^ (h >> 29)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 11) as f64 / (1u64 << 53) as f64
}
