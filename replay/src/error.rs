//! Errors the replay service expects and handles.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum ReplayError {
    /// The rate limiter did not admit the call in time. `stored` rows of the insert went in.
    #[error("table `{table}`: insert timed out waiting for the rate limiter ({stored} rows stored)")]
    InsertTimeout { table: String, stored: usize },
    #[error("table `{table}`: sample timed out waiting for the rate limiter (size {size})")]
    SampleTimeout { table: String, size: usize },
    /// The table was closed; `stored` rows of an insert went in before.
    #[error("table `{table}` is closed ({stored} rows stored)")]
    Closed { table: String, stored: usize },
    #[error(
        "table `{table}`: a batch of {requested} is larger than the limiter's error buffer allows ({max})"
    )]
    BatchTooLarge { table: String, requested: usize, max: usize },
    #[error("rate limiter: {0}")]
    Limiter(String),
    #[error("{file}: {message}")]
    Config { file: PathBuf, message: String },
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: PathBuf, message: String },
    #[error("shared memory (iceoryx2) service `{service}`: {message}")]
    Shm { service: String, message: String },
}

impl From<tgpo_proto::shm::ShmError> for ReplayError {
    fn from(e: tgpo_proto::shm::ShmError) -> Self {
        ReplayError::Shm { service: e.service, message: e.message }
    }
}

impl From<tgpo_proto::config::ConfigError> for ReplayError {
    fn from(e: tgpo_proto::config::ConfigError) -> Self {
        ReplayError::Config { file: e.file.clone(), message: e.to_string() }
    }
}

pub type Result<T, E = ReplayError> = std::result::Result<T, E>;
