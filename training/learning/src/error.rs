//! Errors of training, checkpoints, export and plotting.

use std::path::PathBuf;

/// Why a training run, a checkpoint, an export or a plot failed.
#[derive(Debug, thiserror::Error)]
#[allow(missing_docs)] // The messages say what each variant and field is.
pub enum TrainError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error("{path}: burn record: {message}")]
    Record { path: PathBuf, message: String },
    #[error("configuration field `{field}` = {value}: {reason}")]
    Config {
        field: &'static str,
        value: String,
        reason: String,
    },
    #[error("environment: {0}")]
    Env(#[from] orl_skill_envs::EnvError),
    #[error("ONNX export of {what}: {message}")]
    Export { what: &'static str, message: String },
    #[error("plot {path}: {message}")]
    Plot { path: PathBuf, message: String },
    #[error("training diverged at step {step}: {what} is not finite")]
    Diverged { step: u64, what: &'static str },
    #[error("data set: {0}")]
    Data(String),
}

impl TrainError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// A malformed file.
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self::Format {
            path: path.into(),
            message: message.into(),
        }
    }

    /// A burn record that could not be written or applied.
    pub fn record(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        Self::Record {
            path: path.into(),
            message: message.to_string(),
        }
    }

    /// A configuration value out of range.
    pub fn config(field: &'static str, value: impl std::fmt::Display, reason: &str) -> Self {
        Self::Config {
            field,
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

impl From<orl_plot::PlotError> for TrainError {
    fn from(e: orl_plot::PlotError) -> Self {
        TrainError::Plot {
            path: e.path,
            message: e.message,
        }
    }
}
