use std::path::PathBuf;

/// Everything a reader can report. The variants tell a bad file from an unsupported feature from
/// a limit, and every file-related variant names the file (and the header field where one applies).
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The operating system refused a read or open.
    #[error("{path}: {source}")]
    Io {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A header field is missing, malformed or inconsistent.
    #[error("{path}: header field `{field}`: {message}")]
    BadField {
        /// The file involved.
        path: PathBuf,
        /// The header field at fault.
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// The file is malformed in a way not tied to one header field (truncated data, bad stream).
    #[error("{path}: {message}")]
    Malformed {
        /// The file involved.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The file is valid but uses a feature this reader does not support.
    #[error("{path}: unsupported: {feature}")]
    Unsupported {
        /// The file involved.
        path: PathBuf,
        /// The feature.
        feature: String,
    },
    /// The file claims a size beyond the limits in [`crate::limits`].
    #[error("{path}: {message}")]
    Limit {
        /// The file involved.
        path: PathBuf,
        /// Which limit, and the claimed size.
        message: String,
    },
    /// The data is corrupt: a checksum does not match.
    #[error("{path}: corrupt: {message}")]
    Corrupt {
        /// The file involved.
        path: PathBuf,
        /// What failed to check out.
        message: String,
    },
    /// A caller passed an impossible request (range outside the volume, wrong buffer size).
    #[error("bad read request: {0}")]
    BadRequest(String),
    /// A forward-only reader was asked for slices out of order.
    #[error(
        "slices must be read in ascending contiguous order: expected z={expected}, got z={got}"
    )]
    OutOfOrder {
        /// The next slice the reader can deliver.
        expected: u64,
        /// The slice asked for.
        got: u64,
    },
    /// Options given by the user are inconsistent with the input.
    #[error("{0}")]
    InvalidOption(String),
    /// Flags that do not apply to this kind of input, or that it needs and lacks (raw input
    /// without `--dims`/`--type`, `--timestep` on a 3D format): a usage error, exit 2 at the CLI.
    #[error("{0}")]
    Usage(String),
}

impl SourceError {
    /// Builds an [`SourceError::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SourceError::Io {
            path: path.into(),
            source,
        }
    }

    /// Builds a [`SourceError::BadField`].
    pub fn field(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        SourceError::BadField {
            path: path.into(),
            field: field.into(),
            message: message.into(),
        }
    }

    /// Builds a [`SourceError::Malformed`].
    pub fn malformed(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        SourceError::Malformed {
            path: path.into(),
            message: message.into(),
        }
    }

    /// Builds a [`SourceError::Unsupported`].
    pub fn unsupported(path: impl Into<PathBuf>, feature: impl Into<String>) -> Self {
        SourceError::Unsupported {
            path: path.into(),
            feature: feature.into(),
        }
    }
}
