//! Fusing placed clouds into one map: overlaps thinned per region so the denser, better source wins.
//!
//! Rule: space is cut into cubes of [`REGION_M`]; in each cube the source with the most points
//! there wins and keeps all of its points in that cube, the others' points there are dropped. Ties go
//! to the better sensor (TLS before other before UAV), then to the earlier source. Counting points
//! per cube is density, which is what separates a TLS station (dense on the walls it sees) from the
//! UAV photogrammetry (sparse and noisy on vertical surfaces, complete on the ground and roofs), so
//! each region keeps the one source that samples it best, and no region is sampled twice by two
//! slightly misregistered sources. Nothing is averaged: every kept point is a measured point.

use std::collections::HashMap;

use nalgebra::Point3;

/// Side of the cubes within which one source wins, metres.
pub const REGION_M: f64 = 0.5;

/// One placed cloud, in the site frame (f64).
#[derive(Debug, Clone)]
pub struct Source {
    /// The cloud's id.
    pub cloud_id: String,
    /// `uav`, `tls` or `other`.
    pub kind: String,
    /// Site-frame points.
    pub points: Vec<Point3<f64>>,
    /// 16-bit RGB, when the file has colour.
    pub colors: Option<Vec<[u16; 3]>>,
}

/// The fused map.
#[derive(Debug, Clone, Default)]
pub struct Fused {
    /// Site-frame points.
    pub points: Vec<Point3<f64>>,
    /// 16-bit RGB for every point (grey where a source had none) when any source has colour.
    pub colors: Option<Vec<[u16; 3]>>,
    /// Index of each point's source in the input.
    pub source: Vec<u8>,
    /// Points kept per source.
    pub kept: Vec<usize>,
}

/// The cube holding `p`.
pub fn region_of(p: &Point3<f64>, side: f64) -> [i64; 3] {
    [(p.x / side).floor() as i64, (p.y / side).floor() as i64, (p.z / side).floor() as i64]
}

fn rank(kind: &str) -> u8 {
    match kind {
        "tls" => 2,
        "uav" => 0,
        _ => 1,
    }
}

/// Fuses `sources` (at most 255) by the rule in the module docs.
pub fn fuse(sources: &[Source], side: f64) -> Result<Fused, String> {
    if sources.len() > 255 {
        return Err(format!("a map is built from at most 255 clouds, not {}", sources.len()));
    }
    // Winner per cube: (count, rank, earlier-first as a negated index).
    let mut best: HashMap<[i64; 3], (u32, u8, i64)> = HashMap::new();
    for (i, s) in sources.iter().enumerate() {
        let mut counts: HashMap<[i64; 3], u32> = HashMap::new();
        for p in &s.points {
            *counts.entry(region_of(p, side)).or_insert(0) += 1;
        }
        let me = (0u32, rank(&s.kind), -(i as i64));
        for (key, n) in counts {
            let candidate = (n, me.1, me.2);
            let slot = best.entry(key).or_insert(candidate);
            if candidate > *slot {
                *slot = candidate;
            }
        }
    }
    let any_colour = sources.iter().any(|s| s.colors.is_some());
    let mut out = Fused { colors: any_colour.then(Vec::new), kept: vec![0; sources.len()], ..Fused::default() };
    for (i, s) in sources.iter().enumerate() {
        for (j, p) in s.points.iter().enumerate() {
            if best.get(&region_of(p, side)).is_some_and(|b| b.2 == -(i as i64)) {
                out.points.push(*p);
                out.source.push(i as u8);
                if let Some(c) = out.colors.as_mut() {
                    c.push(s.colors.as_ref().map_or([40000; 3], |cs| cs[j]));
                }
                out.kept[i] += 1;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, step: f64, z: f64) -> Vec<Point3<f64>> {
        (0..n * n).map(|k| Point3::new((k % n) as f64 * step, (k / n) as f64 * step, z)).collect()
    }

    #[test]
    fn the_denser_source_wins_each_region_and_ties_go_to_tls() {
        // UAV: 0.25 m grid over 2×2 m (4 points per 0.5 m cube); TLS: 0.1 m grid over the first
        // 1×1 m (25 per cube). TLS wins its four cubes, UAV keeps the other twelve.
        let uav = Source { cloud_id: "u".into(), kind: "uav".into(), points: grid(8, 0.25, 0.1), colors: None };
        let tls = Source { cloud_id: "t".into(), kind: "tls".into(), points: grid(10, 0.1, 0.2), colors: Some(vec![[1, 2, 3]; 100]) };
        let f = fuse(&[uav.clone(), tls.clone()], 0.5).unwrap();
        assert_eq!(f.kept, vec![64 - 16, 100]);
        assert_eq!(f.points.len(), 148);
        let c = f.colors.as_ref().unwrap();
        assert!(f.source.iter().zip(c).all(|(s, c)| if *s == 1 { *c == [1, 2, 3] } else { *c == [40000; 3] }));
        // Equal counts: the TLS wins.
        let twin = Source { kind: "tls".into(), ..uav.clone() };
        let f = fuse(&[uav, twin], 0.5).unwrap();
        assert_eq!(f.kept, vec![0, 64]);
    }
}
