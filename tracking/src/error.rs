//! The crate's one error type. Every external input (files, config, parameters) that is wrong ends
//! here with a message a person can act on; nothing in the crate panics on bad input.

/// Why a tracking-crate operation failed.
#[derive(Debug, thiserror::Error)]
pub enum TrackingError {
    /// A record of an input file is malformed. `line` is 1-based.
    #[error("{source_name}:{line}: {message}")]
    Parse {
        /// The file (or stream) name as given by the caller.
        source_name: String,
        /// 1-based line number of the offending record.
        line: usize,
        /// What is wrong, in words.
        message: String,
    },
    /// The input as a whole is unusable (e.g. no camera selected in a multi-camera file).
    #[error("{0}")]
    Input(String),
    /// A configuration value or file is invalid.
    #[error("invalid tracker configuration: {0}")]
    Config(String),
    /// Reading or writing failed.
    #[error("{context}: {source}")]
    Io {
        /// What we were doing (usually the path).
        context: String,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl TrackingError {
    /// Shorthand for a [`TrackingError::Parse`].
    pub fn parse(source_name: &str, line: usize, message: impl Into<String>) -> Self {
        TrackingError::Parse {
            source_name: source_name.to_string(),
            line,
            message: message.into(),
        }
    }
}

/// The crate's result alias.
pub type Result<T, E = TrackingError> = std::result::Result<T, E>;
