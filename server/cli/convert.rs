//! `sitetwin convert INPUT OUTPUT.laz`: any cloud we read, as LAZ (LAS 1.4).
//!
//! The server runs its background LAZ copies through this command in a child process: the `laz`
//! decoder can overflow its stack on some corrupt files, an abort no Rust code can catch, and in a
//! child it costs one failed job instead of the server.

use std::path::PathBuf;

use super::CliError;

/// Flags of `sitetwin convert`.
#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    /// The cloud to convert (LAS/LAZ, PLY, PCD, E57, XYZ; recognised from the bytes).
    input: PathBuf,
    /// Where to write the LAZ file.
    output: PathBuf,
}

/// Runs `sitetwin convert`.
pub fn run(args: &ConvertArgs) -> Result<(), CliError> {
    if !args.input.is_file() {
        return Err(CliError::BadInput(format!("{} is not a readable file", args.input.display())));
    }
    let points = sitetwin_registration::io::convert_to_laz(&args.input, &args.output, &mut |_, _| {}).map_err(|e| {
        let text = format!("{}: {e}", args.input.display());
        if e.is_bad_input() { CliError::BadInput(text) } else { CliError::Failed(text) }
    })?;
    eprintln!("wrote {points} points to {}", args.output.display());
    Ok(())
}
