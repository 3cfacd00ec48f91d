//! The `[replay]` table: one FIFO table per phase and its rate limiter (Reverb's vocabulary).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{in_range, off_or_in_range, Invalid};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReplayConfig {
    /// Rows per phase table; beyond it the oldest row goes (FIFO). 1..=100,000,000.
    /// Default 1,000,000 (docs/METHOD.md §7). A row is 272 bytes.
    pub capacity: usize,
    /// Rows a table must hold before it is sampled, 0..=capacity. Default 1,000.
    pub min_size_to_sample: u64,
    /// Sampled rows per inserted row the rate limiter holds, per table (batch × updates per
    /// transition); 0 = no ratio (sampling only waits for `min_size_to_sample`). Default 0;
    /// `assets/configs/default.toml`: 32 (**[reading]**, docs/METHOD.md §7).
    pub samples_per_insert: f64,
    /// The limiter's tolerance in sampled rows, ≥ max(1, samples_per_insert) and ≥ the largest
    /// sample batch. Default 100,000.
    pub error_buffer: f64,
    /// gRPC address of the standalone server (`replay serve`). Default 127.0.0.1:50052.
    pub addr: String,
    /// iceoryx2 service name for same-host actors. Default "tgpo/replay".
    pub shm_service: String,
    /// Checkpoint file of a standalone server: restored at start when it exists, written on
    /// schedule, on request and on shutdown. Default none (the learner's embedded replay
    /// checkpoints into its run folder).
    pub checkpoint: Option<PathBuf>,
    /// Seconds between scheduled checkpoints; 0 = none, else 1..=1e7. Default 300.
    pub checkpoint_every_s: f64,
    /// Largest gRPC message accepted, bytes, 1 KiB..=1 GiB. Default 64 MiB (~250,000 transitions).
    pub max_message_bytes: usize,
    /// Largest magnitude a transition's value may have (obs, action, reward, terms); beyond
    /// it the transition is refused like a NaN. 1..=1e30; default 1e6.
    pub max_abs_value: f32,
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
            max_abs_value: 1e6,
        }
    }
}

/// Why a sample-to-insert ratio cannot work, if it cannot: `samples_per_insert` must be finite
/// and > 0, and (Reverb's rule) the band must fit one insert's worth, `error_buffer` ≥
/// max(1, samples_per_insert), or inserts and samples can block each other forever. The one
/// check, for the config and for `tgpo_replay::rate_limiter`.
pub fn ratio_problem(samples_per_insert: f64, error_buffer: f64) -> Option<String> {
    if !(samples_per_insert.is_finite() && samples_per_insert > 0.0) {
        return Some(format!("samples_per_insert must be finite and > 0 (got {samples_per_insert})"));
    }
    let floor = samples_per_insert.max(1.0);
    if !(error_buffer.is_finite() && error_buffer >= floor) {
        return Some(format!(
            "error_buffer must be at least max(1, samples_per_insert) = {floor} or inserts and samples \
             can block each other forever (got {error_buffer})"
        ));
    }
    None
}

impl ReplayConfig {
    /// Every value in range, and a rate limiter that cannot deadlock.
    pub fn validate(&self) -> Result<(), Invalid> {
        in_range("replay.capacity", self.capacity as f64, 1.0, 1e8)?;
        if self.min_size_to_sample > self.capacity as u64 {
            return Err(Invalid::new(
                "replay.min_size_to_sample",
                format!(
                    "{} is larger than capacity = {}: sampling would never start",
                    self.min_size_to_sample, self.capacity
                ),
            ));
        }
        in_range("replay.samples_per_insert", self.samples_per_insert, 0.0, f64::MAX)?;
        in_range("replay.max_message_bytes", self.max_message_bytes as f64, 1024.0, (1u64 << 30) as f64)?;
        in_range("replay.max_abs_value", self.max_abs_value, 1.0, 1e30)?;
        off_or_in_range("replay.checkpoint_every_s", self.checkpoint_every_s, 1.0, 1e7)?;
        if self.addr.parse::<std::net::SocketAddr>().is_err() {
            return Err(Invalid::new(
                "replay.addr",
                format!("{:?} is not a socket address such as 127.0.0.1:50052", self.addr),
            ));
        }
        if let Some(why) = (self.samples_per_insert > 0.0)
            .then(|| ratio_problem(self.samples_per_insert, self.error_buffer))
            .flatten()
        {
            return Err(Invalid::new("replay.error_buffer", why));
        }
        Ok(())
    }
}
