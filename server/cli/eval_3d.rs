//! `sitetwin eval-3d`: score fused objects against ground truth in 3D — time-synchronised ATE (the
//! primary measure), the paper's nearest-path variant, and MOTA / IDF1 / switches / fragmentations
//! with a distance gate (see `sitetwin_tracking::metrics3d` for every definition).

use std::path::{Path, PathBuf};

use sitetwin_tracking::io::objects::{self, ObjectsLine};
use sitetwin_tracking::metrics3d::{AteStats, Eval3dConfig, Eval3dReport, evaluate};

use super::CliError;

/// Arguments of `sitetwin eval-3d`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Ground truth, fused-objects format (truth.jsonl).
    #[arg(long)]
    pub truth: PathBuf,
    /// The fused objects to score (OBJECTS.jsonl).
    #[arg(long)]
    pub objects: PathBuf,
    /// Print one JSON document on stdout instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Match gate, metres.
    #[arg(long, default_value_t = 1.0)]
    pub gate: f64,
    /// Evaluate only this class (both sides).
    #[arg(long)]
    pub class: Option<String>,
    /// Distances in the ground plane (x, y) instead of 3D.
    #[arg(long)]
    pub planar: bool,
}

fn load(path: &Path) -> Result<Vec<ObjectsLine>, CliError> {
    let text = std::fs::read_to_string(path).map_err(|e| CliError::BadInput(format!("cannot read {}: {e}", path.display())))?;
    objects::parse(&text, &path.display().to_string()).map_err(|e| CliError::BadInput(e.to_string()))
}

fn m(v: f64) -> String {
    if v.is_finite() { format!("{v:.3}") } else { "-".into() }
}

fn pct(v: f64) -> String {
    if v.is_finite() { format!("{:.1}", 100.0 * v) } else { "-".into() }
}

fn ate_row(name: &str, a: &AteStats) -> String {
    format!(
        "  {name:<14} n {:>7}  mean {:>7}  rmse {:>7}  median {:>7}  p90 {:>7}  max {:>7}  mean_xy {:>7}\n",
        a.count,
        m(a.mean),
        m(a.rmse),
        m(a.median),
        m(a.p90),
        m(a.max),
        m(a.mean_xy)
    )
}

/// A human-readable summary.
pub fn table(r: &Eval3dReport) -> String {
    let c = &r.counts;
    let i = &r.identity;
    let mut out = format!(
        "ATE (time-synchronised, {}, metres; gate {} m{})\n",
        if r.planar { "xy" } else { "3D" },
        r.gate,
        r.class.as_ref().map(|c| format!(", class {c}")).unwrap_or_default()
    );
    out.push_str(&ate_row("all", &r.ate));
    out.push_str(&ate_row("normal", &r.ate_normal));
    out.push_str(&ate_row("predicted", &r.ate_predicted));
    out.push_str(&ate_row("degraded", &r.ate_degraded));
    for (class, a) in &r.ate_by_class {
        out.push_str(&ate_row(&format!("class {class}"), a));
    }
    out.push_str(&format!("nearest-path ATE (paper): mean {}  rmse {}\n", m(r.path.mean), m(r.path.rmse)));
    out.push_str(&format!(
        "MOTA {}  IDF1 {}  IDP {}  IDR {}  IDSW {}  FRAG {}  FP {}  FN {}  MT {}  PT {}  ML {}\n",
        pct(i.mota),
        pct(i.idf1),
        pct(i.idp),
        pct(i.idr),
        i.num_switches,
        i.num_fragmentations,
        i.num_false_positives,
        i.num_misses,
        i.mostly_tracked,
        i.partially_tracked,
        i.mostly_lost
    ));
    out.push_str(&format!(
        "steps {}  truth objects {} ({} ids)  hypotheses {} ({} ids)  matches {}  predicted {}  degraded {}\n",
        c.steps, c.truth_objects, c.truth_ids, c.hypotheses, c.hypothesis_ids, c.matches, c.predicted_hypotheses, c.degraded_hypotheses
    ));
    if c.skipped_outside_truth + c.skipped_truth_gap + c.truth_ticks_without_steps > 0 {
        out.push_str(&format!(
            "skipped: {} steps outside the truth's time span, {} in truth gaps > {:.3} s; {} truth ticks had no step\n",
            c.skipped_outside_truth, c.skipped_truth_gap, r.max_truth_gap, c.truth_ticks_without_steps
        ));
    }
    out
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<(), CliError> {
    let truth = load(&args.truth)?;
    if truth.iter().all(|l| l.objects.is_empty()) {
        return Err(CliError::BadInput(format!("{}: the truth lists no objects", args.truth.display())));
    }
    let objects = load(&args.objects)?;
    let cfg = Eval3dConfig::default().with_gate(args.gate).with_planar(args.planar).with_class(args.class.clone());
    let report = evaluate(&truth, &objects, &cfg).map_err(|e| CliError::BadInput(e.to_string()))?;
    if args.json {
        let j = serde_json::to_string_pretty(&report).map_err(|e| CliError::Failed(format!("JSON: {e}")))?;
        println!("{j}");
    } else {
        print!("{}", table(&report));
    }
    Ok(())
}
