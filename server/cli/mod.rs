//! The command line: one module per subcommand, each with a clap `Args` struct and a `run` function.
//!
//! Exit codes are part of the interface our own evaluation scripts rely on: 0 success, 2 bad input
//! (with a one-line message on stderr), 3 for "finished but did not converge" where a command has
//! such an outcome, 1 for anything else.

pub mod eval_mot;
pub mod track;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Why a subcommand failed; each variant maps to one exit code.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The input was wrong (unreadable file, bad flag value, malformed record): exit 2.
    #[error("{0}")]
    BadInput(String),
    /// The run finished but its result is not trustworthy (e.g. registration did not converge): exit 3.
    #[error("{0}")]
    NotConverged(String),
    /// Anything else (I/O on output, internal failure): exit 1.
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    fn exit_code(&self) -> u8 {
        match self {
            CliError::BadInput(_) => 2,
            CliError::NotConverged(_) => 3,
            CliError::Failed(_) => 1,
        }
    }
}

#[derive(Debug, Parser)]
#[command(name = "sitetwin", version, about = "Construction-site digital twin server")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    // Each subcommand module adds its variant here and its arm in `dispatch`.
    /// Track one camera's detections (BoT-SORT) into MOTChallenge results.
    Track(track::TrackArgs),
    /// Score MOTChallenge results against ground truth (CLEAR-MOT, IDF1, HOTA).
    EvalMot(eval_mot::EvalMotArgs),
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = dispatch(cli.command);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sitetwin: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

fn dispatch(command: Option<Command>) -> Result<(), CliError> {
    match command {
        None => Err(CliError::BadInput("no subcommand given (try --help)".into())),
        Some(Command::Track(args)) => track::run(&args),
        Some(Command::EvalMot(args)) => eval_mot::run(&args),
    }
}
