//! An early look at the real task: the jumping environment and the two-phase SAC in one
//! process, no service. Prints the jump height z_i and displacement x_i by block of episodes
//! and writes every episode's summary to `OUT/episodes.csv`.
//!
//! cargo run --release -p tgpo-learner --example early_jump -- --episodes 3000 --out runs/early

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use candle_core::{Device, Tensor};
use clap::Parser;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tgpo_actor::sim::robot::RobotModel;
use tgpo_actor::sim::spaces::{Action, Observation};
use tgpo_actor::task::env::{JumpEnv, Phase as EnvPhase, Transition};
use tgpo_learner::algo::agent::Agent;
use tgpo_learner::algo::nn::normal;
use tgpo_learner::algo::sac::Batch;
use tgpo_proto::config::Config;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
struct Args {
    #[arg(long, default_value_t = 2000)]
    episodes: usize,
    /// Episodes of uniform random actions before the policies act.
    #[arg(long, default_value_t = 50)]
    warmup: usize,
    /// Updates of each phase's SAC per transition of that phase once training starts.
    #[arg(long, default_value_t = 0.5)]
    updates_per_step: f64,
    /// Hidden width (two layers) of every network; default: the config's.
    #[arg(long)]
    hidden: Option<usize>,
    /// Batch size; default: the config's.
    #[arg(long)]
    batch: Option<usize>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Environment config (the defaults when omitted).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, default_value = "runs/early")]
    out: PathBuf,
    /// Print a line every this many episodes.
    #[arg(long, default_value_t = 100)]
    every: usize,
}

/// (z_i, x_i, lifted off, landed, take-off return) of one episode.
type BlockRow = (f32, f32, bool, bool, f32);

/// A FIFO ring of one phase's transitions, observations scaled for the networks.
struct Table {
    rows: Vec<Transition>,
    next: usize,
    cap: usize,
}

impl Table {
    fn new(cap: usize) -> Self {
        Self { rows: Vec::new(), next: 0, cap }
    }

    fn push(&mut self, t: Transition) {
        if self.rows.len() < self.cap {
            self.rows.push(t);
        } else {
            self.rows[self.next] = t;
        }
        self.next = (self.next + 1) % self.cap;
    }

    fn sample(&self, n: usize, rng: &mut ChaCha8Rng, dev: &Device) -> Option<Batch> {
        if self.rows.len() < n {
            return None;
        }
        let (mut o, mut a, mut r, mut o2, mut d) = (vec![], vec![], vec![], vec![], vec![]);
        for _ in 0..n {
            let t = &self.rows[rng.random_range(0..self.rows.len())];
            o.extend(Observation::from_array(&t.obs).scaled());
            a.extend(t.action);
            r.push(t.reward);
            o2.extend(Observation::from_array(&t.next_obs).scaled());
            d.push(t.terminal);
        }
        Batch::from_slices(&o, &a, &r, &o2, &d, dev).ok()
    }
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut cfg = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
    let mut env = JumpEnv::new(&cfg, model, false);
    if let Some(h) = args.hidden {
        cfg.sac.hidden = vec![h, h];
        cfg.icm.hidden = vec![h, h];
    }
    if let Some(b) = args.batch {
        cfg.sac.batch_size = b;
    }
    let batch = cfg.sac.batch_size;
    let mut agent = Agent::new(&cfg, args.seed)?;
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ 0x5eed);
    let (mut tf, mut fl) = (Table::new(1_000_000), Table::new(1_000_000));
    std::fs::create_dir_all(&args.out)?;
    let mut csv = std::io::BufWriter::new(std::fs::File::create(args.out.join("episodes.csv"))?);
    writeln!(csv, "episode,steps,x_i,z_i,lifted,landed,return_take_off,return_flight_landing,lambda,factor,updates,seconds")?;
    println!(
        "episodes | mean z_i | max z_i | mean x_i | lift-off % | landed % | take-off return | updates | s | Q, entropy: take-off; flight-landing"
    );
    let start = Instant::now();
    let mut credit = [0.0f64; 2];
    let mut block: Vec<BlockRow> = Vec::new();
    let mut q = [0f32; 4];
    for episode in 0..args.episodes {
        let mut obs = env.reset(args.seed * 1_000_003 + episode as u64);
        while let Some(phase) = env.phase() {
            let a: [f32; Action::DIM] = if episode < args.warmup {
                std::array::from_fn(|_| rng.random_range(-1.0..=1.0))
            } else {
                let o = Tensor::from_slice(&obs.scaled(), (1, Observation::DIM), &dev)?;
                let eps = normal(&mut rng, 1, Action::DIM, &dev)?;
                let sac = if phase == EnvPhase::TakeOff { &agent.take_off } else { &agent.flight_landing };
                let v = sac.actor.sample(&o, &eps)?.action.flatten_all()?.to_vec1::<f32>()?;
                std::array::from_fn(|i| v[i])
            };
            obs = env.step(&a).obs;
            if episode >= args.warmup {
                // Each phase's SAC gets `updates_per_step` updates per transition of its own
                // phase (as the replay's per-table pacing holds the service).
                let k = if phase == EnvPhase::TakeOff { 0 } else { 1 };
                credit[k] += args.updates_per_step;
                while credit.iter().any(|c| *c >= 1.0) {
                    let b_tf = if credit[0] >= 1.0 { tf.sample(batch, &mut rng, &dev) } else { None };
                    let b_fl = if credit[1] >= 1.0 { fl.sample(batch, &mut rng, &dev) } else { None };
                    for c in credit.iter_mut().filter(|c| **c >= 1.0) {
                        *c -= 1.0;
                    }
                    if b_tf.is_some() || b_fl.is_some() {
                        let m = agent.update_phases(b_tf.as_ref(), b_fl.as_ref())?;
                        if b_tf.is_some() {
                            q[0] = m.take_off.q_mean;
                            q[1] = m.take_off.entropy;
                        }
                        if b_fl.is_some() {
                            q[2] = m.flight_landing.q_mean;
                            q[3] = m.flight_landing.entropy;
                        }
                    }
                }
            }
        }
        let ep = env.take_episode().expect("the episode is over");
        let s = &ep.summary;
        for t in ep.take_off {
            tf.push(t);
        }
        for t in ep.flight_landing {
            fl.push(t);
        }
        writeln!(
            csv,
            "{episode},{},{},{},{},{},{},{},{},{},{},{:.1}",
            s.steps,
            s.jump[0],
            s.jump[1],
            s.lift_off.is_some() as u8,
            s.touch_down.is_some() as u8,
            s.return_take_off,
            s.return_flight_landing,
            s.lambda,
            s.take_off_factor,
            agent.updates,
            start.elapsed().as_secs_f64()
        )?;
        block.push((s.jump[1], s.jump[0], s.lift_off.is_some(), s.touch_down.is_some(), s.return_take_off));
        if block.len() == args.every {
            let n = block.len() as f32;
            let mean = |f: &dyn Fn(&BlockRow) -> f32| block.iter().map(f).sum::<f32>() / n;
            println!(
                "{:>8} | {:>8.3} | {:>7.3} | {:>8.3} | {:>10.0} | {:>8.0} | {:>15.2} | {:>7} | {:.0} | {:.1}, {:.1}; {:.1}, {:.1}",
                episode + 1,
                mean(&|b| b.0),
                block.iter().map(|b| b.0).fold(0.0, f32::max),
                mean(&|b| b.1),
                100.0 * mean(&|b| b.2 as u8 as f32),
                100.0 * mean(&|b| b.3 as u8 as f32),
                mean(&|b| b.4),
                agent.updates,
                start.elapsed().as_secs_f64(),
                q[0],
                q[1],
                q[2],
                q[3]
            );
            csv.flush()?;
            block.clear();
        }
    }
    Ok(())
}
