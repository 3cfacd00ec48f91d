//! What the learner's threads share: counters, the actors it knows, recent episodes, the
//! current weights (and a checksum of each published version), and the run's cancellation.

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use tgpo_proto::pb;
use tgpo_proto::spaces::Phase;
use tokio_util::sync::CancellationToken;

/// Episodes kept for the jump statistics.
pub const RECENT: usize = 100;
/// Published versions whose checksums are kept (at 10 updates a version and ~200 updates/s,
/// over half an hour of versions).
pub const PUBLISHED_KEPT: usize = 65_536;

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
    /// "train" or "evaluate".
    pub role: &'static str,
    /// The transition accounting of its last report.
    pub transitions: [u64; 4],
    /// Has been answered `stop` (the run is over).
    pub told_stop: bool,
    /// Its report budget (a token bucket of `security.reports_per_s`) and when it was filled.
    pub report_budget: f64,
    pub budget_at: Option<Instant>,
}

/// One phase's figures of its last update.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct PhaseUpdate {
    pub alpha: f32,
    pub critic_loss: f32,
    pub actor_loss: f32,
    /// Mean Q_1 of the batch.
    pub q: f32,
    /// The policy's entropy estimate −E[log π].
    pub entropy: f32,
    /// Updates this phase's SAC has had (a phase without a batch is skipped).
    pub updates: u64,
}

/// Numbers of the last update, for status, metrics and `losses.csv`.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct LastUpdate {
    /// By [`Phase::index`].
    pub phases: [PhaseUpdate; 2],
    pub curiosity_reward: f32,
    pub icm_loss_o: f32,
}

impl LastUpdate {
    pub fn phase(&self, p: Phase) -> &PhaseUpdate {
        &self.phases[p.index()]
    }

    /// The named columns of `losses.csv` (name, value as written), one definition for its
    /// header and its rows.
    pub fn columns(&self) -> Vec<(String, String)> {
        let mut c = Vec::new();
        type Figure = fn(&PhaseUpdate) -> f32;
        let per: [(&str, Figure); 5] = [
            ("alpha", |u| u.alpha),
            ("critic_loss", |u| u.critic_loss),
            ("actor_loss", |u| u.actor_loss),
            ("q", |u| u.q),
            ("entropy", |u| u.entropy),
        ];
        for (name, f) in per {
            c.extend(Phase::ALL.map(|p| (format!("{name}_{}", p.name()), f(self.phase(p)).to_string())));
        }
        c.push(("curiosity_reward".into(), self.curiosity_reward.to_string()));
        c.push(("icm_loss_o".into(), self.icm_loss_o.to_string()));
        c.extend(Phase::ALL.map(|p| (format!("updates_{}", p.name()), self.phase(p).updates.to_string())));
        c
    }

    /// `losses.csv`'s header.
    pub fn header() -> String {
        let names: Vec<String> = Self::default().columns().into_iter().map(|(n, _)| n).collect();
        format!("update,seconds,{}", names.join(","))
    }

    /// One `losses.csv` row.
    pub fn row(&self, update: u64, seconds: f64) -> String {
        let values: Vec<String> = self.columns().into_iter().map(|(_, v)| v).collect();
        format!("{update},{seconds:.1},{}", values.join(","))
    }
}

/// The scheduled checkpoints' record: the last good one, and failures since the run started.
#[derive(Debug, Default)]
pub struct CheckpointLog {
    pub last_ok: Option<Instant>,
    /// The newest complete set's folder name.
    pub last_set: String,
    pub failures: u64,
    pub last_error: String,
}

impl CheckpointLog {
    pub fn ok(&mut self, set: String) {
        self.last_ok = Some(Instant::now());
        self.last_set = set;
    }

    pub fn failed(&mut self, e: &anyhow::Error) {
        self.failures += 1;
        self.last_error = format!("{e:#}");
    }
}

/// What a resumed learner needs besides the networks and the tables (`state.json`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RunCounters {
    pub updates: u64,
    pub episodes: u64,
    pub env_steps: u64,
    pub policy_version: u64,
}

/// The evaluator's newest test jump, as the dashboard player's frames (the best policy's is
/// `RUN/checkpoints/best_jump.json`).
#[derive(Debug, Default)]
pub struct Jumps {
    /// (policy version, the jump's JSON).
    newest: Mutex<Option<(u64, Arc<Vec<u8>>)>>,
}

impl Jumps {
    pub fn set_newest(&self, version: u64, jump: Vec<u8>) {
        *lock(&self.newest) = Some((version, Arc::new(jump)));
    }

    pub fn newest(&self) -> Option<Arc<Vec<u8>>> {
        lock(&self.newest).as_ref().map(|(_, j)| j.clone())
    }

    /// The policy version of the newest jump.
    pub fn newest_version(&self) -> Option<u64> {
        lock(&self.newest).as_ref().map(|(v, _)| *v)
    }
}

/// A mutex's guard; a thread that panicked holding it leaves data that is still whole here
/// (each owner changes its state in one step), so a poisoned lock is taken as it is.
pub fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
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
    /// A standalone replay's availability (`None`: the tables are in this process).
    pub replay_away: Option<Arc<super::source::ReplayAway>>,
    /// This start of the run and its actor ids (`RUN/run.json`).
    pub ids: crate::run_dir::ActorIds,
    pub incarnation: u32,
    /// The run's id (hex; `RUN/run.json`), in every weights blob.
    pub run_id: String,
    /// Bounds on what actors may do (`[security]`), and the refusals of this learner's server.
    pub limits: tgpo_proto::config::SecurityConfig,
    pub auth: Arc<tgpo_proto::auth::Refusals>,
    /// Batches skipped for a non-finite loss or gradient; reports refused for their rate;
    /// actors evicted to keep within `security.max_actors`.
    pub nonfinite_batches: AtomicU64,
    pub reports_refused: AtomicU64,
    pub actors_evicted: AtomicU64,
    /// Why training cannot go on now (health NOT_SERVING), if it cannot.
    cannot_train: Mutex<Option<String>>,
    /// Actors dropped after a heartbeat timeout.
    pub actors_lost: AtomicU64,
    /// Local actor processes started again after they died.
    pub local_actor_restarts: AtomicU64,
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
    /// Cancelled when the run ends (a signal, a limit reached, an error): every thread and
    /// task of the learner watches it, and actors hear of it in their next report's answer.
    pub cancel: CancellationToken,
    /// CRC-32 of each published version's blob, newest last (bounded): an evaluator's
    /// validation is accepted only for weights this learner published.
    published: Mutex<VecDeque<(u64, u32)>>,
    pub started: Instant,
    /// How the scheduled checkpoints went.
    pub checkpoints: Mutex<CheckpointLog>,
    /// The evaluator's newest test jump.
    pub jumps: Jumps,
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
        cancel: CancellationToken,
        replay_away: Option<Arc<super::source::ReplayAway>>,
        ids: crate::run_dir::ActorIds,
        limits: tgpo_proto::config::SecurityConfig,
        auth: Arc<tgpo_proto::auth::Refusals>,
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
            replay_away,
            incarnation: ids.incarnation(),
            run_id: ids.run_id(),
            ids,
            limits,
            auth,
            nonfinite_batches: AtomicU64::new(0),
            reports_refused: AtomicU64::new(0),
            actors_evicted: AtomicU64::new(0),
            cannot_train: Mutex::default(),
            actors_lost: AtomicU64::new(0),
            local_actor_restarts: AtomicU64::new(0),
            updates: AtomicU64::new(counters.updates),
            episodes: AtomicU64::new(counters.episodes),
            env_steps: AtomicU64::new(counters.env_steps),
            policy,
            actors: Mutex::default(),
            recent: Mutex::default(),
            last_update: Mutex::default(),
            unlogged: Mutex::default(),
            cancel,
            published: Mutex::default(),
            started: Instant::now(),
            checkpoints: Mutex::default(),
            jumps: Jumps::default(),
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
            policy_version: self.policy_version(),
        }
    }

    pub fn stopping(&self) -> bool {
        self.cancel.is_cancelled()
    }

    /// Why training cannot go on (None: it can).
    pub fn cannot_train(&self) -> Option<String> {
        self.cannot_train.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    pub fn set_cannot_train(&self, why: Option<String>) {
        if let Some(w) = &why {
            tracing::error!("training cannot go on: {w}");
        }
        *self.cannot_train.lock().unwrap_or_else(|e| e.into_inner()) = why;
    }

    /// Registers an actor, keeping within `security.max_actors`: beyond it the longest silent
    /// one is dropped (counted in `actors_evicted`).
    pub fn add_actor(&self, id: u32, entry: ActorEntry) {
        let mut actors = self.actors.lock().unwrap_or_else(|e| e.into_inner());
        self.evict_for_one(&mut actors);
        actors.insert(id, entry);
    }

    fn evict_for_one(&self, actors: &mut HashMap<u32, ActorEntry>) {
        while actors.len() >= self.limits.max_actors {
            let Some(oldest) = actors.iter().min_by_key(|(_, a)| a.last_heartbeat_unix_ms).map(|(id, _)| *id)
            else {
                return;
            };
            actors.remove(&oldest);
            self.actors_evicted.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Makes `blob` the current weights of `version` (actors' streams pick it up).
    pub fn publish(&self, version: u64, blob: Vec<u8>) {
        {
            let mut p = self.published.lock().unwrap_or_else(|e| e.into_inner());
            p.push_back((version, crc32fast::hash(&blob)));
            while p.len() > PUBLISHED_KEPT {
                p.pop_front();
            }
        }
        self.policy.send_replace(Arc::new((version, blob)));
    }

    /// Whether `blob` is what this learner published as `version` (among the last
    /// [`PUBLISHED_KEPT`] versions).
    pub fn published(&self, version: u64, blob: &[u8]) -> bool {
        let crc = crc32fast::hash(blob);
        self.published
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .any(|&(v, c)| v == version && c == crc)
    }

    /// Records an actor's report.
    /// Records an actor's report, unless it comes faster than `security.reports_per_s`
    /// allows (then nothing of it counts: Err with the reason).
    pub fn report(&self, r: &pb::ReportRequest) -> Result<(), String> {
        let n = r.episodes.len() as u64;
        {
            let mut actors = self.actors.lock().unwrap_or_else(|e| e.into_inner());
            if !actors.contains_key(&r.actor_id) {
                tracing::info!(actor_id = r.actor_id, host = %r.hostname, pid = r.pid, "actor back (lost, or registered with an earlier start)");
                self.evict_for_one(&mut actors);
            }
            let a = actors.entry(r.actor_id).or_insert_with(|| ActorEntry {
                hostname: r.hostname.clone(),
                pid: r.pid,
                role: if r.evaluator { "evaluate" } else { "train" },
                ..Default::default()
            });
            // A token bucket: `reports_per_s`, bursts of 4 s worth.
            let (rate, now) = (self.limits.reports_per_s, Instant::now());
            let burst = (4.0 * rate).max(2.0);
            let filled = a.budget_at.map_or(burst, |t| a.report_budget + rate * t.elapsed().as_secs_f64());
            a.budget_at = Some(now);
            a.report_budget = filled.min(burst);
            if a.report_budget < 1.0 {
                self.reports_refused.fetch_add(1, Ordering::Relaxed);
                return Err(format!(
                    "actor {}: more than {rate} reports/s (security.reports_per_s)",
                    r.actor_id
                ));
            }
            a.report_budget -= 1.0;
            self.episodes.fetch_add(n, Ordering::Relaxed);
            self.env_steps.fetch_add(r.env_steps, Ordering::Relaxed);
            a.acting_version = r.acting_version;
            a.episodes += n;
            a.env_steps += r.env_steps;
            a.transport = r.transport.clone();
            a.transitions = [
                r.transitions_acked,
                r.transitions_lost_unacked,
                r.transitions_dropped,
                r.transitions_buffered,
            ];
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
        Ok(())
    }

    /// Drops the actors not heard from in `timeout` seconds (SIGKILLed, partitioned, their
    /// host gone) and counts them; returns how many went now.
    pub fn drop_silent_actors(&self, timeout: f64) -> usize {
        let mut actors = self.actors.lock().unwrap_or_else(|e| e.into_inner());
        let before = actors.len();
        actors.retain(|id, a| {
            let silent = a.last_heartbeat.is_none_or(|t| t.elapsed().as_secs_f64() > timeout);
            if silent {
                tracing::warn!(actor_id = id, host = %a.hostname, pid = a.pid, "no report for {timeout} s: actor counted lost");
            }
            !silent
        });
        let gone = before - actors.len();
        self.actors_lost.fetch_add(gone as u64, Ordering::Relaxed);
        gone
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
                seconds_since_heartbeat: a.last_heartbeat.map(|t| t.elapsed().as_secs_f64()),
                role: a.role.into(),
                transitions_acked: a.transitions[0],
                transitions_lost_unacked: a.transitions[1],
                transitions_dropped: a.transitions[2],
                transitions_buffered: a.transitions[3],
            })
            .collect();
        out.sort_by_key(|a| a.actor_id);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_losses_header_names_every_column_of_a_row() {
        let header = LastUpdate::header();
        assert!(header.starts_with("update,seconds,alpha_take_off,alpha_flight_landing,critic_loss_take_off"));
        assert!(header.ends_with("curiosity_reward,icm_loss_o,updates_take_off,updates_flight_landing"));
        let row = LastUpdate::default().row(50, 1.0);
        assert_eq!(header.split(',').count(), row.split(',').count());
    }
}
