//! `actor --learner-addr URL`: register with the learner, run environments with the current
//! policies, stream each finished episode's transitions to the replay and report the episode.
//!
//! Delivery: one request per episode. Over shared memory up to 8 are in flight and each is
//! answered once stored; over gRPC each is acknowledged before the next. A batch that fails is
//! never sent again (it may have been stored: sending it twice could duplicate it); it is
//! counted in `lost_unacked` and the actor reconnects with backoff. Acknowledged transitions
//! are in the replay's tables.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tgpo_proto::pb::learner_client::LearnerClient;
use tgpo_proto::pb::{self, Phase as PbPhase};
use tgpo_proto::shm::ShmTransition;
use tgpo_replay::client::GrpcWriter;
use tgpo_replay::shm::ShmWriter;
use tonic::transport::Channel;
use tracing::{info, warn};

use crate::config::EnvConfig;
use crate::env::{Episode, JumpEnv, Phase, Transition};
use crate::policy::PolicySet;
use crate::robot::RobotModel;
use crate::spaces::{Action, Observation};
use crate::weights::WeightsSubscriber;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TransportChoice {
    /// Shared memory when the learner is on this host, else gRPC.
    Auto,
    Shm,
    Grpc,
}

#[derive(Debug, Clone)]
pub struct ActorOptions {
    pub learner_addr: String,
    pub envs: usize,
    pub transport: TransportChoice,
    /// Stop after this many episodes (0: when the learner says so).
    pub max_episodes: u64,
}

/// This host's identity: /etc/machine-id, else the hostname.
pub fn host_id() -> String {
    std::fs::read_to_string("/etc/machine-id")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(hostname)
}

pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname").map(|s| s.trim().to_string()).unwrap_or_default()
}

/// The wire row of an environment transition (observations scaled as the networks see them).
pub fn to_row(t: &Transition, ids: (u32, u32, u64), step: u32, policy_version: u64) -> ShmTransition {
    let r = &t.terms;
    ShmTransition {
        obs: Observation::from_array(&t.obs).scaled(),
        action: t.action,
        reward: t.reward,
        terms: [r.pos, r.vel, r.traj, r.phi_tf, r.comx, r.comz, r.phi_fl],
        next_obs: Observation::from_array(&t.next_obs).scaled(),
        phase: match t.phase {
            Phase::TakeOff => PbPhase::TakeOff,
            Phase::FlightLanding => PbPhase::FlightLanding,
        } as u32,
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

enum Sink {
    Shm(Box<ShmWriter>),
    Grpc(GrpcWriter),
}

impl Sink {
    fn name(&self) -> &'static str {
        match self {
            Sink::Shm(_) => "shm",
            Sink::Grpc(_) => "grpc",
        }
    }
}

/// Where this actor's transitions go, and what has been acknowledged so far.
struct Delivery {
    sink: Option<Sink>,
    want: TransportChoice,
    hello: pb::HelloReply,
    /// Acknowledged by closed writers (the open one counts its own).
    acked_before: u64,
    grpc_acked: u64,
    lost_unacked: u64,
}

impl Delivery {
    fn connect(&mut self, rt: &tokio::runtime::Runtime, actor_id: u32) -> anyhow::Result<()> {
        let shm = match self.want {
            TransportChoice::Shm => true,
            TransportChoice::Grpc => false,
            // Same host, and a replay there that serves shared memory (a standalone replay
            // reached over gRPC leaves the service name empty).
            TransportChoice::Auto => {
                self.hello.host_id == host_id() && !self.hello.replay_shm_service.is_empty()
            }
        };
        if shm {
            match ShmWriter::connect(&self.hello.replay_shm_service, actor_id) {
                Ok(w) => {
                    self.sink = Some(Sink::Shm(Box::new(w)));
                    return Ok(());
                }
                Err(e) if self.want == TransportChoice::Auto => {
                    warn!("shared memory unavailable ({e}); using gRPC")
                }
                Err(e) => return Err(e.into()),
            }
        }
        let w = rt.block_on(GrpcWriter::connect(&self.hello.replay_grpc_url, 64 << 20))?;
        self.sink = Some(Sink::Grpc(w));
        Ok(())
    }

    fn acked(&self) -> u64 {
        self.acked_before
            + self.grpc_acked
            + match &self.sink {
                Some(Sink::Shm(w)) => w.acked().accepted,
                _ => 0,
            }
    }

    /// Sends one episode; on failure drops the writer (and with it the unacknowledged rows).
    fn send(&mut self, rt: &tokio::runtime::Runtime, rows: &[ShmTransition]) -> anyhow::Result<()> {
        let r = match self.sink.as_mut() {
            None => Err(anyhow::anyhow!("not connected")),
            Some(Sink::Shm(w)) => w.send(rows).map_err(anyhow::Error::from),
            Some(Sink::Grpc(w)) => rt
                .block_on(async {
                    w.send(rows).await?;
                    let ack = w.ack().await?;
                    Ok::<_, tonic::Status>(ack)
                })
                .map(|ack| self.grpc_acked += ack.accepted as u64)
                .map_err(anyhow::Error::from),
        };
        if r.is_err() {
            self.lost_unacked += rows.len() as u64;
            if let Some(Sink::Shm(w)) = self.sink.take() {
                self.acked_before += w.acked().accepted;
            }
            self.acked_before += std::mem::take(&mut self.grpc_acked);
        }
        r
    }

    fn flush(&mut self) {
        if let Some(Sink::Shm(w)) = self.sink.as_mut() {
            if let Err(e) = w.flush() {
                warn!("flushing shared memory: {e}");
            }
        }
    }
}

/// The newest weights a background stream has received: (version, blob).
type WeightsSlot = Arc<Mutex<Option<(u64, Vec<u8>)>>>;

/// Where weights come from between episodes.
enum Weights {
    Shm(WeightsSubscriber),
    Grpc(WeightsSlot),
}

impl Weights {
    fn latest(&self) -> Option<(u64, Vec<u8>)> {
        match self {
            Weights::Shm(s) => s.latest().unwrap_or_else(|e| {
                warn!("weights over shared memory: {e}");
                None
            }),
            Weights::Grpc(slot) => slot.lock().unwrap_or_else(|e| e.into_inner()).take(),
        }
    }
}

async fn connect(url: &str) -> anyhow::Result<LearnerClient<Channel>> {
    let ch = Channel::from_shared(url.to_string()).with_context(|| format!("learner address {url:?}"))?;
    Ok(LearnerClient::new(ch.connect().await?).max_decoding_message_size(1 << 30))
}

/// Calls `f` until it succeeds, backing off 0.1 s → 5 s; an INVALID_ARGUMENT answer (e.g. a
/// layout the learner refuses) is final.
fn retry<T>(what: &str, mut f: impl FnMut() -> Result<T, tonic::Status>) -> anyhow::Result<T> {
    let mut wait = Duration::from_millis(100);
    loop {
        match f() {
            Ok(v) => return Ok(v),
            Err(s) if s.code() == tonic::Code::InvalidArgument => {
                anyhow::bail!("{what}: the learner refused: {}", s.message())
            }
            Err(s) => {
                warn!("{what}: {} (retrying in {wait:?})", s.message());
                std::thread::sleep(wait);
                wait = (wait * 2).min(Duration::from_secs(5));
            }
        }
    }
}

pub fn run(opts: ActorOptions) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
    let url = opts.learner_addr.clone();
    let hello_req = pb::HelloRequest {
        layout: Some(tgpo_proto::layout()),
        hostname: hostname(),
        host_id: host_id(),
        pid: std::process::id(),
        envs: opts.envs as u32,
    };
    let mut client = retry("connecting to the learner", || {
        rt.block_on(connect(&url)).map_err(|e| tonic::Status::unavailable(e.to_string()))
    })?;
    let hello = retry("hello", || rt.block_on(client.hello(hello_req.clone())).map(|r| r.into_inner()))?;
    let actor_id = hello.actor_id;
    let cfg = EnvConfig::from_toml(&hello.config_toml, Path::new("<the learner's config>"))?;
    let mut policies = PolicySet::from_blob(&hello.policy_blob).context("the learner's weights")?;
    let mut delivery = Delivery {
        sink: None,
        want: opts.transport,
        hello: hello.clone(),
        acked_before: 0,
        grpc_acked: 0,
        lost_unacked: 0,
    };
    delivery.connect(&rt, actor_id)?;
    let transport = delivery.sink.as_ref().map_or("none", Sink::name);
    let weights = match (transport, WeightsSubscriber::open(&hello.weights_shm_service)) {
        ("shm", Ok(s)) => Weights::Shm(s),
        _ => {
            let slot = Arc::new(Mutex::new(None));
            rt.spawn(watch_policy(url.clone(), actor_id, policies.version, slot.clone()));
            Weights::Grpc(slot)
        }
    };
    info!(actor_id, transport, envs = opts.envs, version = policies.version, "actor running");
    let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
    let mut envs: Vec<JumpEnv> =
        (0..opts.envs.max(1)).map(|_| JumpEnv::new(&cfg, model.clone(), false)).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(hello.seed);
    let (mut episode_id, mut steps, mut pending) = (0u64, 0u64, Vec::new());
    let mut last_report = Instant::now();
    let mut backoff = Duration::from_millis(100);
    let mut retry_at = Instant::now();
    loop {
        for (env_id, env) in envs.iter_mut().enumerate() {
            // Weights switch between episodes only.
            if let Some((v, blob)) = weights.latest() {
                match PolicySet::from_blob(&blob) {
                    Ok(p) if v > policies.version => policies = p,
                    Ok(_) => {}
                    Err(e) => warn!("refused weights version {v}: {e}"),
                }
            }
            let version = policies.version;
            let mut obs = env.reset(hello.seed.wrapping_add(episode_id));
            while let Some(phase) = env.phase() {
                let o = obs.scaled();
                // Version 0 is the untrained initialization: act uniformly at random until the
                // learner has trained (SAC's warm-up).
                let a: [f32; Action::DIM] = if version == 0 {
                    std::array::from_fn(|_| rng.random_range(-1.0..=1.0))
                } else {
                    policies.get(phase).sample(&o, &mut rng)
                };
                obs = env.step(&a).obs;
            }
            let ep = env.take_episode().context("a finished episode")?;
            let rows = episode_rows(&ep, (actor_id, env_id as u32, episode_id), version);
            // Without a replay the actor keeps reporting (so it learns when the run is over) and
            // retries with backoff; the episode's rows are then lost, not queued without bound.
            if delivery.sink.is_none() && Instant::now() >= retry_at {
                match delivery.connect(&rt, actor_id) {
                    Ok(()) => backoff = Duration::from_millis(100),
                    Err(e) => {
                        warn!("replay unavailable: {e} (retrying in {backoff:?})");
                        retry_at = Instant::now() + backoff;
                        backoff = (backoff * 2).min(Duration::from_secs(5));
                    }
                }
            }
            if delivery.sink.is_none() {
                delivery.lost_unacked += rows.len() as u64;
            } else if let Err(e) = delivery.send(&rt, &rows) {
                warn!("episode {episode_id}: {e}; {} transitions not acknowledged, not resent", rows.len());
                retry_at = Instant::now() + backoff;
            }
            steps += ep.summary.steps as u64;
            pending.push(report(&ep, env_id as u32, episode_id, version));
            episode_id += 1;
        }
        let done = opts.max_episodes > 0 && episode_id >= opts.max_episodes;
        if done || last_report.elapsed() > Duration::from_millis(500) || pending.len() >= 32 {
            let req = pb::ReportRequest {
                actor_id,
                acting_version: policies.version,
                env_steps: steps,
                episodes: pending.clone(),
                transitions_acked: delivery.acked(),
                transport: delivery.sink.as_ref().map_or("none", Sink::name).into(),
            };
            match rt.block_on(client.report(req)) {
                Ok(r) => {
                    pending.clear();
                    steps = 0;
                    last_report = Instant::now();
                    if r.into_inner().stop {
                        info!(actor_id, episodes = episode_id, "the learner ends the run");
                        break;
                    }
                }
                Err(s) => {
                    // Kept for the next report (bounded: the oldest go first).
                    warn!("report: {}", s.message());
                    if pending.len() > 1000 {
                        pending.drain(..pending.len() - 1000);
                    }
                    if let Ok(c) = rt.block_on(connect(&url)) {
                        client = c;
                    }
                }
            }
        }
        if done {
            break;
        }
    }
    delivery.flush();
    info!(actor_id, acked = delivery.acked(), lost_unacked = delivery.lost_unacked, "actor done");
    Ok(())
}

/// Keeps `slot` filled with the newest weights from the learner's stream, reconnecting.
async fn watch_policy(url: String, actor_id: u32, mut have: u64, slot: WeightsSlot) {
    let mut wait = Duration::from_millis(100);
    loop {
        if let Ok(mut c) = connect(&url).await {
            if let Ok(resp) = c.watch_policy(pb::WatchPolicyRequest { actor_id, have_version: have }).await {
                let mut stream = resp.into_inner();
                wait = Duration::from_millis(100);
                while let Ok(Some(u)) = stream.message().await {
                    have = u.version;
                    *slot.lock().unwrap_or_else(|e| e.into_inner()) = Some((u.version, u.policy_blob));
                }
            }
        }
        tokio::time::sleep(wait).await;
        wait = (wait * 2).min(Duration::from_secs(5));
    }
}
