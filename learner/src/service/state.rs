//! What the learner's threads share: counters, the actors it knows, recent episodes, the
//! current weights, and the stop flag.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use tgpo_proto::pb;

/// Episodes kept for the jump statistics.
pub const RECENT: usize = 100;

/// One actor as the learner saw it last.
#[derive(Debug, Clone, Default)]
pub struct ActorEntry {
    pub hostname: String,
    pub pid: u32,
    pub transport: String,
    pub acting_version: u64,
    pub episodes: u64,
    pub env_steps: u64,
    pub last_heartbeat: Option<Instant>,
    pub last_heartbeat_unix_ms: u64,
    /// Has been answered `stop` (the run is over).
    pub told_stop: bool,
}

/// Numbers of the last update, for status and metrics.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct LastUpdate {
    pub alpha_take_off: f32,
    pub alpha_flight_landing: f32,
    pub critic_loss_take_off: f32,
    pub critic_loss_flight_landing: f32,
    pub actor_loss_take_off: f32,
    pub actor_loss_flight_landing: f32,
    /// Mean Q_1 of the batch and the policy's entropy estimate −E[log π].
    pub q_take_off: f32,
    pub q_flight_landing: f32,
    pub entropy_take_off: f32,
    pub entropy_flight_landing: f32,
    pub curiosity_reward: f32,
    pub icm_loss_o: f32,
    /// Updates each phase's SAC has had (a phase without a batch is skipped).
    pub updates_take_off: u64,
    pub updates_flight_landing: u64,
}

/// What a resumed learner needs besides the networks and the tables (`state.json`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RunCounters {
    pub updates: u64,
    pub episodes: u64,
    pub env_steps: u64,
    pub next_actor_id: u32,
    pub policy_version: u64,
}

pub struct Shared {
    /// The run's config file, sent to actors.
    pub config_text: String,
    pub host_id: String,
    pub replay_grpc_url: String,
    pub replay_shm_service: String,
    pub weights_shm_service: String,
    pub seed: u64,
    pub weights_every: u64,
    pub run_dir: String,
    pub next_actor_id: AtomicU32,
    pub updates: AtomicU64,
    pub episodes: AtomicU64,
    pub env_steps: AtomicU64,
    /// The newest weights: (version, blob).
    pub policy: tokio::sync::watch::Sender<Arc<(u64, Vec<u8>)>>,
    pub actors: Mutex<HashMap<u32, ActorEntry>>,
    pub recent: Mutex<VecDeque<pb::EpisodeReport>>,
    pub last_update: Mutex<LastUpdate>,
    /// Episodes not yet written to the run folder's log.
    pub unlogged: Mutex<Vec<(u32, pb::EpisodeReport)>>,
    pub stop: AtomicBool,
    pub started: Instant,
    /// (time, updates, env steps) marks for rates.
    marks: Mutex<VecDeque<(Instant, u64, u64)>>,
}

pub fn unix_ms() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

impl Shared {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        config_text: String,
        host_id: String,
        replay_grpc_url: String,
        replay_shm_service: String,
        weights_shm_service: String,
        seed: u64,
        weights_every: u64,
        run_dir: String,
        counters: RunCounters,
        blob: Vec<u8>,
    ) -> Self {
        let (policy, _) = tokio::sync::watch::channel(Arc::new((counters.policy_version, blob)));
        Self {
            config_text,
            host_id,
            replay_grpc_url,
            replay_shm_service,
            weights_shm_service,
            seed,
            weights_every,
            run_dir,
            next_actor_id: AtomicU32::new(counters.next_actor_id),
            updates: AtomicU64::new(counters.updates),
            episodes: AtomicU64::new(counters.episodes),
            env_steps: AtomicU64::new(counters.env_steps),
            policy,
            actors: Mutex::default(),
            recent: Mutex::default(),
            last_update: Mutex::default(),
            unlogged: Mutex::default(),
            stop: AtomicBool::new(false),
            started: Instant::now(),
            marks: Mutex::default(),
        }
    }

    pub fn policy_version(&self) -> u64 {
        self.policy.borrow().0
    }

    pub fn counters(&self) -> RunCounters {
        RunCounters {
            updates: self.updates.load(Ordering::Relaxed),
            episodes: self.episodes.load(Ordering::Relaxed),
            env_steps: self.env_steps.load(Ordering::Relaxed),
            next_actor_id: self.next_actor_id.load(Ordering::Relaxed),
            policy_version: self.policy_version(),
        }
    }

    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Records an actor's report.
    pub fn report(&self, r: &pb::ReportRequest) {
        let n = r.episodes.len() as u64;
        self.episodes.fetch_add(n, Ordering::Relaxed);
        self.env_steps.fetch_add(r.env_steps, Ordering::Relaxed);
        {
            let mut actors = self.actors.lock().unwrap_or_else(|e| e.into_inner());
            let a = actors.entry(r.actor_id).or_default();
            a.acting_version = r.acting_version;
            a.episodes += n;
            a.env_steps += r.env_steps;
            a.transport = r.transport.clone();
            a.last_heartbeat = Some(Instant::now());
            a.last_heartbeat_unix_ms = unix_ms();
            a.told_stop = self.stopping();
        }
        let mut recent = self.recent.lock().unwrap_or_else(|e| e.into_inner());
        for e in &r.episodes {
            recent.push_back(*e);
            if recent.len() > RECENT {
                recent.pop_front();
            }
        }
        drop(recent);
        self.unlogged
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .extend(r.episodes.iter().map(|e| (r.actor_id, *e)));
    }

    /// Actors heard from in the last `recent` seconds that have not yet been told to stop.
    pub fn actors_not_told(&self, recent: f64) -> usize {
        let actors = self.actors.lock().unwrap_or_else(|e| e.into_inner());
        actors
            .values()
            .filter(|a| !a.told_stop && a.last_heartbeat.is_some_and(|t| t.elapsed().as_secs_f64() < recent))
            .count()
    }

    pub fn jump_stats(&self) -> pb::JumpStats {
        let recent = self.recent.lock().unwrap_or_else(|e| e.into_inner());
        let n = recent.len().max(1) as f64;
        let mean = |f: &dyn Fn(&pb::EpisodeReport) -> f64| recent.iter().map(f).sum::<f64>() / n;
        pb::JumpStats {
            episodes: recent.len() as u32,
            mean_x_i: mean(&|e| e.x_i as f64),
            mean_z_i: mean(&|e| e.z_i as f64),
            max_z_i: recent.iter().map(|e| e.z_i as f64).fold(0.0, f64::max),
            lift_off_rate: mean(&|e| e.lifted_off as u8 as f64),
            landed_rate: mean(&|e| e.touched_down as u8 as f64),
            mean_return_take_off: mean(&|e| e.return_take_off as f64),
            mean_return_flight_landing: mean(&|e| e.return_flight_landing as f64),
        }
    }

    /// (updates/s, env steps/s) over the last ~10 s.
    pub fn rates(&self) -> (f64, f64) {
        let now =
            (Instant::now(), self.updates.load(Ordering::Relaxed), self.env_steps.load(Ordering::Relaxed));
        let mut marks = self.marks.lock().unwrap_or_else(|e| e.into_inner());
        while marks.len() > 1 && now.0.duration_since(marks[1].0).as_secs_f64() > 10.0 {
            marks.pop_front();
        }
        marks.push_back(now);
        let then = marks[0];
        let dt = now.0.duration_since(then.0).as_secs_f64();
        if dt <= 0.0 {
            return (0.0, 0.0);
        }
        ((now.1 - then.1) as f64 / dt, (now.2 - then.2) as f64 / dt)
    }

    pub fn actor_statuses(&self) -> Vec<pb::ActorStatus> {
        let (version, updates) = (self.policy_version(), self.updates.load(Ordering::Relaxed));
        let actors = self.actors.lock().unwrap_or_else(|e| e.into_inner());
        let mut out: Vec<_> = actors
            .iter()
            .map(|(id, a)| pb::ActorStatus {
                actor_id: *id,
                hostname: a.hostname.clone(),
                pid: a.pid,
                transport: a.transport.clone(),
                acting_version: a.acting_version,
                policy_lag_versions: version.saturating_sub(a.acting_version) / self.weights_every.max(1),
                policy_lag_updates: updates.saturating_sub(a.acting_version),
                episodes: a.episodes,
                env_steps: a.env_steps,
                last_heartbeat_unix_ms: a.last_heartbeat_unix_ms,
                seconds_since_heartbeat: a.last_heartbeat.map_or(-1.0, |t| t.elapsed().as_secs_f64()),
            })
            .collect();
        out.sort_by_key(|a| a.actor_id);
        out
    }
}
