//! One error type for the whole pipeline. Every variant that comes from input names the file, so
//! the CLI can print a single line and exit with code 2.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum BakeError {
    /// The input scene is malformed, incomplete or unsupported.
    #[error("{}: {message}", path.display())]
    Input { path: PathBuf, message: String },
    /// A setting is impossible (zero resolution, padding larger than a page, ...).
    #[error("invalid setting: {0}")]
    Setting(String),
    /// Writing output failed.
    #[error("{}: {message}", path.display())]
    Output { path: PathBuf, message: String },
    /// A bug: an invariant the pipeline relies on did not hold.
    #[error("internal error: {0}")]
    Internal(String),
}

impl BakeError {
    pub fn input(path: &Path, message: impl Into<String>) -> Self {
        BakeError::Input {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    pub fn output(path: &Path, err: impl std::fmt::Display) -> Self {
        BakeError::Output {
            path: path.to_path_buf(),
            message: err.to_string(),
        }
    }

    pub fn setting(message: impl Into<String>) -> Self {
        BakeError::Setting(message.into())
    }

    /// Exit code the CLI uses: 2 for bad input or settings, 3 for output or internal failures.
    pub fn exit_code(&self) -> i32 {
        match self {
            BakeError::Input { .. } | BakeError::Setting(_) => 2,
            BakeError::Output { .. } | BakeError::Internal(_) => 3,
        }
    }
}

pub type Result<T> = std::result::Result<T, BakeError>;
