//! Error type shared by every gilo crate that reads or checks mixtures.

use std::path::PathBuf;

/// Everything that can go wrong with user-supplied mixtures, files and arguments.
///
/// Each variant names what was wrong; [`GiloError::in_file`] attaches the file that held it.
#[derive(Debug, thiserror::Error)]
pub enum GiloError {
    /// A dimension outside 1..=8, a mismatch between two operands, or a bad `out_dim`.
    #[error("dimension error: {0}")]
    Dimension(String),
    /// Two operands whose channel counts are neither equal nor broadcastable (one of them 1).
    #[error("channel mismatch: {0} vs {1} channels (one side must have 1, or both the same)")]
    Channels(usize, usize),
    /// A value that is NaN or infinite.
    #[error("non-finite value: {0}")]
    NonFinite(String),
    /// A covariance that is not symmetric positive definite.
    #[error("lobe {index}: covariance is not symmetric positive definite ({why})")]
    NotSpd {
        /// Index of the offending lobe in its mixture.
        index: usize,
        /// What the check found.
        why: String,
    },
    /// A command-line or API argument that makes no sense.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A malformed file.
    #[error("{0}")]
    Format(String),
    /// An I/O failure.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// Any of the above, located in a file.
    #[error("{}: {source}", path.display())]
    InFile {
        /// The file the problem was found in.
        path: PathBuf,
        /// The problem.
        source: Box<GiloError>,
    },
}

impl GiloError {
    /// Wraps this error with the path of the file it came from.
    pub fn in_file(self, path: impl Into<PathBuf>) -> GiloError {
        match self {
            already @ GiloError::InFile { .. } => already,
            other => GiloError::InFile { path: path.into(), source: Box::new(other) },
        }
    }
}

/// Result alias used across gilo.
pub type Result<T, E = GiloError> = std::result::Result<T, E>;
