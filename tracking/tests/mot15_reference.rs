//! On the shared MOT15 sequences: the `paper` preset reproduces ultralytics BoT-SORT (issue 5's
//! reference, measured with py-motmetrics on the same detections) within 1 point of MOTA and IDF1
//! and a few ID switches per sequence; the tuned `default` beats it overall on MOTA and IDF1 with
//! fewer ID switches; and output is deterministic.

mod common;

use sitetwin_tracking::TrackerConfig;
use sitetwin_tracking::mot_metrics::{EvalConfig, MotSummary, evaluate};
use sitetwin_tracking::sequence::track_sequence;

/// (sequence, MOTA %, IDF1 %, IDSW) of ultralytics BoT-SORT, paper thresholds, confirmed tracks.
const REFERENCE: [(&str, f64, f64, u64); 5] = [
    ("ADL-Rundle-6", 37.9, 43.3, 72),
    ("ETH-Sunnyday", 58.2, 76.6, 17),
    ("KITTI-13", 9.8, 41.8, 37),
    ("TUD-Campus", 65.5, 72.0, 4),
    ("Venice-2", 18.5, 41.8, 40),
];

fn run(cfg: &TrackerConfig, seqs: &[common::Seq]) -> Vec<(String, MotSummary)> {
    seqs.iter()
        .map(|s| {
            let r = track_sequence(&s.frames, 1, cfg.clone(), s.fps).expect("track");
            (
                s.name.clone(),
                evaluate(&s.gt, &r.rows, &EvalConfig::default()),
            )
        })
        .collect()
}

#[test]
fn paper_preset_reproduces_ultralytics_botsort_and_default_beats_it() {
    let Some(root) = common::shared_data() else {
        return;
    };
    let seqs = common::mot15(&root);
    let paper = run(&TrackerConfig::paper(), &seqs);
    for (name, m) in &paper {
        let Some(r) = REFERENCE.iter().find(|r| r.0 == name) else {
            continue;
        };
        println!(
            "{name}: MOTA {:.1} (ref {}), IDF1 {:.1} (ref {}), IDSW {} (ref {})",
            100.0 * m.mota,
            r.1,
            100.0 * m.idf1,
            r.2,
            m.num_switches,
            r.3
        );
        assert!((100.0 * m.mota - r.1).abs() <= 1.0, "{name} MOTA");
        assert!((100.0 * m.idf1 - r.2).abs() <= 1.0, "{name} IDF1");
        assert!(m.num_switches.abs_diff(r.3) <= 5, "{name} IDSW");
    }
    let default = run(&TrackerConfig::default(), &seqs);
    let p = MotSummary::combine(&paper.iter().map(|x| x.1.clone()).collect::<Vec<_>>());
    let d = MotSummary::combine(&default.iter().map(|x| x.1.clone()).collect::<Vec<_>>());
    println!(
        "overall paper MOTA {:.1} IDF1 {:.1} IDSW {}; default MOTA {:.1} IDF1 {:.1} IDSW {}",
        100.0 * p.mota,
        100.0 * p.idf1,
        p.num_switches,
        100.0 * d.mota,
        100.0 * d.idf1,
        d.num_switches
    );
    assert!(d.mota > p.mota && d.idf1 > p.idf1 && d.num_switches < p.num_switches);
}

#[test]
fn tracking_is_deterministic() {
    let Some(root) = common::shared_data() else {
        return;
    };
    let seqs = common::mot15(&root);
    let s = &seqs[0];
    let a = track_sequence(&s.frames, 1, TrackerConfig::default(), s.fps)
        .unwrap()
        .rows;
    let b = track_sequence(&s.frames, 1, TrackerConfig::default(), s.fps)
        .unwrap()
        .rows;
    assert_eq!(a, b);
}
