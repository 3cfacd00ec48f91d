//! Errors the environment expects and reports: bad robot descriptions.

use std::path::PathBuf;

/// A robot description that cannot be loaded or lacks what the environment needs.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("cannot read robot description {file}: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    #[error("malformed robot description {file}: {message}")]
    Malformed { file: PathBuf, message: String },
    /// A required link or joint is missing or has the wrong form.
    #[error("robot description {file}: {element}: {message}")]
    Element { file: PathBuf, element: String, message: String },
}
