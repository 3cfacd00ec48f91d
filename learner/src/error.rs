//! Errors the learner expects: checkpoints that do not fit.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// A checkpoint tensor whose shape differs from the network's.
    #[error("checkpoint {file}: tensor `{tensor}` has shape {found:?}, the network needs {expected:?}")]
    Shape { file: PathBuf, tensor: String, expected: Vec<usize>, found: Vec<usize> },
    #[error("checkpoint {file}: tensor `{tensor}` is missing")]
    Missing { file: PathBuf, tensor: String },
    #[error("checkpoint {file}: {message}")]
    Checkpoint { file: PathBuf, message: String },
    /// A loss or gradient with a NaN or an infinity: the step was not taken.
    #[error("not finite: {0} (the step was not taken)")]
    NonFinite(String),
    #[error("weights blob: {0}")]
    Weights(String),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

pub(crate) type Result<T> = std::result::Result<T, LearnerError>;
