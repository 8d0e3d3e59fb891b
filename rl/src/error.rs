//! The rl crate's error: what went wrong, in one line a user can act on.

use std::fmt;
use std::path::Path;

use envs::EnvError;
use nn::NnError;

/// Everything that can fail in the rl crate; `Display` gives the one line shown to the user.
#[derive(Debug)]
pub enum RlError {
    /// An environment failed to build, reset or step (bad spec, wrong action).
    Env(EnvError),
    /// A tensor, layer, optimiser or safetensors file failed (shape mismatch, bad file, ...).
    Nn(NnError),
    /// A bad run configuration (unknown key, value out of range, wrong action space, ...).
    Config(String),
    /// Reading or writing a file failed.
    Io {
        /// The file's path, as displayed.
        path: String,
        /// The OS error's message.
        message: String,
    },
    /// A checkpoint cannot be used (corrupt, truncated, or of another run).
    Checkpoint {
        /// The checkpoint file's path, as displayed.
        path: String,
        /// What is wrong with it.
        message: String,
    },
}

impl RlError {
    /// An [`RlError::Io`] naming `path` and the OS error `e`.
    pub fn io(path: &Path, e: std::io::Error) -> Self {
        RlError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }
    /// An [`RlError::Config`] with `message`.
    pub fn config(message: impl Into<String>) -> Self {
        RlError::Config(message.into())
    }
}

impl fmt::Display for RlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RlError::Env(e) => write!(f, "{e}"),
            RlError::Nn(e) => write!(f, "{e}"),
            RlError::Config(m) => write!(f, "{m}"),
            RlError::Io { path, message } => write!(f, "{path}: {message}"),
            RlError::Checkpoint { path, message } => {
                write!(f, "checkpoint {path}: {message}")
            }
        }
    }
}

impl std::error::Error for RlError {}

impl From<EnvError> for RlError {
    fn from(e: EnvError) -> Self {
        RlError::Env(e)
    }
}
impl From<NnError> for RlError {
    fn from(e: NnError) -> Self {
        RlError::Nn(e)
    }
}
