//! `tracking::surface` and `tracking::homography` on the synthetic site's real map.
//!
//! Needs `cargo run --release -- synth --out /tmp/synth-s1 --seed 1` (or `SITETWIN_SYNTH_S1=DIR`);
//! skips with a NOTICE otherwise. The calibration correspondences' site points lie on map surfaces,
//! so the rays through their (noisy, 1.5 px) pixels from the true cameras must hit near them.

use std::path::PathBuf;

use nalgebra::{Point3, Vector2};
use sitetwin_tracking::camera::CamerasFile;
use sitetwin_tracking::homography::{ground_correspondences, GroundHomography};
use sitetwin_tracking::surface::{SurfaceConfig, SurfaceMap};

fn dir() -> Option<PathBuf> {
    let d = std::env::var("SITETWIN_SYNTH_S1").map(PathBuf::from).unwrap_or_else(|_| PathBuf::from("/tmp/synth-s1"));
    if d.join("map.laz").exists() && d.join("cameras.json").exists() {
        Some(d)
    } else {
        println!("NOTICE: no synthetic site at {} (run `sitetwin synth --out {} --seed 1`): skipped", d.display(), d.display());
        None
    }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q) as usize]
}

#[test]
fn correspondence_rays_hit_their_site_points() {
    let Some(d) = dir() else { return };
    let (cloud, _) = sitetwin_registration::io::read_file(&d.join("map.laz")).unwrap();
    let map = SurfaceMap::build(&cloud.points, SurfaceConfig::default()).unwrap();
    let cams = CamerasFile::parse(&std::fs::read_to_string(d.join("cameras.json")).unwrap(), "cameras.json").unwrap();
    let manifest: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("manifest.json")).unwrap()).unwrap();
    let (mut errors, mut misses) = (Vec::new(), 0);
    let (mut ground_agree, mut ground_total) = (0, 0);
    for rec in &cams.cameras {
        let cam = rec.camera().unwrap().expect("synthetic cameras carry their true extrinsics");
        for c in &rec.correspondences {
            let (o, dir) = cam.pixel_to_ray(&Vector2::new(c.pixel[0], c.pixel[1])).unwrap();
            match map.march(&o, &dir).hit() {
                Some(h) => errors.push((h.point - Point3::from(c.site)).norm()),
                None => misses += 1,
            }
        }
        // Which correspondences the DTM calls ground vs the generator's list.
        let listed: Vec<usize> = manifest["cameras"]
            .as_array()
            .and_then(|a| a.iter().find(|m| m["id"] == rec.id.as_str()))
            .and_then(|m| m["ground_correspondences"].as_array())
            .map(|a| a.iter().filter_map(|v| v.as_u64().map(|v| v as usize)).collect())
            .unwrap_or_default();
        let found = ground_correspondences(&map, &rec.correspondences, 0.15);
        for (i, c) in rec.correspondences.iter().enumerate() {
            ground_total += 1;
            ground_agree += usize::from(listed.contains(&i) == found.contains(c));
        }
        if found.len() >= 4 {
            if let Ok(h) = GroundHomography::fit(&rec.intrinsics, &found) {
                println!("{}: homography on {} ground points, transfer RMSE {:.3} m", rec.id, found.len(), h.rmse_m());
            }
        }
    }
    let n = errors.len() + misses;
    let (p50, p90, max) = (quantile(&mut errors, 0.5), quantile(&mut errors, 0.9), quantile(&mut errors, 1.0));
    println!("{n} correspondence rays: {misses} missed; hit error median {p50:.3} m, p90 {p90:.3} m, max {max:.3} m");
    println!("ground classification agrees with the generator on {ground_agree}/{ground_total}");
    assert!(misses * 20 <= n, "{misses}/{n} rays missed the map");
    assert!(p50 < 0.15, "median hit error {p50}");
    assert!(ground_agree * 10 >= ground_total * 9, "{ground_agree}/{ground_total}");
}
