//! Typed errors of the trainer: configuration, data shape, device, checkpoint and I/O failures.

use std::path::PathBuf;

/// Everything that can go wrong while configuring, training or evaluating a planner.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The YAML config could not be parsed (unknown key, bad type or value).
    #[error("config {path}: {message}")]
    Config {
        /// File (or `<string>`) the config came from.
        path: String,
        /// Parser or validation message naming the key.
        message: String,
    },
    /// A batch does not fit the model configuration.
    #[error("batch does not fit the model: {0}")]
    BatchShape(String),
    /// The requested device is not available in this build or on this machine.
    #[error("device: {0}")]
    Device(String),
    /// A checkpoint could not be written or read.
    #[error("checkpoint {path}: {message}")]
    Checkpoint {
        /// Checkpoint file or folder.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// File-system failure with the path involved.
    #[error("{path}: {source}")]
    Io {
        /// File or folder.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The data source failed to deliver a batch.
    #[error("data: {0}")]
    Data(String),
    /// Training produced a non-finite loss.
    #[error("non-finite {what} at step {step}")]
    NonFinite {
        /// Which loss.
        what: String,
        /// Global step.
        step: u64,
    },
}

impl TrainError {
    /// Wraps an I/O error with its path.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// A checkpoint error with its path.
    pub fn ckpt(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        Self::Checkpoint {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

/// Result alias of the crate.
pub type Result<T, E = TrainError> = std::result::Result<T, E>;
