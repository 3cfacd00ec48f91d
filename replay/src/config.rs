//! The `[replay]` table of a tgpo config file. Other tables belong to the environment and the
//! learner and are left to them; unknown keys inside `[replay]` are errors naming file and key.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ReplayError, Result};
use crate::rate_limiter::RateLimiter;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// Rows per phase table; beyond it the oldest row goes (FIFO). 1..=100,000,000.
    /// Default 1,000,000 (SPEC §7). A row is 256 bytes.
    pub capacity: usize,
    /// Rows a table must hold before it is sampled, 0..=capacity. Default 1,000.
    pub min_size_to_sample: u64,
    /// Sampled rows per inserted row the rate limiter holds, e.g. batch × updates per
    /// transition; 0 = no ratio (sampling only waits for `min_size_to_sample`). Default 0.
    pub samples_per_insert: f64,
    /// The limiter's tolerance in sampled rows, ≥ max(1, samples_per_insert) and ≥ the largest
    /// sample batch. Default 100,000.
    pub error_buffer: f64,
    /// gRPC address of the standalone server (`replay serve`). Default 127.0.0.1:50052.
    pub addr: String,
    /// iceoryx2 service name for same-host actors. Default "tgpo/replay".
    pub shm_service: String,
    /// Checkpoint file: restored at start when it exists, written on schedule, on request and on
    /// shutdown. Default none.
    pub checkpoint: Option<PathBuf>,
    /// Seconds between scheduled checkpoints; 0 = none. Default 300.
    pub checkpoint_every_s: f64,
    /// Largest gRPC message accepted, bytes, 1 KiB..=1 GiB. Default 64 MiB (~250,000 transitions).
    pub max_message_bytes: usize,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            capacity: 1_000_000,
            min_size_to_sample: 1_000,
            samples_per_insert: 0.0,
            error_buffer: 100_000.0,
            addr: "127.0.0.1:50052".into(),
            shm_service: "tgpo/replay".into(),
            checkpoint: None,
            checkpoint_every_s: 300.0,
            max_message_bytes: 64 << 20,
        }
    }
}

impl ReplayConfig {
    /// Reads the `[replay]` table of a TOML file (all defaults when it has none).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ReplayError::Config { file: path.into(), message: e.to_string() })?;
        Self::from_toml(&text, path)
    }

    pub fn from_toml(text: &str, file: &Path) -> Result<Self> {
        let err = |message: String| ReplayError::Config { file: file.into(), message };
        let mut doc: toml::Table = toml::from_str(text).map_err(|e: toml::de::Error| err(e.to_string()))?;
        let cfg: Self = match doc.remove("replay") {
            None => Self::default(),
            Some(v) => v.try_into().map_err(|e: toml::de::Error| err(format!("[replay]: {e}")))?,
        };
        cfg.validate().map_err(|m| err(format!("[replay]: {m}")))?;
        Ok(cfg)
    }

    /// Every value in range, and a rate limiter that cannot deadlock.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(1..=100_000_000).contains(&self.capacity) {
            return Err(format!("`capacity` = {} is out of range (1..=100000000)", self.capacity));
        }
        if self.min_size_to_sample > self.capacity as u64 {
            return Err(format!(
                "`min_size_to_sample` = {} is larger than `capacity` = {}: sampling would never start",
                self.min_size_to_sample, self.capacity
            ));
        }
        if !(self.samples_per_insert.is_finite() && self.samples_per_insert >= 0.0) {
            return Err(format!("`samples_per_insert` = {} must be ≥ 0", self.samples_per_insert));
        }
        if !(1024..=1 << 30).contains(&self.max_message_bytes) {
            return Err(format!(
                "`max_message_bytes` = {} is out of range (1024..=2^30)",
                self.max_message_bytes
            ));
        }
        let every = self.checkpoint_every_s;
        if !(every == 0.0 || (1.0..=1e7).contains(&every)) {
            return Err(format!("`checkpoint_every_s` = {every} is out of range (0 = off, or 1..=1e7)"));
        }
        if self.addr.parse::<std::net::SocketAddr>().is_err() {
            return Err(format!("`addr` = {:?} is not a socket address such as 127.0.0.1:50052", self.addr));
        }
        self.rate_limiter().map_err(|e| format!("{e} (`samples_per_insert`, `error_buffer`)"))?;
        Ok(())
    }

    /// The limiter these values describe.
    pub fn rate_limiter(&self) -> Result<RateLimiter> {
        if self.samples_per_insert == 0.0 {
            Ok(RateLimiter::min_size(self.min_size_to_sample))
        } else {
            RateLimiter::sample_to_insert_ratio(
                self.samples_per_insert,
                self.min_size_to_sample,
                self.error_buffer,
            )
        }
    }
}
