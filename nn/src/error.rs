//! Errors at the crate's boundaries (files and restored state).

use std::fmt;

/// What can fail at the crate's boundaries: reading and writing files, and restoring saved
/// parameters or optimiser state into a model. Shape errors inside a step panic instead.
#[derive(Debug, Clone, PartialEq)]
pub enum NnError {
    /// Reading or writing `path` failed.
    Io {
        /// The file or folder concerned.
        path: String,
        /// What went wrong: the operating system's error, or why the path or data is unusable.
        message: String,
    },
    /// The file is not valid (truncated, corrupt, or not a delayrl file).
    Corrupt {
        /// The file concerned.
        path: String,
        /// The parser's account of what is wrong.
        message: String,
    },
    /// The file is valid but of another format version or element type.
    Format {
        /// The file concerned.
        path: String,
        /// Which format, version or element type the file has, and which was expected.
        message: String,
    },
    /// A parameter (or optimiser state) does not match the model.
    Mismatch {
        /// The parameter or state concerned, by dotted name (`critic1.layer0.weight`,
        /// `Adam state for layer0.bias`).
        name: String,
        /// What the model has there: a shape, a parameter name or a count.
        expected: String,
        /// What the file or the restored state holds instead.
        found: String,
    },
    /// Refusing to save NaN or ±inf (JSON cannot hold them).
    NonFinite {
        /// Dotted name of the parameter that holds NaN or ±inf.
        name: String,
    },
}

impl fmt::Display for NnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            NnError::Io { path, message } => write!(f, "{path}: {message}"),
            NnError::Corrupt { path, message } => {
                write!(f, "{path}: corrupt or truncated file: {message}")
            }
            NnError::Format { path, message } => write!(f, "{path}: {message}"),
            NnError::Mismatch {
                name,
                expected,
                found,
            } => {
                write!(f, "{name}: expected {expected}, found {found}")
            }
            NnError::NonFinite { name } => write!(f, "{name}: contains NaN or infinity, not saved"),
        }
    }
}

impl std::error::Error for NnError {}
