use std::path::PathBuf;

/// Every way user input can be wrong. Messages name the file, line or field and what was
/// expected, so that the CLI can print them as one line.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// A line of a text file does not parse.
    #[error("{path}:{line}: {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The line, from 1.
        line: usize,
        /// What was expected.
        msg: String,
    },
    /// A file's contents are not what its format expects.
    #[error("{path}: {msg}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// A data spec (`FORMAT:PATH?options`) is malformed.
    #[error("data spec `{spec}`: {msg}")]
    Spec {
        /// The spec as written.
        spec: String,
        /// What is wrong and what was expected.
        msg: String,
    },
    /// Anything else that is asked but cannot be done.
    #[error("{0}")]
    Invalid(String),
}

/// `Result` with [`DataError`] as its default error.
pub type Result<T, E = DataError> = std::result::Result<T, E>;

impl DataError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DataError::Io { path: path.into(), source }
    }
    /// A parse error at `path`'s `line`.
    pub fn parse(path: impl Into<PathBuf>, line: usize, msg: impl Into<String>) -> Self {
        DataError::Parse { path: path.into(), line, msg: msg.into() }
    }
    /// A format error in `path`.
    pub fn format(path: impl Into<PathBuf>, msg: impl Into<String>) -> Self {
        DataError::Format { path: path.into(), msg: msg.into() }
    }
    /// Any other refused request.
    pub fn invalid(msg: impl Into<String>) -> Self {
        DataError::Invalid(msg.into())
    }
}
