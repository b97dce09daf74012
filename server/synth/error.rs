//! The generator's error type: bad settings (exit 2 in the CLI) or failed output (exit 1).

/// Why generation failed.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A setting is out of range.
    #[error("invalid synth setting: {0}")]
    Setting(String),
    /// Writing an output file failed.
    #[error("{context}: {message}")]
    Output {
        /// The file being written.
        context: String,
        /// What went wrong.
        message: String,
    },
}

impl SynthError {
    /// An output error for `path`.
    pub fn output(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        SynthError::Output { context: path.display().to_string(), message: e.to_string() }
    }
}
