//! Clouds the search structures' tests share: surfaces as scans see them, plus clutter, from a
//! fixed-seed generator so a failure reproduces.

use nalgebra::Point3;

/// Uniform numbers in [0, 1) from `seed` (a 64-bit LCG: enough for test clouds).
pub fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` points on a floor (4 × 3 m, 1 cm thick), a wall (3 × 2 m, 2 cm thick) and in a 0.5 m blob:
/// horizontal, vertical and volumetric neighbourhoods.
pub fn floor_wall_blob(n: usize, seed: u64) -> Vec<Point3<f64>> {
    let mut rnd = uniform(seed);
    (0..n)
        .map(|i| match i % 3 {
            0 => Point3::new(rnd() * 4.0, rnd() * 3.0, 0.01 * rnd()),
            1 => Point3::new(0.02 * rnd(), rnd() * 3.0, rnd() * 2.0),
            _ => Point3::new(1.0 + 0.5 * rnd(), 1.0 + 0.5 * rnd(), 1.0 + 0.5 * rnd()),
        })
        .collect()
}
