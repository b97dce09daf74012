//! `sitetwin wildtrack` (being written).

use super::CliError;

/// Arguments of `sitetwin wildtrack`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: &Args) -> Result<(), CliError> {
    Err(CliError::Failed("not yet written".into()))
}
