//! `sitetwin registration-worker SPEC.json` (hidden): the child process in which the server runs a
//! registration job, so a cancel can stop it for real (the server kills the child) and a decoder
//! crash on a hostile file cannot take the server down.
//!
//! Protocol: one JSON object per line on stdout — `{"type":"progress","stage":…,"progress":…}` as
//! the pipeline advances (at most one per stage and percent), then exactly one of
//! `{"type":"outcome",…}` (see [`crate::jobs::registration_work::WorkOutcome`]) or
//! `{"type":"error","bad_input":…,"reason":…}`. Exit status 0 with an outcome, 2 bad input, 1 other.

use std::io::Write;
use std::path::PathBuf;

use super::CliError;
use crate::jobs::registration_work::{WorkError, WorkSpec, execute};

/// Arguments of `sitetwin registration-worker`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The job's specification, written by the server.
    pub spec: PathBuf,
}

/// Writes one line; when the server has gone (the pipe is closed) there is no one to work for, so
/// the worker stops at once instead of computing an answer nobody reads.
fn emit(line: &serde_json::Value) {
    let mut out = std::io::stdout().lock();
    if writeln!(out, "{line}").and_then(|_| out.flush()).is_err() {
        std::process::exit(1);
    }
}

/// Runs one job and reports on stdout.
pub fn run(args: &Args) -> Result<(), CliError> {
    let text = std::fs::read_to_string(&args.spec).map_err(|e| CliError::BadInput(format!("cannot read {}: {e}", args.spec.display())))?;
    let spec: WorkSpec = serde_json::from_str(&text).map_err(|e| CliError::BadInput(format!("{}: {e}", args.spec.display())))?;
    let mut last: Option<(String, i64)> = None;
    let mut progress = |stage: &str, f: f64| {
        let percent = (f.clamp(0.0, 1.0) * 100.0).floor() as i64;
        if last.as_ref().is_some_and(|(s, p)| s == stage && *p == percent) {
            return;
        }
        last = Some((stage.to_string(), percent));
        emit(&serde_json::json!({"type": "progress", "stage": stage, "progress": f.clamp(0.0, 1.0)}));
    };
    match execute(&spec, &mut progress) {
        Ok(outcome) => {
            let mut v = serde_json::to_value(&outcome).map_err(|e| CliError::Failed(e.to_string()))?;
            v["type"] = "outcome".into();
            emit(&v);
            Ok(())
        }
        Err(e) => {
            let bad = matches!(e, WorkError::BadInput(_));
            emit(&serde_json::json!({"type": "error", "bad_input": bad, "reason": e.to_string()}));
            Err(if bad { CliError::BadInput(e.to_string()) } else { CliError::Failed(e.to_string()) })
        }
    }
}
