//! Cross-check of our HOTA against TrackEval's HOTA class on every shared MOT15 sequence (results
//! of the `default` preset): HOTA, DetA, AssA and LocA must agree to 0.1 points. Runs only when
//! `scripts/.venv-hota` exists (`bash scripts/mot_hota_venv.sh`, ~35 s); otherwise prints a skip notice.

mod common;

use std::process::Command;

use sitetwin_tracking::TrackerConfig;
use sitetwin_tracking::io::mot::{MotKind, format_results, parse};
use sitetwin_tracking::mot_metrics::{EvalConfig, evaluate};
use sitetwin_tracking::sequence::track_sequence;

#[test]
fn hota_agrees_with_trackeval() {
    let Some(root) = common::shared_data() else {
        return;
    };
    let scripts = common::workspace_root().join("scripts");
    let python = scripts.join(".venv-hota/bin/python");
    if !python.exists() {
        eprintln!(
            "SKIP: {} missing (run bash scripts/mot_hota_venv.sh)",
            python.display()
        );
        return;
    }
    let tmp = std::env::temp_dir().join(format!("sitetwin-hotacheck-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut args = Vec::new();
    let mut ours = Vec::new();
    for s in common::mot15(&root) {
        let rows = track_sequence(&s.frames, 1, TrackerConfig::default(), s.fps)
            .unwrap()
            .rows;
        let res = tmp.join(format!("{}.txt", s.name));
        std::fs::write(&res, format_results(&rows)).unwrap();
        let written = parse(
            &std::fs::read_to_string(&res).unwrap(),
            "res",
            MotKind::Results,
        )
        .unwrap();
        let m = evaluate(&s.gt, &written, &EvalConfig::default());
        ours.push((s.name.clone(), m.hota.expect("hota computed")));
        args.push(s.dir.join("gt.txt").display().to_string());
        args.push(res.display().to_string());
    }
    let out = Command::new(&python)
        .arg(scripts.join("mot_hota.py"))
        .args(&args)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "mot_hota.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let theirs: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(theirs.len(), ours.len());
    for ((name, h), t) in ours.iter().zip(&theirs) {
        for (k, v) in [
            ("HOTA", h.hota),
            ("DetA", h.deta),
            ("AssA", h.assa),
            ("LocA", h.loca),
        ] {
            let tv = t[k].as_f64().unwrap_or(f64::NAN);
            assert!(
                (100.0 * (v - tv)).abs() <= 0.1,
                "{name}: {k} ours {v} TrackEval {tv}"
            );
        }
        println!(
            "{name}: HOTA {:.3} vs TrackEval {:.3}",
            100.0 * h.hota,
            100.0 * t["HOTA"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn perfect_tracking_scores_one() {
    let Some(root) = common::shared_data() else {
        return;
    };
    let s = &common::mot15(&root)[0];
    let gt: Vec<_> = s.gt.iter().filter(|r| r.conf >= 1.0).copied().collect();
    let m = evaluate(&s.gt, &gt, &EvalConfig::default());
    let h = m.hota.unwrap();
    assert!(
        (h.hota - 1.0).abs() < 1e-9 && (m.mota - 1.0).abs() < 1e-12 && (m.idf1 - 1.0).abs() < 1e-12
    );
    assert_eq!(m.num_switches, 0);
    assert_eq!(m.mostly_tracked, m.num_unique_objects);
}
