//! MOT15 benchmark: runs presets of our tracker on every shared MOT15 sequence, scores them with our
//! py-motmetrics-compatible metrics and prints per-sequence and overall MOTA / IDF1 / IDSW / HOTA,
//! plus single-threaded `update()` throughput in frames/s.
//!
//! ```text
//! cargo run --release -p sitetwin-tracking --example mot15 -- [PRESET|FILE.toml ...] [--offline [--gap N] [--min-frames N]] [--reps N]
//! ```
//! PRESET is paper, ultralytics or default (default: paper default); a `.toml` argument is a config
//! file applied over the `paper` preset. Data: `$SITETWIN_SHARED_DATA/mot15` or
//! `<workspace>/../shared/data/mot15`.

use std::path::PathBuf;

use sitetwin_tracking::io::mot::{self, MotKind, MotRow};
use sitetwin_tracking::mot_metrics::{EvalConfig, MotSummary, evaluate};
use sitetwin_tracking::offline::OfflineConfig;
use sitetwin_tracking::sequence::{track_sequence, track_sequence_offline};
use sitetwin_tracking::{Preset, TrackerConfig};

fn data_dir() -> PathBuf {
    if let Ok(d) = std::env::var("SITETWIN_SHARED_DATA") {
        return PathBuf::from(d);
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data")
}

struct Seq {
    name: String,
    fps: f64,
    frames: Vec<sitetwin_tracking::io::FrameDetections>,
    gt: Vec<MotRow>,
}

fn load() -> Result<Vec<Seq>, Box<dyn std::error::Error>> {
    let root = data_dir().join("mot15");
    let mut names: Vec<String> = std::fs::read_dir(&root)
        .map_err(|e| format!("{}: {e}", root.display()))?
        .filter_map(|e| e.ok())
        .filter(|e| e.path().join("det.txt").exists())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let mut out = Vec::new();
    for name in names {
        let d = root.join(&name);
        let info = mot::parse_seqinfo(
            &std::fs::read_to_string(d.join("seqinfo.ini"))?,
            "seqinfo.ini",
        )?;
        let det = mot::parse(
            &std::fs::read_to_string(d.join("det.txt"))?,
            "det.txt",
            MotKind::Detections,
        )?;
        let gt = mot::parse(
            &std::fs::read_to_string(d.join("gt.txt"))?,
            "gt.txt",
            MotKind::GroundTruth,
        )?;
        out.push(Seq {
            name,
            fps: info.frame_rate,
            frames: mot::group_detections(&det),
            gt,
        });
    }
    Ok(out)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let offline_too = args.iter().any(|a| a == "--offline");
    let flag = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse::<u64>().ok())
    };
    let mut off_cfg = OfflineConfig::default();
    if let Some(g) = flag("--gap") {
        off_cfg.max_gap = g;
    }
    if let Some(m) = flag("--min-frames") {
        off_cfg.min_track_frames = m as usize;
    }
    if flag("--no-lookahead-birth").is_some() || args.iter().any(|a| a == "--no-lookahead-birth") {
        off_cfg.lookahead_birth = false;
    }
    let reps: usize = args
        .iter()
        .position(|a| a == "--reps")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(3);
    let mut configs: Vec<(String, TrackerConfig)> = Vec::new();
    let mut skip = false;
    for a in &args {
        if skip {
            skip = false;
            continue;
        }
        match a.as_str() {
            "--offline" | "--no-lookahead-birth" => {}
            "--reps" | "--gap" | "--min-frames" => skip = true,
            f if f.ends_with(".toml") => {
                let cfg = TrackerConfig::from_toml_over(
                    &std::fs::read_to_string(f)?,
                    &TrackerConfig::paper(),
                )?;
                configs.push((f.to_string(), cfg));
            }
            p => configs.push((p.to_string(), TrackerConfig::preset(p.parse::<Preset>()?))),
        }
    }
    if configs.is_empty() {
        configs = vec![
            ("paper".into(), TrackerConfig::paper()),
            ("default".into(), TrackerConfig::tuned()),
        ];
    }
    let seqs = load()?;
    for (label, cfg) in &configs {
        let mut variants = vec![false];
        if offline_too {
            variants.push(true);
        }
        for off in variants {
            println!(
                "== {label}{} ==",
                if off { " (offline)" } else { " (causal)" }
            );
            println!(
                "{:<14} {:>6} {:>6} {:>5} {:>6} {:>5} {:>5} {:>6}",
                "sequence", "MOTA", "IDF1", "IDSW", "HOTA", "FP", "FN", "MOTP"
            );
            let mut parts = Vec::new();
            let (mut updates, mut secs) = (0u64, 0.0f64);
            for s in &seqs {
                let mut best = f64::INFINITY;
                let mut run = None;
                for _ in 0..reps.max(1) {
                    let r = if off {
                        track_sequence_offline(&s.frames, 1, cfg.clone(), s.fps, &off_cfg)?
                    } else {
                        track_sequence(&s.frames, 1, cfg.clone(), s.fps)?
                    };
                    best = best.min(r.update_seconds);
                    run = Some(r);
                }
                let run = run.ok_or("no run")?;
                updates += run.updates;
                secs += best;
                let rows = run.rows;
                let m = evaluate(&s.gt, &rows, &EvalConfig::default());
                print_row(&s.name, &m);
                parts.push(m);
            }
            print_row("OVERALL", &MotSummary::combine(&parts));
            println!(
                "update(): {updates} frames in {:.2} ms → {:.0} frames/s (single thread, best of {reps})",
                secs * 1e3,
                updates as f64 / secs
            );
        }
    }
    Ok(())
}

fn print_row(name: &str, m: &MotSummary) {
    let h = m.hota.as_ref().map(|h| h.hota * 100.0).unwrap_or(f64::NAN);
    println!(
        "{:<14} {:>6.1} {:>6.1} {:>5} {:>6.1} {:>5} {:>5} {:>6.3}",
        name,
        m.mota * 100.0,
        m.idf1 * 100.0,
        m.num_switches,
        h,
        m.num_false_positives,
        m.num_misses,
        m.motp
    );
}
