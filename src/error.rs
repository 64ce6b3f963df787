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
    /// The GPU backend was asked for and cannot do the work (no adapter, a device error).
    #[error("GPU backend: {0}")]
    Gpu(String),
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

    /// Exit code the CLI uses: 2 for bad input, settings or a GPU that cannot serve `--backend gpu`, 3 for output or internal failures.
    pub fn exit_code(&self) -> i32 {
        match self {
            BakeError::Input { .. } | BakeError::Setting(_) | BakeError::Gpu(_) => 2,
            BakeError::Output { .. } | BakeError::Internal(_) => 3,
        }
    }
}

pub type Result<T> = std::result::Result<T, BakeError>;

/// The message of a caught panic.
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_else(|| "unknown failure".into())
}

/// Runs a dependency's entry point, turning a panic inside it into `on_panic(message)`: some
/// malformed scenes (absurd size ratios, degenerate charts) make uvunwrap or obvhs panic.
pub fn guard<T>(f: impl FnOnce() -> Result<T>, on_panic: impl FnOnce(String) -> BakeError) -> Result<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|p| Err(on_panic(panic_message(&*p))))
}
