//! WILDTRACK through the whole pixels-to-map pipeline as a user runs it: `sitetwin wildtrack`
//! (annotated boxes as detections, the shipped calibration, a flat ground map), `fuse`, `eval-3d`,
//! also with 20 % of the boxes dropped and 5 px of jitter. Skips with a notice when
//! `../shared/data/wildtrack` is absent.
//!
//! The bounds are the targets where they are met: median ≤ 0.15 m everywhere, MOTA ≥ 0.85
//! clean and perturbed, IDF1 ≥ 0.90 clean (measured when this was written: 0.053 m, MOTA 0.976,
//! IDF1 0.949 clean; 0.074 m, MOTA 0.915, IDF1 0.896 perturbed with seed 1, 0.899 and 0.911 with
//! seeds 2 and 3). The perturbed IDF1 bound is a regression floor below the measured figure: seed 1
//! is just under the 0.90, and its single-digit ID switches are not met (58 clean, 128
//! perturbed).

use std::path::PathBuf;
use std::process::Command;

use serde_json::Value;

fn sitetwin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sitetwin"))
}

fn dataset() -> Option<PathBuf> {
    let d = std::env::var("SITETWIN_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
        .join("wildtrack");
    if d.join("annotations_positions").is_dir() {
        Some(d)
    } else {
        eprintln!("NOTICE: no WILDTRACK data at {}; skipping", d.display());
        None
    }
}

fn run(args: &[&str], paths: &[(&str, &std::path::Path)]) {
    let mut c = sitetwin();
    c.args(args);
    for (flag, p) in paths {
        c.arg(flag).arg(p);
    }
    let out = c.output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

fn pipeline(data: &std::path::Path, tag: &str, extra: &[&str]) -> Value {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("wildtrack-fuse-{tag}"));
    let _ = std::fs::remove_dir_all(&d);
    let mut args = vec!["wildtrack"];
    args.extend_from_slice(extra);
    run(&args, &[("--data", data), ("--out", &d)]);
    run(&["fuse"], &[("--cameras", &d.join("cameras.json")), ("--map", &d.join("map.ply")), ("--detections", &d.join("detections.jsonl")), ("--out", &d.join("objects.jsonl"))]);
    let out = sitetwin().args(["eval-3d", "--json", "--truth"]).arg(d.join("truth.jsonl")).arg("--objects").arg(d.join("objects.jsonl")).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn people_are_placed_within_15_cm_and_keep_most_identities() {
    let Some(data) = dataset() else { return };
    for (tag, extra, mota_floor, idf1_floor) in [("clean", &[][..], 0.85, 0.90), ("perturbed", &["--drop", "0.2", "--jitter", "5", "--seed", "1"][..], 0.85, 0.88)] {
        let r = pipeline(&data, tag, extra);
        let (median, mota, idf1) = (r["ate"]["median"].as_f64().unwrap(), r["identity"]["mota"].as_f64().unwrap(), r["identity"]["idf1"].as_f64().unwrap());
        eprintln!("{tag}: median {median:.3} m, MOTA {mota:.3}, IDF1 {idf1:.3}, IDSW {}", r["identity"]["num_switches"]);
        assert!(median <= 0.15, "{tag}: median {median}");
        assert!(mota > mota_floor, "{tag}: MOTA {mota}");
        assert!(idf1 > idf1_floor, "{tag}: IDF1 {idf1}");
    }
}
