//! `sitetwin eval-3d` (being written).

use super::CliError;

/// Arguments of `sitetwin eval-3d`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: &Args) -> Result<(), CliError> {
    Err(CliError::Failed("not yet written".into()))
}
