//! The one error type of the I/O layer.
//!
//! Every message is a sentence a person who uploaded the file can act on, and
//! [`IoError::is_bad_input`] splits the variants into "the file is wrong" (a 4xx for the server) and
//! "we failed to read our own disk" (a 5xx).

use super::Format;

/// Why a point-cloud file could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    /// A real I/O failure on our side (open, read, write, disk full...). Not the file's fault.
    #[error("could not read or write the file: {0}")]
    Io(#[source] std::io::Error),
    /// The file is empty (0 bytes).
    #[error("the file is empty (0 bytes): nothing was uploaded, or the upload was cut off at the start")]
    Empty,
    /// The first bytes match none of the formats we read.
    #[error(
        "the file's first bytes match none of the point-cloud formats we read (LAS/LAZ, PLY, PCD, E57, \
         XYZ text); check that this is a point cloud and not, e.g., an archive or a mesh"
    )]
    UnknownFormat,
    /// The file ends in the middle of a structure (header, record table, compressed chunk...).
    #[error("the {format} file is truncated: {detail} (truncated upload?)")]
    Truncated {
        /// Format of the file.
        format: Format,
        /// What was being read when the bytes ran out.
        detail: String,
    },
    /// The bytes are structurally wrong for the format.
    #[error("the {format} file is corrupt: {detail}")]
    Corrupt {
        /// Format of the file.
        format: Format,
        /// What is wrong, with the offending value.
        detail: String,
    },
    /// A point has a NaN or infinite coordinate.
    #[error(
        "point {index} (counting from 0) has a non-finite coordinate (NaN or infinity); remove invalid \
         points before uploading"
    )]
    NonFinite {
        /// Index of the first offending point in file order.
        index: u64,
    },
    /// The header's point count disagrees with the points the file actually holds.
    #[error("{}", count_mismatch_message(*declared, *found))]
    CountMismatch {
        /// Points the header declares.
        declared: u64,
        /// Complete points actually present.
        found: u64,
    },
    /// The file holds more points than the caller's [`ScanLimits`](super::ScanLimits) allow.
    #[error("the file holds more than {limit} points, the most accepted here; split or thin the cloud")]
    TooManyPoints {
        /// The limit that was exceeded.
        limit: u64,
    },
    /// A valid file using a feature we do not read (or write).
    #[error("unsupported: {0}")]
    Unsupported(String),
}

fn count_mismatch_message(declared: u64, found: u64) -> String {
    if found < declared {
        format!("the header declares {declared} points but the file ends after {found} (truncated upload?)")
    } else {
        format!(
            "the header declares {declared} points but the file holds {found}; the header is inconsistent \
             with the data (was the file edited after writing?)"
        )
    }
}

impl IoError {
    /// True when the error is the input's fault (answer 4xx); false only for real I/O failures on
    /// our side ([`IoError::Io`], answer 5xx).
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, IoError::Io(_))
    }

    pub(crate) fn corrupt(format: Format, detail: impl Into<String>) -> Self {
        IoError::Corrupt { format, detail: detail.into() }
    }

    pub(crate) fn truncated(format: Format, detail: impl Into<String>) -> Self {
        IoError::Truncated { format, detail: detail.into() }
    }

    /// Maps a std I/O error met while decoding `format`: an unexpected end of file is the input's
    /// truncation, "invalid data" is corruption, anything else is a real I/O failure.
    pub(crate) fn from_read(format: Format, what: &str, e: std::io::Error) -> Self {
        match e.kind() {
            std::io::ErrorKind::UnexpectedEof => IoError::truncated(format, format!("the file ends inside {what}")),
            std::io::ErrorKind::InvalidData | std::io::ErrorKind::InvalidInput => {
                IoError::corrupt(format, format!("{what}: {e}"))
            }
            _ => IoError::Io(e),
        }
    }
}

impl From<std::io::Error> for IoError {
    fn from(e: std::io::Error) -> Self {
        IoError::Io(e)
    }
}
