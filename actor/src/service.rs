//! `actor --learner-addr URL`: the training role. Registers with the learner, runs
//! environments with the current policies, streams each finished episode's transitions to the
//! replay ([`crate::sink`]) and reports the episodes. Stops when the learner ends the run or on
//! SIGINT/SIGTERM, after the episode in progress: its rows are delivered, the reports sent and
//! every answer from the replay awaited.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tgpo_proto::pb;
use tgpo_proto::policy::PolicySet;
use tgpo_proto::shm::ShmTransition;
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

use crate::config::Config;
use crate::env::{Episode, JumpEnv, Transition};
use crate::link::{LearnerLink, Role};
use crate::robot::RobotModel;
use crate::sink::{Delivery, ReplayAddress, TransportChoice};
use crate::spaces::{Action, Observation};
use crate::weights::{self, Policies};

#[derive(Debug, Clone)]
pub struct ActorOptions {
    pub learner_addr: String,
    pub envs: usize,
    pub transport: TransportChoice,
    /// Stop after this many episodes (0: when the learner says so).
    pub max_episodes: u64,
}

/// The wire row of an environment transition (observations scaled as the networks see them).
pub fn to_row(t: &Transition, ids: (u32, u32, u64), step: u32, policy_version: u64) -> ShmTransition {
    ShmTransition {
        obs: Observation::from_array(&t.obs).scaled(),
        action: t.action,
        reward: t.reward,
        terms: t.terms.to_array(),
        next_obs: Observation::from_array(&t.next_obs).scaled(),
        phase: pb::Phase::from(t.phase) as u32,
        terminal: t.terminal as u8,
        truncated: t.truncated as u8,
        actor_id: ids.0,
        env_id: ids.1,
        episode_id: ids.2,
        step,
        policy_version,
        ..Default::default()
    }
}

/// Both phases' rows of an episode, in order.
pub fn episode_rows(ep: &Episode, ids: (u32, u32, u64), policy_version: u64) -> Vec<ShmTransition> {
    ep.take_off
        .iter()
        .chain(&ep.flight_landing)
        .enumerate()
        .map(|(i, t)| to_row(t, ids, i as u32, policy_version))
        .collect()
}

pub fn report(ep: &Episode, env_id: u32, episode_id: u64, policy_version: u64) -> pb::EpisodeReport {
    let s = &ep.summary;
    pb::EpisodeReport {
        env_id,
        episode_id,
        seed: s.seed,
        steps: s.steps as u32,
        x_i: s.jump[0],
        z_i: s.jump[1],
        max_height: s.max_height,
        max_forward: s.max_forward,
        lifted_off: s.lift_off.is_some(),
        lift_off_pitch: s.lift_off.map_or(0.0, |l| l.pitch),
        touched_down: s.touch_down.is_some(),
        touch_down_pitch: s.touch_down.map_or(0.0, |t| t.pitch),
        lambda: s.lambda,
        take_off_factor: s.take_off_factor,
        return_take_off: s.return_take_off,
        return_flight_landing: s.return_flight_landing,
        policy_version,
        take_off_steps: ep.take_off.len() as u32,
        flight_landing_steps: ep.flight_landing.len() as u32,
    }
}

/// One training episode from `seed`. Version 0 is the untrained initialization: it acts
/// uniformly at random until the learner has trained (SAC's warm-up).
pub fn run_episode(
    env: &mut JumpEnv,
    policies: &PolicySet,
    seed: u64,
    rng: &mut ChaCha8Rng,
) -> anyhow::Result<Episode> {
    let mut obs = env.reset(seed);
    while let Some(phase) = env.phase() {
        let o = obs.scaled();
        let a: [f32; Action::DIM] = if policies.version == 0 {
            std::array::from_fn(|_| rng.random_range(-1.0..=1.0))
        } else {
            policies.get(phase).sample(&o, rng)
        };
        obs = env.step(&a).obs;
    }
    env.take_episode().context("a finished episode")
}

/// Episode reports not yet taken by the learner, sent every 0.5 s or 32 episodes; after a
/// failed report, the next waits 1 s, 2 s, … 8 s (each try may cost the loop its deadline).
struct Reports {
    pending: Vec<pb::EpisodeReport>,
    steps: u64,
    last: Instant,
    every: Duration,
}

const REPORT_EVERY: Duration = Duration::from_millis(500);

impl Reports {
    fn due(&self) -> bool {
        self.last.elapsed() > self.every || (self.pending.len() >= 32 && self.every == REPORT_EVERY)
    }

    /// Sends what is pending; true if the learner ends the run. A failed report keeps its
    /// episodes for the next (bounded: the oldest go first).
    fn send(&mut self, link: &mut LearnerLink, acting_version: u64, delivery: &Delivery) -> bool {
        let req = pb::ReportRequest {
            actor_id: link.actor_id(),
            acting_version,
            env_steps: self.steps,
            episodes: self.pending.clone(),
            transitions_acked: delivery.acked(),
            transport: delivery.transport().into(),
            transitions_lost_unacked: delivery.lost_unacked,
            transitions_dropped: delivery.dropped,
            transitions_buffered: delivery.buffered(),
            hostname: tgpo_proto::host::hostname(),
            pid: std::process::id(),
            evaluator: false,
        };
        match link.report(req) {
            Ok(r) => {
                self.pending.clear();
                self.steps = 0;
                self.last = Instant::now();
                self.every = REPORT_EVERY;
                r.stop
            }
            Err(s) => {
                self.last = Instant::now();
                self.every = (self.every * 2).clamp(Duration::from_secs(1), Duration::from_secs(8));
                warn!("report: {} (next try in {:?})", s.message(), self.every);
                if self.pending.len() > 1000 {
                    self.pending.drain(..self.pending.len() - 1000);
                }
                false
            }
        }
    }
}

pub fn run(opts: ActorOptions, cancel: CancellationToken) -> anyhow::Result<()> {
    let mut link = LearnerLink::connect(&opts.learner_addr, opts.envs, Role::Train, cancel.clone())?;
    let actor_id = link.actor_id();
    let addr = ReplayAddress::from_hello(&link.hello, link.same_host());
    let buffer = link.cfg.training.actor_buffer_episodes;
    let mut delivery = Delivery::connect(opts.transport, addr, actor_id, link.rt.handle().clone(), buffer)?;
    let first = link.first_policies()?;
    let source = weights::source(&link, delivery.transport() == "shm", first.stamp(), cancel.clone());
    let mut policies = Policies::new(first, source);
    info!(
        actor_id,
        transport = delivery.transport(),
        envs = opts.envs,
        version = policies.version(),
        "actor running"
    );

    let cfg: Config = link.cfg.clone();
    let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
    let mut envs: Vec<JumpEnv> =
        (0..opts.envs.max(1)).map(|_| JumpEnv::new(&cfg, model.clone(), false)).collect();
    let seed = link.hello.seed;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut episode_id = 0u64;
    let mut reports = Reports { pending: Vec::new(), steps: 0, last: Instant::now(), every: REPORT_EVERY };
    'run: loop {
        for (env_id, env) in envs.iter_mut().enumerate() {
            // Weights switch between episodes only.
            policies.refresh();
            let version = policies.version();
            let ep = run_episode(env, &policies.current, seed.wrapping_add(episode_id), &mut rng)?;
            delivery.deliver(episode_id, episode_rows(&ep, (actor_id, env_id as u32, episode_id), version));
            reports.steps += ep.summary.steps as u64;
            reports.pending.push(report(&ep, env_id as u32, episode_id, version));
            episode_id += 1;
            if cancel.is_cancelled() {
                info!(actor_id, episodes = episode_id, "signal: stopping after this episode");
                break 'run;
            }
        }
        let done = opts.max_episodes > 0 && episode_id >= opts.max_episodes;
        if (done || reports.due()) && reports.send(&mut link, policies.version(), &delivery) {
            info!(actor_id, episodes = episode_id, "the learner ends the run");
            break;
        }
        if done {
            break;
        }
    }
    delivery.flush();
    if !reports.pending.is_empty() || delivery.dropped > 0 {
        reports.send(&mut link, policies.version(), &delivery);
    }
    info!(
        actor_id,
        acked = delivery.acked(),
        lost_unacked = delivery.lost_unacked,
        dropped = delivery.dropped,
        "actor done"
    );
    Ok(())
}
