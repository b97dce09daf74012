//! The command line: one module per subcommand, each with a clap `Args` struct and a `run` function.
//!
//! Exit codes are part of the interface our own evaluation scripts rely on: 0 success, 2 bad input
//! (with a one-line message on stderr), 3 for "finished but did not converge" where a command has
//! such an outcome, 1 for anything else.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub mod bench_history;
pub mod bench_live;
pub mod calibrate;
pub mod convert;
pub mod demo;
pub mod serve;
pub mod token;
pub mod track;
pub mod eval_3d;
pub mod eval_mot;
pub mod fuse;
pub mod georef;
pub mod register;
pub mod registration_worker;
pub mod synth;
pub mod wildtrack;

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
    /// Run the HTTP server (the default when no subcommand is given).
    Serve(serve::ServeArgs),
    /// Manage API tokens.
    Token(token::TokenArgs),
    /// Serve a demo site on loopback, without authentication.
    Demo(demo::DemoArgs),
    /// Convert any cloud we read to LAZ.
    Convert(convert::ConvertArgs),
    /// Track one camera's detections (BoT-SORT) into MOTChallenge results.
    Track(track::TrackArgs),
    /// Score MOTChallenge results against ground truth (CLEAR-MOT, IDF1, HOTA).
    EvalMot(eval_mot::EvalMotArgs),
    /// Register a point cloud onto another (FPFH + RANSAC + ICP), printing the transform and quality.
    Register(register::RegisterArgs),
    /// Georeference an SfM cloud from its camera centres and their GPS positions.
    Georef(georef::GeorefArgs),
    /// Write a synthetic construction-site scenario with ground truth.
    Synth(synth::SynthArgs),
    /// Calibrate cameras (extrinsics, optionally focal length) from their pixel↔site correspondences.
    Calibrate(calibrate::Args),
    /// Cameras' detections → per-camera tracks → 3D positions in the map → fused objects (offline).
    Fuse(fuse::Args),
    /// Score fused objects against ground truth in 3D (ATE, MOTA, IDF1 with a 1 m gate).
    #[command(name = "eval-3d")]
    Eval3d(eval_3d::Args),
    /// Convert the WILDTRACK dataset into cameras.json, detections.jsonl, truth.jsonl and a ground map.
    Wildtrack(wildtrack::Args),
    /// Run one registration job for the server (internal: the server starts it as a child process).
    #[command(name = "registration-worker", hide = true)]
    RegistrationWorker(registration_worker::Args),
    /// Fill a fresh database with fused positions and time the history API (p50/p95 per query).
    #[command(name = "bench-history")]
    BenchHistory(bench_history::Args),
    /// Cameras streaming detections over websockets and viewers on the live websocket: ingest → live latency.
    #[command(name = "bench-live")]
    BenchLive(bench_live::Args),
}

#[derive(Debug, Parser)]
struct ServeOnly {
    #[command(flatten)]
    args: serve::ServeArgs,
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    if !matches!(cli.command, None | Some(Command::Serve(_)) | Some(Command::Demo(_))) {
        quiet_on_closed_pipe();
    }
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
        // Flags come only from the environment here (SITETWIN_BIND, …), as `serve` would read them.
        None => serve::run(&ServeOnly::parse_from(["sitetwin"]).args),
        Some(Command::Serve(args)) => serve::run(&args),
        Some(Command::Token(args)) => token::run(&args),
        Some(Command::Demo(args)) => demo::run(&args),
        Some(Command::Convert(args)) => convert::run(&args),
        Some(Command::Track(args)) => track::run(&args),
        Some(Command::EvalMot(args)) => eval_mot::run(&args),
        Some(Command::Register(args)) => register::run(&args),
        Some(Command::Georef(args)) => georef::run(&args),
        Some(Command::Synth(args)) => synth::run(&args),
        Some(Command::Calibrate(args)) => calibrate::run(&args),
        Some(Command::Fuse(args)) => fuse::run(&args),
        Some(Command::Eval3d(args)) => eval_3d::run(&args),
        Some(Command::Wildtrack(args)) => wildtrack::run(&args),
        Some(Command::RegistrationWorker(args)) => registration_worker::run(&args),
        Some(Command::BenchHistory(args)) => bench_history::run(&args),
        Some(Command::BenchLive(args)) => bench_live::run(&args),
    }
}

/// A report piped into `head` should end quietly when the pipe closes, as Unix tools do, not panic
/// in `println!` (Rust ignores SIGPIPE by default). Not for the server: a client that goes away must
/// not kill it.
fn quiet_on_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of one signal before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
