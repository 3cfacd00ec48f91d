//! Errors the environment expects and reports: bad configs and bad robot descriptions.

use std::path::PathBuf;

/// A configuration file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {file}: {source}")]
    Io { file: PathBuf, source: std::io::Error },
    /// Syntax errors, unknown keys and wrong types, with toml's line and column.
    #[error("invalid config {file}: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("invalid config {file}: `{key}` = {value} is out of range (allowed: {range})")]
    OutOfRange { file: PathBuf, key: String, value: String, range: String },
}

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
