//! Errors at the crate's boundaries (files and restored state).

use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub enum NnError {
    /// Reading or writing `path` failed.
    Io { path: String, message: String },
    /// The file is not valid (truncated, corrupt, or not a delayrl file).
    Corrupt { path: String, message: String },
    /// The file is valid but of another format version or element type.
    Format { path: String, message: String },
    /// A parameter (or optimiser state) does not match the model.
    Mismatch {
        name: String,
        expected: String,
        found: String,
    },
    /// Refusing to save NaN or ±inf (JSON cannot hold them).
    NonFinite { name: String },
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
