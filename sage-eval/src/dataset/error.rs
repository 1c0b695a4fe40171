//! Error constructors of dataset building, export and import, on the crate's one error
//! type [`EvalError`]: each names the file, record, field, task or path concerned.

use std::path::{Path, PathBuf};

use crate::error::EvalError;

/// `Result` of dataset functions (the crate's [`EvalError`]).
pub type DatasetResult<T> = std::result::Result<T, EvalError>;

/// Reading or writing `path` failed.
pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> EvalError {
    EvalError::io(path, source)
}

/// Record `record` (1-based line or list position; 0 = the whole file) of `path` is bad.
pub(crate) fn record(path: &Path, record: usize, message: impl Into<String>) -> EvalError {
    EvalError::Record {
        path: path.to_path_buf(),
        line: record,
        message: message.into(),
    }
}

/// A prior or episode of `task` does not fit the graph or the other records.
pub(crate) fn task(task: &str, message: impl std::fmt::Display) -> EvalError {
    EvalError::Task {
        task: task.to_string(),
        message: message.to_string(),
    }
}

/// A path would leave its folder, is absolute, or is a link.
pub(crate) fn unsafe_path(path: &str, reason: impl std::fmt::Display) -> EvalError {
    EvalError::UnsafePath {
        path: path.to_string(),
        reason: reason.to_string(),
    }
}

/// An image could not be read, resized or written.
pub(crate) fn image(path: &Path, message: impl std::fmt::Display) -> EvalError {
    EvalError::Image {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// The settings are inconsistent.
pub(crate) fn config(message: impl std::fmt::Display) -> EvalError {
    EvalError::Settings {
        message: message.to_string(),
    }
}
