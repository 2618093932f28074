//! Error type of the runtime core.
//!
//! Every fallible constructor returns [`Error`]; the per-sample path has no
//! failure modes (see [`crate::filter::Filter::step`]).

use std::fmt;

/// What went wrong while building or driving a filter.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A design parameter is out of its domain; `name` is the JSON key.
    InvalidParameter {
        /// The offending parameter, as spelled in the JSON design.
        name: String,
        /// Why it was rejected, quoting the value.
        reason: String,
    },
    /// The JSON text could not be parsed.
    Json {
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// The `kind` field names no filter of this core.
    UnknownKind(String),
    /// The design was written by a newer format than this core reads.
    UnsupportedVersion(u64),
    /// Buffers passed to `step`/`process` have the wrong length.
    Shape(String),
}

impl Error {
    /// Shorthand for [`Error::InvalidParameter`].
    pub fn param(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidParameter { name: name.into(), reason: reason.into() }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter { name, reason } => write!(f, "parameter '{name}': {reason}"),
            Error::Json { line, column, message } => {
                write!(f, "JSON design, line {line}, column {column}: {message}")
            }
            Error::UnknownKind(k) => write!(f, "parameter 'kind': unknown filter kind {k:?}"),
            Error::UnsupportedVersion(v) => write!(
                f,
                "parameter 'format_version': {v} is newer than this core reads ({})",
                crate::spec::FORMAT_VERSION
            ),
            Error::Shape(msg) => write!(f, "shape mismatch: {msg}"),
        }
    }
}

impl std::error::Error for Error {}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, Error>;
