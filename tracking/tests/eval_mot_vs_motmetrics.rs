//! Cross-check of our metrics against py-motmetrics 1.4 on every shared MOT15 sequence, for the
//! results of two presets: every reported metric must agree to 0.1 points (counts to ±1 per 1000).
//! Runs only when `scripts/.venv-mot` exists (make it with `bash scripts/mot_venv.sh`, ~15 s);
//! otherwise prints a skip notice.

mod common;

use std::process::Command;

use sitetwin_tracking::TrackerConfig;
use sitetwin_tracking::io::mot::format_results;
use sitetwin_tracking::mot_metrics::{EvalConfig, evaluate};
use sitetwin_tracking::sequence::track_sequence;

#[test]
fn eval_mot_agrees_with_py_motmetrics() {
    let Some(root) = common::shared_data() else {
        return;
    };
    let scripts = common::workspace_root().join("scripts");
    let python = scripts.join(".venv-mot/bin/python");
    if !python.exists() {
        eprintln!(
            "SKIP: {} missing (run bash scripts/mot_venv.sh)",
            python.display()
        );
        return;
    }
    let tmp = std::env::temp_dir().join(format!("sitetwin-evalcheck-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut args: Vec<String> = Vec::new();
    let mut ours = Vec::new();
    for (label, cfg) in [
        ("paper", TrackerConfig::paper()),
        ("default", TrackerConfig::default()),
    ] {
        for s in common::mot15(&root) {
            let rows = track_sequence(&s.frames, 1, cfg.clone(), s.fps)
                .unwrap()
                .rows;
            let res = tmp.join(format!("{label}-{}.txt", s.name));
            std::fs::write(&res, format_results(&rows)).unwrap();
            // Score what was written, exactly as py-motmetrics will read it.
            let written = sitetwin_tracking::io::mot::parse(
                &std::fs::read_to_string(&res).unwrap(),
                "res",
                sitetwin_tracking::io::mot::MotKind::Results,
            )
            .unwrap();
            ours.push((
                format!("{label} {}", s.name),
                evaluate(&s.gt, &written, &EvalConfig::default()),
            ));
            args.push(s.dir.join("gt.txt").display().to_string());
            args.push(res.display().to_string());
        }
    }
    let out = Command::new(&python)
        .arg(scripts.join("mot_eval.py"))
        .args(&args)
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "mot_eval.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout)
        .unwrap()
        .replace("NaN", "null");
    let theirs: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(theirs.len(), ours.len());
    let mut worst = 0.0f64;
    for ((name, m), t) in ours.iter().zip(&theirs) {
        let f = |k: &str| t[k].as_f64().unwrap_or(f64::NAN);
        for (k, v) in [
            ("mota", m.mota),
            ("motp", m.motp),
            ("idf1", m.idf1),
            ("idp", m.idp),
            ("idr", m.idr),
        ] {
            let d = (100.0 * (v - f(k))).abs();
            worst = worst.max(d);
            assert!(d <= 0.1, "{name}: {k} ours {v} py-motmetrics {}", f(k));
        }
        for (k, v) in [
            ("num_switches", m.num_switches),
            ("num_false_positives", m.num_false_positives),
            ("num_misses", m.num_misses),
            ("num_objects", m.num_objects),
            ("num_predictions", m.num_predictions),
            ("mostly_tracked", m.mostly_tracked),
            ("partially_tracked", m.partially_tracked),
            ("mostly_lost", m.mostly_lost),
            ("idtp", m.idtp),
        ] {
            let d = (v as f64 - f(k)).abs();
            assert!(
                d <= 1.0 + f(k) / 1000.0,
                "{name}: {k} ours {v} py-motmetrics {}",
                f(k)
            );
        }
        println!(
            "{name}: MOTA {:.2} vs {:.2}, IDF1 {:.2} vs {:.2}, IDSW {} vs {}",
            100.0 * m.mota,
            100.0 * f("mota"),
            100.0 * m.idf1,
            100.0 * f("idf1"),
            m.num_switches,
            f("num_switches")
        );
    }
    println!(
        "largest difference: {worst:.4} points over {} sequence results",
        ours.len()
    );
    let _ = std::fs::remove_dir_all(&tmp);
}
