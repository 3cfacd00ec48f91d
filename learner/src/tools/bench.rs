//! `learner bench`: combined updates per second (both phases' SAC updates plus the ICM update,
//! each on its own batch) for a config, on random data, as one JSON line.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::algo::agent::Agent;
use crate::algo::sac::Batch;
use crate::config::Config;
use crate::error::Result;
use tgpo_proto::host::peak_rss_bytes;

/// Observation and action sizes of the jumping task (docs/METHOD.md §3, §4).
pub use tgpo_proto::{ACT_DIM, OBS_DIM};

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub(crate) updates_per_s: f64,
    pub(crate) seconds_per_update: f64,
    pub(crate) updates: u64,
    pub(crate) hidden: Vec<usize>,
    pub(crate) batch_size: usize,
    pub(crate) critic_layer_norm: bool,
    pub(crate) icm: bool,
    pub(crate) threads: usize,
    pub(crate) peak_rss_bytes: u64,
}

/// A random batch of the task's shapes.
pub fn random_batch(rng: &mut ChaCha8Rng, n: usize) -> Result<Batch> {
    let mut v = |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let (obs, action, reward, next_obs) = (v(n * OBS_DIM), v(n * ACT_DIM), v(n), v(n * OBS_DIM));
    let terminal: Vec<bool> = (0..n).map(|i| i % 50 == 0).collect();
    Batch::from_slices(&obs, &action, &reward, &next_obs, &terminal, &candle_core::Device::Cpu)
}

/// Runs `warmup` updates, then updates for about `seconds`.
pub fn run(cfg: &Config, seconds: f64, warmup: usize) -> Result<BenchReport> {
    let mut agent = Agent::new(cfg, 0)?;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let b = cfg.sac.batch_size;
    let batches = [random_batch(&mut rng, b)?, random_batch(&mut rng, b)?, random_batch(&mut rng, b)?];
    for i in 0..warmup {
        agent.update(&batches[i % 3], &batches[(i + 1) % 3])?;
    }
    let start = Instant::now();
    let mut n = 0u64;
    while n == 0 || start.elapsed().as_secs_f64() < seconds {
        let i = n as usize;
        agent.update(&batches[i % 3], &batches[(i + 1) % 3])?;
        n += 1;
    }
    let secs = start.elapsed().as_secs_f64();
    Ok(BenchReport {
        updates_per_s: n as f64 / secs,
        seconds_per_update: secs / n as f64,
        updates: n,
        hidden: cfg.sac.hidden.clone(),
        batch_size: b,
        critic_layer_norm: cfg.sac.critic_layer_norm,
        icm: cfg.icm.enabled,
        threads: crate::algo::kernels::num_threads(),
        peak_rss_bytes: peak_rss_bytes(),
    })
}
