//! Cross-check of the 3D identity metrics against py-motmetrics 1.4 on a synthetic stream with
//! crossings, identity switches, gaps, false positives and hypotheses beyond the gate: MOTA, IDF1,
//! IDSW, FP, FN and fragmentations must be equal. Uses `scripts/.venv-mot` (made by
//! `bash scripts/mot_venv.sh`) and `scripts/eval3d_crosscheck.py`; skips with a notice without it.

mod common;

use std::process::Command;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sitetwin_tracking::io::objects::{FusedObject, ObjectsLine, method};
use sitetwin_tracking::metrics3d::{Eval3dConfig, evaluate};

fn obj(id: String, p: [f64; 3]) -> FusedObject {
    FusedObject::at(id, "person", p, method::RAYMARCH)
}

/// Ten workers on crossing straight paths; hypotheses with noise, an id per worker that is
/// sometimes swapped with a neighbour's or renewed, dropped steps, clutter and far outliers.
fn stream(seed: u64) -> (Vec<ObjectsLine>, Vec<ObjectsLine>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let workers: Vec<([f64; 3], [f64; 3], usize, usize)> = (0..10)
        .map(|_| {
            let start = [rng.random_range(0.0..20.0), rng.random_range(0.0..20.0), rng.random_range(0.0..1.0)];
            let v = [rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5), 0.0];
            let born = rng.random_range(0..40);
            (start, v, born, born + rng.random_range(20..120))
        })
        .collect();
    let mut hyp_id: Vec<u32> = (0..10).collect();
    let mut next_id = 100;
    let (mut truth, mut objects) = (Vec::new(), Vec::new());
    for k in 0..150 {
        let t = k as f64 * 0.2;
        let (mut gt, mut hyp) = (Vec::new(), Vec::new());
        if rng.random_bool(0.03) {
            hyp_id.swap(rng.random_range(0..10), rng.random_range(0..10));
        }
        if rng.random_bool(0.03) {
            hyp_id[rng.random_range(0..10)] = next_id;
            next_id += 1;
        }
        for (w, (s, v, born, dies)) in workers.iter().enumerate() {
            if k < *born || k > *dies {
                continue;
            }
            let age = (k - born) as f64 * 0.2;
            let p = [s[0] + v[0] * age, s[1] + v[1] * age, s[2]];
            gt.push(obj(format!("w{w}"), p));
            if rng.random_bool(0.12) {
                continue; // missed step
            }
            let spread = if rng.random_bool(0.05) { 1.5 } else { 0.25 };
            let q = p.map(|c| c + rng.random_range(-spread..spread));
            hyp.push(obj(format!("h{}", hyp_id[w]), q));
        }
        for c in 0..rng.random_range(0..3) {
            hyp.push(obj(format!("fp{k}_{c}"), [rng.random_range(0.0..20.0), rng.random_range(0.0..20.0), 0.0]));
        }
        truth.push(ObjectsLine { t, objects: gt });
        objects.push(ObjectsLine { t, objects: hyp });
    }
    (truth, objects)
}

fn write(path: &std::path::Path, lines: &[ObjectsLine]) {
    let text: Vec<String> = lines.iter().map(|l| l.to_json()).collect();
    std::fs::write(path, text.join("\n") + "\n").unwrap();
}

#[test]
fn identity_metrics_in_3d_agree_with_py_motmetrics() {
    let scripts = common::workspace_root().join("scripts");
    let python = scripts.join(".venv-mot/bin/python");
    if !python.exists() {
        eprintln!("NOTICE: {} missing (run bash scripts/mot_venv.sh); skipping", python.display());
        return;
    }
    let tmp = std::env::temp_dir().join(format!("sitetwin-eval3d-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    for (seed, gate) in [(1u64, 1.0), (2, 1.0), (3, 0.5), (4, 2.0)] {
        let (truth, objects) = stream(seed);
        let (tp, op) = (tmp.join(format!("truth{seed}.jsonl")), tmp.join(format!("objects{seed}.jsonl")));
        write(&tp, &truth);
        write(&op, &objects);
        let out = Command::new(&python).arg(scripts.join("eval3d_crosscheck.py")).arg(&tp).arg(&op).arg(gate.to_string()).output().unwrap();
        assert!(out.status.success(), "eval3d_crosscheck.py: {}", String::from_utf8_lossy(&out.stderr));
        let theirs: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let f = |k: &str| theirs[k].as_f64().unwrap();
        let r = evaluate(&truth, &objects, &Eval3dConfig::default().with_gate(gate)).unwrap();
        let i = &r.identity;
        eprintln!(
            "seed {seed} gate {gate}: MOTA {:.4}/{:.4} IDF1 {:.4}/{:.4} IDSW {}/{} FRAG {}/{} FP {} FN {}",
            i.mota, f("mota"), i.idf1, f("idf1"), i.num_switches, f("num_switches"), i.num_fragmentations,
            f("num_fragmentations"), i.num_false_positives, i.num_misses
        );
        assert!(i.num_switches > 0 && i.num_fragmentations > 0 && i.num_false_positives > 0, "stream too easy");
        for (k, v) in [("mota", i.mota), ("idf1", i.idf1), ("idp", i.idp), ("idr", i.idr)] {
            assert!((v - f(k)).abs() < 1e-12, "seed {seed} {k}: ours {v}, py-motmetrics {}", f(k));
        }
        for (k, v) in [
            ("num_switches", i.num_switches),
            ("num_false_positives", i.num_false_positives),
            ("num_misses", i.num_misses),
            ("num_fragmentations", i.num_fragmentations),
            ("idtp", i.idtp),
            ("mostly_tracked", i.mostly_tracked),
            ("partially_tracked", i.partially_tracked),
            ("mostly_lost", i.mostly_lost),
            ("num_objects", r.counts.truth_objects),
            ("num_predictions", r.counts.hypotheses),
            ("num_unique_objects", r.counts.truth_ids),
        ] {
            assert_eq!(v as f64, f(k), "seed {seed} {k}");
        }
        assert_eq!(r.counts.matches as f64, f("num_matches") + f("num_switches"), "seed {seed} matches");
    }
}
