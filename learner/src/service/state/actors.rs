//! The actors this learner knows: one registry behind its lock, with each actor's report budget
//! and the counts of actors it dropped or refused.

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use tgpo_proto::config::SecurityConfig;
use tgpo_proto::pb;

use super::{lock, unix_ms};

/// What an actor process is to the run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) enum Role {
    #[default]
    Train,
    Evaluate,
}

impl Role {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Role::Train => "train",
            Role::Evaluate => "evaluate",
        }
    }
}

/// An actor's transition accounting, as of its last report.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Transitions {
    pub(crate) acked: u64,
    pub(crate) lost_unacked: u64,
    pub(crate) dropped: u64,
    pub(crate) buffered: u64,
}

/// One actor as the learner saw it last.
#[derive(Debug, Clone, Default)]
pub(crate) struct ActorEntry {
    pub(crate) hostname: String,
    pub(crate) pid: u32,
    pub(crate) transport: String,
    pub(crate) acting_version: u64,
    pub(crate) episodes: u64,
    pub(crate) env_steps: u64,
    pub(crate) last_heartbeat: Option<Instant>,
    pub(crate) last_heartbeat_unix_ms: u64,
    pub(crate) role: Role,
    pub(crate) transitions: Transitions,
    /// Has been answered `stop` (the run is over).
    pub(crate) told_stop: bool,
    /// Its report budget (a token bucket of `security.reports_per_s`) and when it was filled.
    report_budget: f64,
    budget_at: Option<Instant>,
}

impl ActorEntry {
    /// An actor that has just said hello.
    pub(crate) fn joined(hostname: String, pid: u32, role: Role) -> Self {
        Self {
            hostname,
            pid,
            role,
            last_heartbeat: Some(Instant::now()),
            last_heartbeat_unix_ms: unix_ms(),
            ..Default::default()
        }
    }

    /// Takes one report from the budget; false when the actor reports faster than `rate`.
    fn spend(&mut self, rate: f64) -> bool {
        // A token bucket: `rate` reports/s, bursts of 4 s worth.
        let burst = (4.0 * rate).max(2.0);
        let filled = self.budget_at.map_or(burst, |t| self.report_budget + rate * t.elapsed().as_secs_f64());
        self.budget_at = Some(Instant::now());
        self.report_budget = filled.min(burst);
        if self.report_budget < 1.0 {
            return false;
        }
        self.report_budget -= 1.0;
        true
    }

    fn heard(&mut self, r: &pb::ReportRequest, told_stop: bool) {
        let n = r.episodes.len() as u64;
        self.acting_version = r.acting_version;
        self.episodes = self.episodes.saturating_add(n);
        self.env_steps = self.env_steps.saturating_add(r.env_steps);
        self.transport = r.transport.clone();
        self.transitions = Transitions {
            acked: r.transitions_acked,
            lost_unacked: r.transitions_lost_unacked,
            dropped: r.transitions_dropped,
            buffered: r.transitions_buffered,
        };
        self.last_heartbeat = Some(Instant::now());
        self.last_heartbeat_unix_ms = unix_ms();
        self.told_stop = told_stop;
    }
}

/// The actors, within `security.max_actors` and `security.reports_per_s`.
pub(crate) struct ActorRegistry {
    actors: Mutex<HashMap<u32, ActorEntry>>,
    max_actors: usize,
    reports_per_s: f64,
    /// Actors dropped to keep within `max_actors`; reports refused for their rate; actors
    /// dropped after a heartbeat timeout.
    evicted: AtomicU64,
    refused: AtomicU64,
    lost: AtomicU64,
}

impl ActorRegistry {
    pub(crate) fn new(limits: &SecurityConfig) -> Self {
        Self {
            actors: Mutex::default(),
            max_actors: limits.max_actors,
            reports_per_s: limits.reports_per_s,
            evicted: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            lost: AtomicU64::new(0),
        }
    }

    /// Registers an actor, keeping within `max_actors`: beyond it the longest silent one is
    /// dropped (counted in `evicted`).
    pub(crate) fn add(&self, id: u32, entry: ActorEntry) {
        let mut actors = lock(&self.actors);
        self.evict_for_one(&mut actors);
        actors.insert(id, entry);
    }

    fn evict_for_one(&self, actors: &mut HashMap<u32, ActorEntry>) {
        while actors.len() >= self.max_actors {
            let Some(oldest) = actors.iter().min_by_key(|(_, a)| a.last_heartbeat_unix_ms).map(|(id, _)| *id)
            else {
                return;
            };
            actors.remove(&oldest);
            self.evicted.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records an actor's report, unless it comes faster than `reports_per_s` allows (then
    /// nothing of it counts: Err with the reason).
    pub(crate) fn report(&self, r: &pb::ReportRequest, stopping: bool) -> Result<(), String> {
        let mut actors = lock(&self.actors);
        if !actors.contains_key(&r.actor_id) {
            tracing::info!(actor_id = r.actor_id, host = %r.hostname, pid = r.pid, "actor back (lost, or registered with an earlier start)");
            self.evict_for_one(&mut actors);
        }
        let a = actors.entry(r.actor_id).or_insert_with(|| ActorEntry {
            hostname: r.hostname.clone(),
            pid: r.pid,
            role: if r.evaluator { Role::Evaluate } else { Role::Train },
            ..Default::default()
        });
        if !a.spend(self.reports_per_s) {
            self.refused.fetch_add(1, Ordering::Relaxed);
            return Err(format!(
                "actor {}: more than {} reports/s (security.reports_per_s)",
                r.actor_id, self.reports_per_s
            ));
        }
        a.heard(r, stopping);
        Ok(())
    }

    /// Drops the actors not heard from in `timeout` seconds (SIGKILLed, partitioned, their
    /// host gone) and counts them; returns how many went now.
    pub(crate) fn drop_silent(&self, timeout: f64) -> usize {
        let mut actors = lock(&self.actors);
        let before = actors.len();
        actors.retain(|id, a| {
            let silent = a.last_heartbeat.is_none_or(|t| t.elapsed().as_secs_f64() > timeout);
            if silent {
                tracing::warn!(actor_id = id, host = %a.hostname, pid = a.pid, "no report for {timeout} s: actor counted lost");
            }
            !silent
        });
        let gone = before - actors.len();
        self.lost.fetch_add(gone as u64, Ordering::Relaxed);
        gone
    }

    /// Actors heard from in the last `recent` seconds that have not yet been told to stop.
    pub(crate) fn not_told(&self, recent: f64) -> usize {
        lock(&self.actors)
            .values()
            .filter(|a| !a.told_stop && a.last_heartbeat.is_some_and(|t| t.elapsed().as_secs_f64() < recent))
            .count()
    }

    pub(crate) fn evicted(&self) -> u64 {
        self.evicted.load(Ordering::Relaxed)
    }

    pub(crate) fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }

    pub(crate) fn lost(&self) -> u64 {
        self.lost.load(Ordering::Relaxed)
    }

    /// Each actor's status, by id, against the newest `version` after `updates` updates.
    pub(crate) fn statuses(&self, version: u64, updates: u64, weights_every: u64) -> Vec<pb::ActorStatus> {
        let actors = lock(&self.actors);
        let mut out: Vec<_> = actors
            .iter()
            .map(|(id, a)| pb::ActorStatus {
                actor_id: *id,
                hostname: a.hostname.clone(),
                pid: a.pid,
                transport: a.transport.clone(),
                acting_version: a.acting_version,
                policy_lag_versions: version.saturating_sub(a.acting_version) / weights_every.max(1),
                policy_lag_updates: updates.saturating_sub(a.acting_version),
                episodes: a.episodes,
                env_steps: a.env_steps,
                last_heartbeat_unix_ms: a.last_heartbeat_unix_ms,
                seconds_since_heartbeat: a.last_heartbeat.map(|t| t.elapsed().as_secs_f64()),
                role: a.role.name().into(),
                transitions_acked: a.transitions.acked,
                transitions_lost_unacked: a.transitions.lost_unacked,
                transitions_dropped: a.transitions.dropped,
                transitions_buffered: a.transitions.buffered,
            })
            .collect();
        out.sort_by_key(|a| a.actor_id);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn registry(max_actors: usize, reports_per_s: f64) -> ActorRegistry {
        ActorRegistry::new(&SecurityConfig { max_actors, reports_per_s, ..Default::default() })
    }

    #[test]
    fn reports_beyond_the_budget_are_refused_and_counted() {
        let r = registry(8, 1.0);
        let report =
            pb::ReportRequest { actor_id: 3, episodes: vec![Default::default()], ..Default::default() };
        // A burst of 4 s worth, then refusals.
        let ok = (0..10).filter(|_| r.report(&report, false).is_ok()).count();
        assert_eq!(ok, 4);
        assert_eq!(r.refused(), 6);
        assert_eq!(r.statuses(0, 0, 1)[0].episodes, 4, "refused reports did not count");
    }

    #[test]
    fn beyond_max_actors_the_longest_silent_is_evicted() {
        let r = registry(2, 10.0);
        for id in 1..=3 {
            r.add(id, ActorEntry { last_heartbeat_unix_ms: id as u64, ..Default::default() });
        }
        let ids: Vec<u32> = r.statuses(0, 0, 1).iter().map(|a| a.actor_id).collect();
        assert_eq!(ids, vec![2, 3]);
        assert_eq!(r.evicted(), 1);
    }
}
