//! The crate's one error type: simulated apps that cannot be loaded or changed, devices
//! that stay broken, run files that cannot be written or read back.

use std::path::PathBuf;

use crate::device::DeviceError;

/// Everything that can go wrong in this crate: loading, checking or changing a simulated
/// app, and ending an exploration run early.
///
/// Transient device trouble never reaches this type: the explorer retries and recovers.
/// What does reach it says what failed and where (the step, the file and line/column, the
/// screen, the field, the position in a fault specification).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExploreError {
    /// The device failed fatally (gone, app cannot be started) and did not come back.
    #[error("step {step}: the device failed and did not recover: {source}")]
    Device {
        /// Step count when the run gave up.
        step: u64,
        /// The last device error.
        source: DeviceError,
    },
    /// Reading or writing a run file (checkpoint, graph, curve, log) failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A checkpoint or run file is malformed, of an unknown `format_version`, or does
    /// not belong to this run.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What was wrong, with the field.
        message: String,
    },
    /// Deduplication failed (the visual judge could not read a screenshot).
    #[error("screen dedup failed: {0}")]
    Graph(String),
    /// A run setting is out of range (zero budget, unknown policy name).
    #[error("invalid exploration setting: {0}")]
    Setting(String),
    /// A simulated app's `app.json` (or a drift log) is not valid JSON or has a bad
    /// field.
    #[error("{origin}: {message}")]
    App {
        /// The file (or `<memory>`) the text came from.
        origin: String,
        /// What was wrong, with the line/column or the screen and field.
        message: String,
    },
    /// A simulated app is well-formed JSON but inconsistent (a target screen that does
    /// not exist, a duplicated screen id, an unknown activity).
    #[error("{origin}: screen {screen:?}: {message}")]
    InvalidApp {
        /// The file (or `<memory>`).
        origin: String,
        /// The screen the problem is on.
        screen: String,
        /// What was wrong.
        message: String,
    },
    /// A `KIND=RATE[,KIND=RATE...]` fault specification is malformed.
    #[error("fault specification {spec:?}, at character {position}: {message}")]
    FaultSpec {
        /// The whole specification as given.
        spec: String,
        /// 1-based character position of the bad item.
        position: usize,
        /// What was wrong and what is accepted.
        message: String,
    },
    /// A generator or drift parameter is out of range.
    #[error("{0}")]
    Parameter(String),
    /// A run stopped on a fatal error after saving what it found (`checkpoint.json`,
    /// `graph.json`, `curve.csv`, `events.jsonl`) into `dir`, to resume from.
    #[error(
        "{error}; the run so far ({steps} steps) is saved in {}: continue it with `sage explore --resume {}`",
        dir.display(),
        dir.display()
    )]
    Stopped {
        /// Steps done when the run stopped.
        steps: u64,
        /// The run folder holding the checkpoint.
        dir: PathBuf,
        /// Why it stopped.
        error: Box<ExploreError>,
    },
}

/// `Result` with [`ExploreError`].
pub type ExploreResult<T> = std::result::Result<T, ExploreError>;

impl ExploreError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ExploreError::Io {
            path: path.into(),
            source,
        }
    }
}
