//! The one error type of the `deform` crate.

use std::path::PathBuf;

/// Everything that can go wrong in `deform`. Variants that concern a file carry its
/// path and say which field was wrong and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum DeformError {
    /// An I/O failure on a named file.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is not what was expected.
    #[error("{path}: field `{field}`: {problem}")]
    BadFile {
        path: PathBuf,
        field: String,
        problem: String,
    },
    /// Input that is well-formed but unusable (empty volume, degenerate geometry, ...).
    #[error("{0}")]
    Invalid(String),
    /// A failure of the elastic fit (degenerate landmarks, bad θ, NaN input, ...).
    #[error(transparent)]
    Fit(#[from] crate::fit::FitError),
}

impl DeformError {
    /// Shorthand for [`DeformError::BadFile`].
    pub fn bad_file(
        path: impl Into<PathBuf>,
        field: impl Into<String>,
        problem: impl Into<String>,
    ) -> Self {
        DeformError::BadFile {
            path: path.into(),
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// Shorthand for [`DeformError::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DeformError::Io {
            path: path.into(),
            source,
        }
    }
}

/// A failed atomic write (making the temporary file, renaming it onto the target) is
/// an I/O failure on the target.
impl From<pinna_util::AtomicWriteError> for DeformError {
    fn from(e: pinna_util::AtomicWriteError) -> Self {
        DeformError::Io {
            path: e.path,
            source: e.source,
        }
    }
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, DeformError>;
