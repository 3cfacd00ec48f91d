//! `actor --learner-addr URL`: the training role. Registers with the learner, runs
//! environments with the current policies, streams each finished episode's transitions to the
//! replay ([`crate::role::sink`]) and reports the episodes (`crate::role::reporter`, on its own thread).
//! Stops when the learner ends the run or on SIGINT/SIGTERM, after the episode in progress: its
//! rows are delivered, the reports sent and every answer from the replay awaited.

use std::sync::Arc;

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tgpo_proto::pb;
use tgpo_proto::policy::PolicySet;
use tgpo_proto::shm::ShmTransition;
use tokio_util::sync::CancellationToken;
use tracing::info;

use crate::config::Config;
use crate::role::link::{LearnerLink, Role};
use crate::role::reporter::{Figures, Reporter};
use crate::role::sink::{Delivery, ReplayAddress};
use crate::role::weights::{self, Policies, WeightsFrom};
use crate::sim::robot::RobotModel;
use crate::sim::spaces::{Action, Observation};
use crate::task::env::{Episode, JumpEnv, Transition};
use tgpo_proto::transport::Transport;

#[derive(Debug, Clone)]
pub struct ActorOptions {
    pub learner_addr: String,
    pub envs: usize,
    pub transport: Transport,
    /// Stop after this many episodes (0: when the learner says so).
    pub max_episodes: u64,
    pub creds: tgpo_proto::net::ClientCreds,
    /// The x_d and z_d ranges this actor draws targets from (`--target`), instead of the run's.
    pub targets: Option<[[f32; 2]; 2]>,
    /// Where its weights come from (`--weights`).
    pub weights: WeightsFrom,
}

/// The wire row of an environment transition (observations scaled as the networks see them).
pub(crate) fn to_row(t: &Transition, ids: (u32, u32, u64), step: u32, policy_version: u64) -> ShmTransition {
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
pub(crate) fn episode_rows(ep: &Episode, ids: (u32, u32, u64), policy_version: u64) -> Vec<ShmTransition> {
    ep.take_off
        .iter()
        .chain(&ep.flight_landing)
        .enumerate()
        .map(|(i, t)| to_row(t, ids, i as u32, policy_version))
        .collect()
}

pub(crate) fn report(ep: &Episode, env_id: u32, episode_id: u64, policy_version: u64) -> pb::EpisodeReport {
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
        x_d: s.target[0],
        z_d: s.target[1],
    }
}

/// One training episode from `seed`. Version 0 is the untrained initialization: it acts
/// uniformly at random until the learner has trained (SAC's warm-up).
pub(crate) fn run_episode(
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

/// The learner's config with this actor's own target ranges (`--target`, docs/METHOD.md §10),
/// when it has them.
fn with_targets(mut cfg: Config, targets: Option<[[f32; 2]; 2]>) -> anyhow::Result<Config> {
    if let Some(ranges) = targets {
        anyhow::ensure!(
            cfg.task.target_conditioned,
            "--target: the learner's run is not target-conditioned (task.target_conditioned = false); its policies cannot see a target"
        );
        cfg.task.set_target_ranges(ranges);
        cfg.validate().map_err(|e| anyhow::anyhow!("--target: {}: {}", e.key, e.reason))?;
        info!(x_d = ?cfg.task.x_d_range, z_d = ?cfg.task.z_d_range, "targets of this actor");
    }
    Ok(cfg)
}

pub fn run(opts: ActorOptions, cancel: CancellationToken) -> anyhow::Result<()> {
    let link =
        LearnerLink::connect(&opts.learner_addr, opts.creds.clone(), opts.envs, Role::Train, cancel.clone())?;
    let actor_id = link.actor_id();
    let addr = ReplayAddress::from_hello(&link.hello, link.same_host(), link.creds.clone());
    let buffer = link.cfg.training.actor_buffer_episodes;
    let mut delivery = Delivery::connect(opts.transport, addr, actor_id, link.rt.handle().clone(), buffer)?;
    let first = link.first_policies()?;
    // By default weights over shared memory come from the learner's host only (transitions
    // may go over shared memory to a standalone replay on another host, e.g. a container
    // sharing its IPC); `--weights host` reads the host's channel wherever it is, which a relay
    // publishes off the learner's host.
    let (shm_weights, wait) = match opts.weights {
        WeightsFrom::Auto => (delivery.transport() == Some(Transport::Shm) && link.same_host(), false),
        WeightsFrom::Stream => (false, false),
        WeightsFrom::Host => (true, !link.same_host()),
    };
    let source = weights::source(&link, shm_weights, wait, first.stamp(), cancel.clone());
    let mut policies = Policies::new(first, source, &link.hello.run_id);
    info!(
        actor_id,
        transport = delivery.transport().map_or("none", Transport::name),
        envs = opts.envs,
        version = policies.version(),
        "actor running"
    );

    let cfg = with_targets(link.cfg.clone(), opts.targets)?;
    let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
    let mut envs: Vec<JumpEnv> =
        (0..opts.envs.max(1)).map(|_| JumpEnv::new(&cfg, model.clone(), false)).collect();
    let seed = link.hello.seed;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut episode_id = 0u64;
    let figures = |d: &Delivery, version: u64| Figures {
        acting_version: version,
        acked: d.acked(),
        lost_unacked: d.lost_unacked,
        dropped: d.dropped,
        buffered: d.buffered(),
        transport: d.transport(),
    };
    let reporter = Reporter::start(link);
    'run: loop {
        for (env_id, env) in envs.iter_mut().enumerate() {
            // Weights switch between episodes only.
            policies.refresh();
            let version = policies.version();
            let ep = run_episode(env, &policies.current, seed.wrapping_add(episode_id), &mut rng)?;
            let stored = crate::task::n_step::episode(&ep, &cfg.sac);
            delivery
                .deliver(episode_id, episode_rows(&stored, (actor_id, env_id as u32, episode_id), version));
            let r = report(&ep, env_id as u32, episode_id, version);
            reporter.episode(r, ep.summary.steps as u64, figures(&delivery, version));
            episode_id += 1;
            if cancel.is_cancelled() {
                info!(actor_id, episodes = episode_id, "signal: stopping after this episode");
                break 'run;
            }
        }
        if reporter.stop_heard() {
            info!(actor_id, episodes = episode_id, "the learner ends the run");
            break;
        }
        if opts.max_episodes > 0 && episode_id >= opts.max_episodes {
            break;
        }
    }
    delivery.flush();
    reporter.finish(figures(&delivery, policies.version()));
    info!(
        actor_id,
        acked = delivery.acked(),
        lost_unacked = delivery.lost_unacked,
        dropped = delivery.dropped,
        "actor done"
    );
    Ok(())
}
