//! `sitetwin eval-mot`: score MOTChallenge results against ground truth with py-motmetrics'
//! conventions (IoU ≥ 0.5, gt rows with confidence 0 ignored), plus HOTA.

use std::path::PathBuf;

use sitetwin_tracking::io::mot::{self, MotKind};
use sitetwin_tracking::mot_metrics::{EvalConfig, MotSummary, evaluate};

use super::CliError;

/// Arguments of `sitetwin eval-mot`.
#[derive(Debug, clap::Args)]
pub struct EvalMotArgs {
    /// Ground truth (MOTChallenge gt.txt).
    #[arg(long)]
    pub gt: PathBuf,
    /// Tracker results (MOTChallenge result format).
    #[arg(long)]
    pub res: PathBuf,
    /// Print one JSON object on stdout instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn load(path: &std::path::Path, kind: MotKind) -> Result<Vec<mot::MotRow>, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError::BadInput(format!("cannot read {}: {e}", path.display())))?;
    mot::parse(&text, &path.display().to_string(), kind)
        .map_err(|e| CliError::BadInput(e.to_string()))
}

fn pct(v: f64) -> String {
    if v.is_finite() {
        format!("{:.1}", 100.0 * v)
    } else {
        "-".into()
    }
}

/// A human-readable one-block summary.
pub fn table(s: &MotSummary) -> String {
    let mut out = format!(
        "MOTA {}  MOTP {:.3}  IDF1 {}  IDP {}  IDR {}\nIDSW {}  FP {}  FN {}  matches {}  GT {}  predictions {}\nMT {}  PT {}  ML {}  (of {} objects, {} frames)\n",
        pct(s.mota),
        s.motp,
        pct(s.idf1),
        pct(s.idp),
        pct(s.idr),
        s.num_switches,
        s.num_false_positives,
        s.num_misses,
        s.num_matches,
        s.num_objects,
        s.num_predictions,
        s.mostly_tracked,
        s.partially_tracked,
        s.mostly_lost,
        s.num_unique_objects,
        s.num_frames
    );
    if let Some(h) = &s.hota {
        out.push_str(&format!(
            "HOTA {}  DetA {}  AssA {}  LocA {}\n",
            pct(h.hota),
            pct(h.deta),
            pct(h.assa),
            pct(h.loca)
        ));
    }
    out
}

/// Entry point of `sitetwin eval-mot`.
pub fn run(args: &EvalMotArgs) -> Result<(), CliError> {
    let gt = load(&args.gt, MotKind::GroundTruth)?;
    let res = load(&args.res, MotKind::Results)?;
    let s = evaluate(&gt, &res, &EvalConfig::default());
    if args.json {
        let j = serde_json::to_string(&s).map_err(|e| CliError::Failed(format!("JSON: {e}")))?;
        println!("{j}");
    } else {
        print!("{}", table(&s));
    }
    Ok(())
}
