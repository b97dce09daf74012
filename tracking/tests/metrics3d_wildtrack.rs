//! The WILDTRACK importer (`datasets::wildtrack`) on the shipped data: the shipped calibration
//! explains the annotations (and the view ↔ camera order is the one that does), imports are
//! deterministic, drop-out and jitter have the asked statistics, and malformed copies are refused.
//! Skips with a notice when `../shared/data/wildtrack` is absent.

use std::path::{Path, PathBuf};

use nalgebra::Point3;
use sitetwin_tracking::datasets::wildtrack::{CAMERAS, WildtrackOptions, check_calibration, import};

mod common;

fn dataset() -> Option<PathBuf> {
    let d = std::env::var("SITETWIN_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| common::workspace_root().join("../shared/data"))
        .join("wildtrack");
    if d.join("annotations_positions").is_dir() {
        Some(d)
    } else {
        eprintln!("NOTICE: no WILDTRACK data at {}; skipping", d.display());
        None
    }
}

/// A temporary copy of the calibration and the first `frames` annotation files.
fn small_copy(src: &Path, frames: usize, tag: &str) -> PathBuf {
    let dst = std::env::temp_dir().join(format!("sitetwin-wildtrack-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dst);
    for sub in ["calibrations/intrinsic_zero", "calibrations/extrinsic"] {
        std::fs::create_dir_all(dst.join(sub)).unwrap();
        for e in std::fs::read_dir(src.join(sub)).unwrap() {
            let p = e.unwrap().path();
            std::fs::copy(&p, dst.join(sub).join(p.file_name().unwrap())).unwrap();
        }
    }
    std::fs::create_dir_all(dst.join("annotations_positions")).unwrap();
    let mut files: Vec<PathBuf> = std::fs::read_dir(src.join("annotations_positions")).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for p in files.iter().take(frames) {
        std::fs::copy(p, dst.join("annotations_positions").join(p.file_name().unwrap())).unwrap();
    }
    dst
}

#[test]
fn shipped_calibration_puts_ground_positions_on_the_box_bottoms() {
    let Some(dir) = dataset() else { return };
    let imp = import(&dir, &WildtrackOptions::default()).unwrap();
    assert_eq!(imp.cameras.cameras.len(), 7);
    for k in check_calibration(&imp).unwrap() {
        eprintln!(
            "{:<7} {:>5} boxes: projection median {:.2} px, ground median {:.3} m, p90 {:.3} m",
            k.camera, k.boxes, k.median_projection_px, k.median_ground_m, k.p90_ground_m
        );
        assert!(k.boxes > 500, "{k:?}");
        // The brief hoped for < 10 px; IDIAP3 gives 11.6 px (people close to it, large boxes), and
        // an independent NumPy re-computation gives the same figures.
        assert!(k.median_projection_px < 12.0, "{k:?}");
        assert!(k.median_ground_m < 0.15, "{k:?}");
    }
    // The view order: for every view, its own camera explains its boxes far better than any other.
    let cams: Vec<_> = imp.cameras.cameras.iter().map(|r| r.camera().unwrap().unwrap()).collect();
    for view in 0..CAMERAS.len() {
        let median_px = |c: &sitetwin_tracking::camera::Camera| {
            let mut d: Vec<f64> = imp
                .frames
                .iter()
                .flat_map(|f| &f.people)
                .filter_map(|p| {
                    let b = p.boxes[view]?;
                    let q = c.project(&Point3::from(p.position))?;
                    Some(((q.x - 0.5 * (b[0] + b[2])).powi(2) + (q.y - b[3]).powi(2)).sqrt())
                })
                .collect();
            d.sort_by(f64::total_cmp);
            d.get(d.len() / 2).copied().unwrap_or(f64::INFINITY)
        };
        let own = median_px(&cams[view]);
        for (other, c) in cams.iter().enumerate().filter(|(o, _)| *o != view) {
            assert!(median_px(c) > 5.0 * own, "view {view}: camera {other} fits as well as {}", CAMERAS[view]);
        }
    }
    // Correspondences: as many as asked, spread over the image.
    for r in &imp.cameras.cameras {
        assert_eq!(r.correspondences.len(), 12, "{}", r.id);
        let xs: Vec<f64> = r.correspondences.iter().map(|c| c.pixel[0]).collect();
        let spread = xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread > 800.0, "{}: correspondences span only {spread} px", r.id);
    }
    let c = &imp.counts;
    assert_eq!((c.frames, c.boxes, c.detections, c.dropped), (200, 19824, 19824, 0));
    assert_eq!(imp.detections.len(), 200 * 7);
    assert!(imp.detections.windows(2).all(|w| w[0].t <= w[1].t));
    assert_eq!(imp.truth.len(), 200);
    assert!((imp.truth[1].t - 0.5).abs() < 1e-12 && imp.detections[7].frame == 1);
}

#[test]
fn imports_are_deterministic_and_noise_has_the_asked_statistics() {
    let Some(dir) = dataset() else { return };
    let clean = import(&dir, &WildtrackOptions::default()).unwrap();
    let noisy = WildtrackOptions { drop: 0.2, jitter: 5.0, seed: 3, ..Default::default() };
    let a = import(&dir, &noisy).unwrap();
    let b = import(&dir, &noisy).unwrap();
    assert_eq!(a.detections, b.detections);
    let other = import(&dir, &WildtrackOptions { seed: 4, ..noisy.clone() }).unwrap();
    assert_ne!(a.detections, other.detections);
    let frac = a.counts.dropped as f64 / a.counts.boxes as f64;
    eprintln!("dropped {frac:.4} of {} boxes", a.counts.boxes);
    assert!((frac - 0.2).abs() < 0.015, "{frac}");
    // Jitter alone keeps every box in order: compare interior coordinates with the clean import.
    let jit = import(&dir, &WildtrackOptions { jitter: 5.0, seed: 3, ..Default::default() }).unwrap();
    let (mut s, mut s2, mut n) = (0.0, 0.0, 0.0);
    for (lc, lj) in clean.detections.iter().zip(&jit.detections) {
        assert_eq!(lc.detections.len(), lj.detections.len());
        for (dc, dj) in lc.detections.iter().zip(&lj.detections) {
            for k in 0..4 {
                let lim = if k % 2 == 0 { 1919.0 } else { 1079.0 };
                if dc.bbox[k] > 30.0 && dc.bbox[k] < lim - 30.0 {
                    let d = dj.bbox[k] - dc.bbox[k];
                    s += d;
                    s2 += d * d;
                    n += 1.0;
                }
            }
        }
    }
    let (mean, sd) = (s / n, (s2 / n - (s / n).powi(2)).sqrt());
    eprintln!("jitter: mean {mean:.3} px, sd {sd:.3} px over {n} coordinates");
    assert!(mean.abs() < 0.1 && (sd - 5.0).abs() < 0.1, "{mean} {sd}");
    for l in &a.detections {
        assert!(l.detections.iter().all(|d| d.bbox[0] >= 0.0 && d.bbox[2] <= 1919.0 && d.bbox[0] <= d.bbox[2] && d.bbox[1] <= d.bbox[3]));
    }
}

#[test]
fn any_number_of_frames_and_malformed_copies_are_refused_clearly() {
    let Some(dir) = dataset() else { return };
    let small = small_copy(&dir, 3, "ok");
    let imp = import(&small, &WildtrackOptions::default()).unwrap();
    assert_eq!((imp.truth.len(), imp.detections.len()), (3, 21));
    assert!(import(&small, &WildtrackOptions { drop: 1.5, ..Default::default() }).is_err());
    assert!(import(&small, &WildtrackOptions { map_spacing: 1e-5, ..Default::default() }).unwrap_err().to_string().contains("points"));

    let broken_xml = small_copy(&dir, 2, "xml");
    let p = broken_xml.join("calibrations/extrinsic/extr_IDIAP2.xml");
    std::fs::write(&p, std::fs::read_to_string(&p).unwrap().replace("tvec", "tvek")).unwrap();
    let e = import(&broken_xml, &WildtrackOptions::default()).unwrap_err().to_string();
    assert!(e.contains("extr_IDIAP2.xml") && e.contains("<tvec>"), "{e}");
    let p = broken_xml.join("calibrations/extrinsic/extr_IDIAP2.xml");
    std::fs::write(&p, "<rvec>1 2 3</rvec><tvec>1 2 oops</tvec>").unwrap();
    assert!(import(&broken_xml, &WildtrackOptions::default()).unwrap_err().to_string().contains("oops"));

    let broken_json = small_copy(&dir, 2, "json");
    let ann = broken_json.join("annotations_positions/00000005.json");
    std::fs::write(&ann, "[{\"personID\": 1, \"positionID\": 3,").unwrap();
    let e = import(&broken_json, &WildtrackOptions::default()).unwrap_err().to_string();
    assert!(e.contains("00000005.json"), "{e}");
    std::fs::write(&ann, r#"[{"personID": 1, "positionID": 99999999, "views": []}]"#).unwrap();
    assert!(import(&broken_json, &WildtrackOptions::default()).unwrap_err().to_string().contains("grid"));
    std::fs::write(&ann, r#"[{"personID": 1, "positionID": 5, "views": [{"viewNum": 9, "xmin": 1, "ymin": 1, "xmax": 2, "ymax": 2}]}]"#).unwrap();
    assert!(import(&broken_json, &WildtrackOptions::default()).unwrap_err().to_string().contains("viewNum"));

    let empty = small_copy(&dir, 0, "empty");
    assert!(import(&empty, &WildtrackOptions::default()).unwrap_err().to_string().contains("no annotation files"));
    for d in [small, broken_xml, broken_json, empty] {
        let _ = std::fs::remove_dir_all(d);
    }
}
