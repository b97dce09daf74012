//! The one error type of the registration stages (I/O has its own, `io::IoError`).
//!
//! "Cannot compute" is an error here; "computed, but the answer is not trustworthy" is not: that is
//! the [`crate::pipeline::Convergence`] status of a result. Every variant carries a message a person
//! can act on.

/// Why a registration, geodesy or georeferencing step could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    /// An input cloud or point set cannot be used (empty, too few points, non-finite coordinates,
    /// degenerate geometry such as all points identical or collinear).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A parameter is out of its valid range (negative voxel, zero iterations, ...).
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),
    /// A coordinate reference system we do not support (refused rather than converted wrongly).
    #[error("unsupported coordinate reference system: {0}")]
    UnsupportedCrs(String),
    /// A numerical step failed (singular system, no valid hypothesis at all).
    #[error("numerical failure: {0}")]
    Numerical(String),
}

/// Shorthand for results of this crate's registration stages.
pub type Result<T> = std::result::Result<T, RegistrationError>;
