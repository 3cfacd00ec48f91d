//! What the learner's threads share, split by owner, each behind its own lock and methods:
//! the run's identity (immutable), the counters, the actor registry ([`actors`]), the policy
//! board ([`policy`]), the episode log ([`episodes`]) and the training record (the last
//! update's figures, the checkpoints, whether training can go on).

pub(crate) mod actors;
pub(crate) mod episodes;
pub(crate) mod policy;

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use tgpo_proto::spaces::Phase;
use tokio_util::sync::CancellationToken;

pub(crate) use actors::{ActorEntry, ActorRegistry, Role};
pub(crate) use episodes::{EpisodeLog, RECENT};
pub(crate) use policy::PolicyBoard;

pub(crate) use tgpo_proto::sync::lock;

/// One phase's figures of its last update.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub(crate) struct PhaseUpdate {
    pub(crate) alpha: f32,
    pub(crate) critic_loss: f32,
    pub(crate) actor_loss: f32,
    /// Mean Q_1 of the batch.
    pub(crate) q: f32,
    /// The policy's entropy estimate −E[log π].
    pub(crate) entropy: f32,
    /// Updates this phase's SAC has had (a phase without a batch is skipped).
    pub(crate) updates: u64,
}

/// Numbers of the last update, for status, metrics and `losses.csv`.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub(crate) struct LastUpdate {
    /// By [`Phase::index`].
    pub(crate) phases: [PhaseUpdate; 2],
    pub(crate) curiosity_reward: f32,
    pub(crate) icm_loss_o: f32,
}

impl LastUpdate {
    pub(crate) fn phase(&self, p: Phase) -> &PhaseUpdate {
        &self.phases[p.index()]
    }

    /// The named columns of `losses.csv` (name, value as written), one definition for its
    /// header and its rows.
    pub(crate) fn columns(&self) -> Vec<(String, String)> {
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
    pub(crate) fn header() -> String {
        let names: Vec<String> = Self::default().columns().into_iter().map(|(n, _)| n).collect();
        format!("update,seconds,{}", names.join(","))
    }

    /// One `losses.csv` row.
    pub(crate) fn row(&self, update: u64, seconds: f64) -> String {
        let values: Vec<String> = self.columns().into_iter().map(|(_, v)| v).collect();
        format!("{update},{seconds:.1},{}", values.join(","))
    }
}

/// The scheduled checkpoints' record: the last good one, and failures since the run started.
#[derive(Debug, Clone, Default)]
pub(crate) struct CheckpointLog {
    pub(crate) last_ok: Option<Instant>,
    /// The newest complete set's folder name.
    pub(crate) last_set: String,
    pub(crate) failures: u64,
    pub(crate) last_error: String,
}

impl CheckpointLog {
    fn ok(&mut self, set: String) {
        self.last_ok = Some(Instant::now());
        self.last_set = set;
    }

    fn failed(&mut self, e: &anyhow::Error) {
        self.failures += 1;
        self.last_error = format!("{e:#}");
    }
}

/// Writes that failed while the run went on (log lines, the best policy): how many, and the
/// last one's error. Each distinct error is logged once, not at every failure.
#[derive(Debug, Default)]
pub(crate) struct WriteFailures {
    inner: Mutex<WriteFailuresInner>,
}

#[derive(Debug, Default)]
struct WriteFailuresInner {
    count: u64,
    last_error: String,
    /// The errors logged so far (bounded).
    logged: Vec<String>,
}

impl WriteFailures {
    /// One more failure writing `what` (a file, or what was being written).
    pub(crate) fn failed(&self, what: &str, e: &dyn std::fmt::Display) {
        let msg = format!("{what}: {e}");
        let mut g = lock(&self.inner);
        g.count += 1;
        if !g.logged.contains(&msg) && g.logged.len() < 32 {
            tracing::warn!("{msg} (further failures like it are counted, not logged)");
            g.logged.push(msg.clone());
        }
        g.last_error = msg;
    }

    pub(crate) fn count(&self) -> u64 {
        lock(&self.inner).count
    }

    /// The last failure's error ("" for none).
    pub(crate) fn last_error(&self) -> String {
        lock(&self.inner).last_error.clone()
    }
}

/// What a resumed learner needs besides the networks and the tables (`state.json`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct RunCounters {
    pub(crate) updates: u64,
    pub(crate) episodes: u64,
    pub(crate) env_steps: u64,
    pub(crate) policy_version: u64,
}

/// What a run is, fixed when the learner starts: what actors are told at hello.
pub(crate) struct RunIdentity {
    /// The run's config file as written to `RUN/config.toml`, sent to actors.
    pub(crate) config_text: String,
    pub(crate) host_id: String,
    pub(crate) replay_grpc_url: String,
    pub(crate) replay_shm_service: String,
    pub(crate) weights_shm_service: String,
    pub(crate) seed: u64,
    pub(crate) weights_every: u64,
    pub(crate) run_dir: String,
    /// This start of the run and its actor ids (`RUN/run.json`).
    pub(crate) ids: crate::service::run_dir::ActorIds,
    pub(crate) incarnation: u32,
    /// The run's id (hex; `RUN/run.json`), in every weights blob.
    pub(crate) run_id: String,
    /// Actor credentials are issued with it (checked by the server's guard).
    pub(crate) identity: tgpo_proto::identity::IdentityKey,
    pub(crate) started: Instant,
}

impl RunIdentity {
    /// The run's id as a number (in actor credentials).
    pub(crate) fn run_id_u64(&self) -> u64 {
        u64::from_str_radix(&self.run_id, 16).unwrap_or_default()
    }
}

/// The run's counters, and the marks its rates are measured from.
pub(crate) struct Counters {
    updates: AtomicU64,
    episodes: AtomicU64,
    env_steps: AtomicU64,
    /// Batches skipped for a non-finite loss or gradient.
    nonfinite_batches: AtomicU64,
    /// Local actor processes started again after they died.
    local_actor_restarts: AtomicU64,
    /// (time, updates, env steps) marks for rates.
    marks: Mutex<VecDeque<(Instant, u64, u64)>>,
}

impl Counters {
    fn new(c: RunCounters) -> Self {
        Self {
            updates: AtomicU64::new(c.updates),
            episodes: AtomicU64::new(c.episodes),
            env_steps: AtomicU64::new(c.env_steps),
            nonfinite_batches: AtomicU64::new(0),
            local_actor_restarts: AtomicU64::new(0),
            marks: Mutex::default(),
        }
    }

    pub(crate) fn updates(&self) -> u64 {
        self.updates.load(Ordering::Relaxed)
    }

    pub(crate) fn set_updates(&self, n: u64) {
        self.updates.store(n, Ordering::Relaxed);
    }

    pub(crate) fn episodes(&self) -> u64 {
        self.episodes.load(Ordering::Relaxed)
    }

    pub(crate) fn env_steps(&self) -> u64 {
        self.env_steps.load(Ordering::Relaxed)
    }

    /// An accepted report's episodes and control steps.
    fn add_report(&self, episodes: u64, env_steps: u64) {
        // Saturating: no report can wrap a counter (each is bounded, and so is their sum).
        let add = |c: &AtomicU64, n: u64| {
            c.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |v| Some(v.saturating_add(n)))
        };
        let _ = add(&self.episodes, episodes);
        let _ = add(&self.env_steps, env_steps);
    }

    /// One more batch skipped; returns how many so far.
    pub(crate) fn nonfinite_batch(&self) -> u64 {
        self.nonfinite_batches.fetch_add(1, Ordering::Relaxed) + 1
    }

    pub(crate) fn nonfinite_batches(&self) -> u64 {
        self.nonfinite_batches.load(Ordering::Relaxed)
    }

    pub(crate) fn local_actors_restarted(&self, n: usize) {
        self.local_actor_restarts.fetch_add(n as u64, Ordering::Relaxed);
    }

    pub(crate) fn local_actor_restarts(&self) -> u64 {
        self.local_actor_restarts.load(Ordering::Relaxed)
    }

    /// (updates/s, env steps/s) over the last ~10 s.
    pub(crate) fn rates(&self) -> (f64, f64) {
        let now = (Instant::now(), self.updates(), self.env_steps());
        let mut marks = lock(&self.marks);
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
}

/// How training goes: the last update's figures, the scheduled checkpoints, and why training
/// cannot go on (if it cannot).
#[derive(Default)]
pub(crate) struct TrainingRecord {
    last_update: Mutex<LastUpdate>,
    checkpoints: Mutex<CheckpointLog>,
    cannot_train: Mutex<Option<String>>,
    /// Writes of the best policy (`checkpoints/best_policy.safetensors`, its record, its jump).
    pub(crate) best_writes: WriteFailures,
}

impl TrainingRecord {
    pub(crate) fn last_update(&self) -> LastUpdate {
        *lock(&self.last_update)
    }

    pub(crate) fn set_last_update(&self, u: LastUpdate) {
        *lock(&self.last_update) = u;
    }

    pub(crate) fn checkpoint_ok(&self, set: String) {
        lock(&self.checkpoints).ok(set);
    }

    pub(crate) fn checkpoint_failed(&self, e: &anyhow::Error) {
        lock(&self.checkpoints).failed(e);
    }

    /// How the scheduled checkpoints went, as of now.
    pub(crate) fn checkpoints(&self) -> CheckpointLog {
        lock(&self.checkpoints).clone()
    }

    /// Why training cannot go on (None: it can).
    pub(crate) fn cannot_train(&self) -> Option<String> {
        lock(&self.cannot_train).clone()
    }

    pub(crate) fn set_cannot_train(&self, why: Option<String>) {
        if let Some(w) = &why {
            tracing::error!("training cannot go on: {w}");
        }
        *lock(&self.cannot_train) = why;
    }
}

/// Everything the learner's threads share, by owner.
pub(crate) struct Shared {
    pub(crate) run: RunIdentity,
    pub(crate) counters: Counters,
    pub(crate) actors: ActorRegistry,
    pub(crate) policy: PolicyBoard,
    pub(crate) episodes: EpisodeLog,
    pub(crate) training: TrainingRecord,
    /// A standalone replay's availability (`None`: the tables are in this process).
    pub(crate) replay_away: Option<Arc<super::source::ReplayAway>>,
    /// The refusals of this learner's server, and what its listeners counted.
    pub(crate) auth: Arc<tgpo_proto::auth::Refusals>,
    /// Transitions the replay has stored from an actor (what its episodes are counted against).
    stored: StoredFn,
    /// Validation reports refused: out of range (claims waiting for the quorum are not).
    validations_refused: AtomicU64,
    /// The run folder's log lines that could not be written (`RunDir::failures`).
    pub(crate) log_writes: Arc<WriteFailures>,
    pub(crate) listen: Arc<tgpo_proto::listen::ListenerCounts>,
    /// WatchPolicy streams open, within `security.max_watch_streams` (and per address).
    pub(crate) watch: Arc<tgpo_proto::listen::Slots>,
    /// Cancelled when the run ends (a signal, a limit reached, an error): every thread and
    /// task of the learner watches it, and actors hear of it in their next report's answer.
    pub(crate) cancel: CancellationToken,
}

pub(crate) fn unix_ms() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

/// Transitions the replay has stored from actor `id`, as far as the learner knows.
pub(crate) type StoredFn = Arc<dyn Fn(u32) -> u64 + Send + Sync>;

/// The rest of what [`Shared::new`] needs beside the run's identity.
pub(crate) struct SharedParts {
    pub(crate) counters: RunCounters,
    pub(crate) blob: Vec<u8>,
    pub(crate) limits: tgpo_proto::config::SecurityConfig,
    pub(crate) replay_away: Option<Arc<super::source::ReplayAway>>,
    pub(crate) auth: Arc<tgpo_proto::auth::Refusals>,
    pub(crate) stored: StoredFn,
    pub(crate) log_writes: Arc<WriteFailures>,
    pub(crate) listen: Arc<tgpo_proto::listen::ListenerCounts>,
    pub(crate) cancel: CancellationToken,
}

impl Shared {
    pub(crate) fn new(run: RunIdentity, p: SharedParts) -> Self {
        Self {
            run,
            counters: Counters::new(p.counters),
            actors: ActorRegistry::new(&p.limits),
            policy: PolicyBoard::new(p.counters.policy_version, p.blob),
            episodes: EpisodeLog::default(),
            training: TrainingRecord::default(),
            replay_away: p.replay_away,
            auth: p.auth,
            stored: p.stored,
            validations_refused: AtomicU64::new(0),
            log_writes: p.log_writes,
            listen: p.listen,
            watch: tgpo_proto::listen::Slots::new(
                p.limits.max_watch_streams,
                p.limits.max_watch_streams_per_ip,
            ),
            cancel: p.cancel,
        }
    }

    pub(crate) fn counters(&self) -> RunCounters {
        RunCounters {
            updates: self.counters.updates(),
            episodes: self.counters.episodes(),
            env_steps: self.counters.env_steps(),
            policy_version: self.policy.version(),
        }
    }

    pub(crate) fn stopping(&self) -> bool {
        self.cancel.is_cancelled()
    }

    /// Records an actor's report in the registry, unless it comes faster than
    /// `security.reports_per_s` allows (then nothing of it counts); the counters and the
    /// episode log get what the actor's stored transitions back (docs/SECURITY.md "Identity").
    pub(crate) fn report(&self, r: &tgpo_proto::pb::ReportRequest) -> Result<(), String> {
        let credited = self.actors.report(r, self.stopping(), (self.stored)(r.actor_id))?;
        self.counters.add_report(credited.episodes.len() as u64, credited.env_steps);
        self.episodes.record(r.actor_id, &credited.episodes);
        Ok(())
    }

    /// One validation report refused; how many so far.
    pub(crate) fn validation_refused(&self) -> u64 {
        self.validations_refused.fetch_add(1, Ordering::Relaxed) + 1
    }

    pub(crate) fn validations_refused(&self) -> u64 {
        self.validations_refused.load(Ordering::Relaxed)
    }

    pub(crate) fn actor_statuses(&self) -> Vec<tgpo_proto::pb::ActorStatus> {
        self.actors.statuses(self.policy.version(), self.counters.updates(), self.run.weights_every)
    }

    /// Whether a standalone replay is away now.
    pub(crate) fn replay_is_away(&self) -> bool {
        self.replay_away.as_ref().is_some_and(|a| a.is_away())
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
