//! `actor bench`: environment speed on one core under random actions, as one JSON line.

use std::sync::Arc;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::config::Config;
use crate::sim::robot::RobotModel;
use crate::sim::spaces::Action;
use crate::task::env::JumpEnv;

/// The figures `actor bench` prints.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub(crate) physics_steps_per_s: f64,
    pub(crate) env_steps_per_s: f64,
    pub(crate) episodes_per_s: f64,
    pub(crate) resets_per_s: f64,
    pub(crate) env_steps: u64,
    pub(crate) episodes: u64,
    pub(crate) seconds: f64,
    pub(crate) substeps: usize,
    pub(crate) solver_iterations: usize,
    pub(crate) pgs_iterations: usize,
    pub(crate) peak_rss_bytes: u64,
}

/// Steps one environment with uniform random actions for about `seconds`, on the nominal
/// model (`perturb.train` off: the same robot and ground as the MuJoCo baselines, run to run).
pub fn run(cfg: &Config, model: Arc<RobotModel>, seconds: f64, seed: u64) -> BenchReport {
    let mut cfg = cfg.clone();
    cfg.perturb.train = false;
    let mut env = JumpEnv::new(&cfg, model, false);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut steps, mut episodes) = (0u64, 0u64);
    let mut reset_time = 0.0;
    let start = Instant::now();
    env.reset(seed);
    while start.elapsed().as_secs_f64() < seconds {
        let a: [f32; Action::DIM] = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
        steps += 1;
        if env.step(&a).done {
            episodes += 1;
            let _ = env.take_episode();
            let r = Instant::now();
            env.reset(seed + episodes);
            reset_time += r.elapsed().as_secs_f64();
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let substeps = cfg.sim.substeps();
    BenchReport {
        physics_steps_per_s: (steps * substeps as u64) as f64 / secs,
        env_steps_per_s: steps as f64 / secs,
        episodes_per_s: episodes as f64 / secs,
        resets_per_s: if reset_time > 0.0 { episodes as f64 / reset_time } else { 0.0 },
        env_steps: steps,
        episodes,
        seconds: secs,
        substeps,
        solver_iterations: cfg.sim.solver_iterations,
        pgs_iterations: cfg.sim.pgs_iterations,
        peak_rss_bytes: peak_rss_bytes(),
    }
}

use tgpo_proto::host::peak_rss_bytes;
