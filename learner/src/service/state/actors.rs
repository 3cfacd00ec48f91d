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
    Relay,
}

impl Role {
    /// The role a Hello or a Report names.
    pub(crate) fn of(evaluator: bool, relay: bool) -> Self {
        match (evaluator, relay) {
            (true, _) => Role::Evaluate,
            (false, true) => Role::Relay,
            (false, false) => Role::Train,
        }
    }

    /// The role its credential carries.
    pub(crate) fn credential(self) -> tgpo_proto::identity::ActorRole {
        use tgpo_proto::identity::ActorRole;
        match self {
            Role::Train => ActorRole::Train,
            Role::Evaluate => ActorRole::Evaluate,
            Role::Relay => ActorRole::Relay,
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Role::Train => "train",
            Role::Evaluate => "evaluate",
            Role::Relay => "relay",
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
    /// Its report budget (`security.reports_per_s`).
    reports: TokenBucket,
    /// What of its claims its stored transitions back.
    backing: Backing,
}

/// A token bucket: `rate` a second on average, bursts of `burst`.
#[derive(Debug, Clone, Default)]
pub(crate) struct TokenBucket {
    budget: f64,
    at: Option<Instant>,
}

impl TokenBucket {
    /// Takes one from the budget; false when it is spent.
    pub(crate) fn spend(&mut self, rate: f64, burst: f64) -> bool {
        let filled = self.at.map_or(burst, |t| self.budget + rate * t.elapsed().as_secs_f64());
        self.at = Some(Instant::now());
        self.budget = filled.min(burst);
        if self.budget < 1.0 {
            return false;
        }
        self.budget -= 1.0;
        true
    }

    /// Whether it would be full now (forgetting it changes nothing).
    fn full(&self, rate: f64, burst: f64) -> bool {
        self.at.is_none_or(|t| self.budget + rate * t.elapsed().as_secs_f64() >= burst)
    }
}

/// Episodes an actor may have waiting for their transitions; beyond it the oldest are given up.
pub(crate) const MAX_PENDING_EPISODES: usize = 4096;
/// Episodes waiting over all actors (each ~100 bytes): beyond it a report's new ones are
/// given up on at once.
pub(crate) const MAX_PENDING_TOTAL: usize = 1 << 18;
/// Addresses whose registration budgets are tracked at once.
const MAX_HELLO_ADDRESSES: usize = 65_536;

/// An actor's claims against its stored transitions (docs/SECURITY.md "Identity"): an episode
/// counts once the replay has stored as many of the actor's transitions as it took steps
/// (beyond those earlier episodes used); control steps count up to the transitions stored.
#[derive(Debug, Clone, Default)]
struct Backing {
    /// The replay's count when last read, and the total stored since this learner started
    /// (a replay that restarted counts from 0 again: its new count adds).
    last_stored: u64,
    stored: u64,
    /// Steps of the episodes counted, and the episodes waiting.
    credited_steps: u64,
    pending: std::collections::VecDeque<pb::EpisodeReport>,
    claimed_env_steps: u64,
    credited_env_steps: u64,
}

/// What a report added to the run, as its transitions back it.
#[derive(Debug, Default)]
pub(crate) struct Credited {
    pub(crate) episodes: Vec<pb::EpisodeReport>,
    pub(crate) env_steps: u64,
}

/// Transitions an episode must have had stored to count: its steps (at least one).
fn steps_of(e: &pb::EpisodeReport) -> u64 {
    (e.steps as u64).max(e.take_off_steps as u64 + e.flight_landing_steps as u64).max(1)
}

impl Backing {
    /// Adds a report's claims; returns what now counts and how many waiting episodes were
    /// given up on (over [`MAX_PENDING_EPISODES`]).
    /// `room`: how many more may wait over all actors ([`MAX_PENDING_TOTAL`]).
    fn credit(&mut self, r: &pb::ReportRequest, stored_now: u64, room: usize) -> (Credited, u64) {
        let grew = if stored_now >= self.last_stored { stored_now - self.last_stored } else { stored_now };
        self.last_stored = stored_now;
        self.stored = self.stored.saturating_add(grew);
        let taken = r.episodes.len().min(room);
        self.pending.extend(r.episodes[..taken].iter().cloned());
        let mut given_up = (r.episodes.len() - taken) as u64;
        while self.pending.len() > MAX_PENDING_EPISODES {
            self.pending.pop_front();
            given_up += 1;
        }
        let mut out = Credited::default();
        while let Some(e) = self.pending.front() {
            let need = steps_of(e);
            if self.credited_steps.saturating_add(need) > self.stored {
                break;
            }
            self.credited_steps += need;
            out.episodes.extend(self.pending.pop_front());
        }
        self.claimed_env_steps = self.claimed_env_steps.saturating_add(r.env_steps);
        let env = self.claimed_env_steps.min(self.stored);
        out.env_steps = env.saturating_sub(self.credited_env_steps);
        self.credited_env_steps = self.credited_env_steps.max(env);
        (out, given_up)
    }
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

    fn heard(&mut self, r: &pb::ReportRequest, credited: &Credited, told_stop: bool) {
        self.acting_version = r.acting_version;
        self.episodes = self.episodes.saturating_add(credited.episodes.len() as u64);
        self.env_steps = self.env_steps.saturating_add(credited.env_steps);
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

/// The actors, within `security.max_actors`, `security.reports_per_s` and
/// `security.hellos_per_s`.
pub(crate) struct ActorRegistry {
    actors: Mutex<HashMap<u32, ActorEntry>>,
    /// Registration budgets by peer address.
    hellos: Mutex<HashMap<std::net::IpAddr, TokenBucket>>,
    max_actors: usize,
    reports_per_s: f64,
    hellos_per_s: f64,
    hellos_refused: AtomicU64,
    /// Episodes waiting over all actors (changed under the `actors` lock), and those given up
    /// on for want of stored transitions.
    waiting: std::sync::atomic::AtomicUsize,
    unbacked: AtomicU64,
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
            hellos: Mutex::default(),
            max_actors: limits.max_actors,
            reports_per_s: limits.reports_per_s,
            hellos_per_s: limits.hellos_per_s,
            hellos_refused: AtomicU64::new(0),
            waiting: Default::default(),
            unbacked: AtomicU64::new(0),
            evicted: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            lost: AtomicU64::new(0),
        }
    }

    /// Whether a peer at `ip` may register one more actor now (`security.hellos_per_s`, bursts
    /// of `max(64, 4 s worth)`); a refusal is counted.
    pub(crate) fn admit_hello(&self, ip: Option<std::net::IpAddr>) -> bool {
        let (rate, burst) = (self.hellos_per_s, (4.0 * self.hellos_per_s).max(64.0));
        let ip = ip.unwrap_or(std::net::IpAddr::V4(std::net::Ipv4Addr::UNSPECIFIED));
        let mut hellos = lock(&self.hellos);
        if hellos.len() >= MAX_HELLO_ADDRESSES && !hellos.contains_key(&ip) {
            hellos.retain(|_, b| !b.full(rate, burst));
        }
        // As many addresses registering at once as the table holds: new ones wait (bounded
        // memory, whatever number of addresses a peer has).
        let ok = (hellos.len() < MAX_HELLO_ADDRESSES || hellos.contains_key(&ip))
            && hellos.entry(ip).or_default().spend(rate, burst);
        if !ok {
            self.hellos_refused.fetch_add(1, Ordering::Relaxed);
        }
        ok
    }

    /// Registers an actor, keeping within `max_actors`: beyond it the longest silent one is
    /// dropped (counted in `evicted`).
    pub(crate) fn add(&self, id: u32, entry: ActorEntry) {
        let mut actors = lock(&self.actors);
        self.evict_for_one(&mut actors);
        if let Some(old) = actors.insert(id, entry) {
            self.give_up(old.backing.pending.len());
        }
    }

    fn evict_for_one(&self, actors: &mut HashMap<u32, ActorEntry>) {
        while actors.len() >= self.max_actors {
            let Some(oldest) = actors.iter().min_by_key(|(_, a)| a.last_heartbeat_unix_ms).map(|(id, _)| *id)
            else {
                return;
            };
            if let Some(a) = actors.remove(&oldest) {
                self.give_up(a.backing.pending.len());
            }
            self.evicted.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Records an actor's report, unless it comes faster than `reports_per_s` allows (then
    /// nothing of it counts: Err with the reason); returns what its stored transitions
    /// (`stored`, the replay's count for it) back of it and of its earlier claims.
    pub(crate) fn report(
        &self,
        r: &pb::ReportRequest,
        stopping: bool,
        stored: u64,
    ) -> Result<Credited, String> {
        let mut actors = lock(&self.actors);
        if !actors.contains_key(&r.actor_id) {
            tracing::info!(actor_id = r.actor_id, host = %r.hostname, pid = r.pid, "actor back (lost, or registered with an earlier start)");
            self.evict_for_one(&mut actors);
        }
        // An actor back after it was dropped (silent, evicted) or from an earlier start of
        // this learner: the transitions stored before now backed what it claimed then, so its
        // new claims count against those stored from now on only.
        let a = actors.entry(r.actor_id).or_insert_with(|| ActorEntry {
            hostname: r.hostname.clone(),
            pid: r.pid,
            role: Role::of(r.evaluator, r.relay),
            backing: Backing { last_stored: stored, ..Default::default() },
            ..Default::default()
        });
        if !a.reports.spend(self.reports_per_s, (4.0 * self.reports_per_s).max(2.0)) {
            self.refused.fetch_add(1, Ordering::Relaxed);
            return Err(format!(
                "actor {}: more than {} reports/s (security.reports_per_s)",
                r.actor_id, self.reports_per_s
            ));
        }
        let (waiting, before) = (self.waiting.load(Ordering::Relaxed), a.backing.pending.len());
        let (credited, given_up) = a.backing.credit(r, stored, MAX_PENDING_TOTAL.saturating_sub(waiting));
        // Changed only under the `actors` lock: the total stays exact.
        self.waiting.store(waiting + a.backing.pending.len() - before, Ordering::Relaxed);
        self.unbacked.fetch_add(given_up, Ordering::Relaxed);
        a.heard(r, &credited, stopping);
        Ok(credited)
    }

    /// A dropped actor's waiting episodes (under the `actors` lock).
    fn give_up(&self, n: usize) {
        self.waiting.fetch_sub(n, Ordering::Relaxed);
        self.unbacked.fetch_add(n as u64, Ordering::Relaxed);
    }

    /// Episodes waiting for their transitions, over all actors; and those given up on.
    pub(crate) fn episodes_pending(&self) -> u64 {
        self.waiting.load(Ordering::Relaxed) as u64
    }

    pub(crate) fn episodes_unbacked(&self) -> u64 {
        self.unbacked.load(Ordering::Relaxed)
    }

    pub(crate) fn hellos_refused(&self) -> u64 {
        self.hellos_refused.load(Ordering::Relaxed)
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
                self.give_up(a.backing.pending.len());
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
        r.add(3, ActorEntry::default());
        let report =
            pb::ReportRequest { actor_id: 3, episodes: vec![Default::default()], ..Default::default() };
        // A burst of 4 s worth, then refusals.
        let ok = (0..10).filter(|_| r.report(&report, false, 1000).is_ok()).count();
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

    fn episode(steps: u32) -> pb::EpisodeReport {
        pb::EpisodeReport { steps, ..Default::default() }
    }

    #[test]
    fn episodes_count_only_as_far_as_stored_transitions_back_them() {
        let r = registry(8, 100.0);
        r.add(1, ActorEntry::default());
        let claim = |episodes: Vec<pb::EpisodeReport>, env_steps: u64| pb::ReportRequest {
            actor_id: 1,
            episodes,
            env_steps,
            ..Default::default()
        };
        // 4,096 claimed episodes of 100 steps with 250 transitions stored: two count.
        let c = r.report(&claim(vec![episode(100); 4096], 1 << 20), false, 250).unwrap();
        assert_eq!((c.episodes.len(), c.env_steps), (2, 250));
        assert_eq!(r.episodes_pending(), 4094);
        // The replay stores more: the waiting ones count as far as it goes.
        let c = r.report(&claim(vec![], 0), false, 1000).unwrap();
        assert_eq!((c.episodes.len(), c.env_steps), (8, 750));
        // A replay that restarted counts from 0 again: what it stores now adds.
        let c = r.report(&claim(vec![], 0), false, 300).unwrap();
        assert_eq!(c.episodes.len(), 3);
        // Beyond MAX_PENDING_EPISODES waiting, the oldest are given up on, counted.
        r.report(&claim(vec![episode(100); 4096], 0), false, 300).unwrap();
        assert_eq!(r.episodes_pending() as usize, MAX_PENDING_EPISODES);
        assert_eq!(r.episodes_unbacked() as usize, 4094 - 8 - 3 + 4096 - MAX_PENDING_EPISODES);
        assert_eq!(r.statuses(0, 0, 1)[0].episodes, 13);
    }

    #[test]
    fn an_actor_back_after_it_was_dropped_counts_against_transitions_stored_since() {
        let r = registry(1, 100.0);
        r.add(1, ActorEntry::default());
        let claim = pb::ReportRequest { actor_id: 1, episodes: vec![episode(100)], ..Default::default() };
        assert_eq!(r.report(&claim, false, 100).unwrap().episodes.len(), 1);
        // Evicted for another; back with the same 100 stored: they backed its first claim.
        r.add(2, ActorEntry::default());
        assert_eq!(r.report(&claim, false, 100).unwrap().episodes.len(), 0);
        assert_eq!(r.report(&claim, false, 200).unwrap().episodes.len(), 1);
    }

    #[test]
    fn registrations_from_one_address_are_bounded() {
        let r = ActorRegistry::new(&SecurityConfig { hellos_per_s: 0.01, ..Default::default() });
        let (a, b) = (Some("10.0.0.1".parse().unwrap()), Some("10.0.0.2".parse().unwrap()));
        assert_eq!((0..100).filter(|_| r.admit_hello(a)).count(), 64, "a burst of 64");
        assert!(r.admit_hello(b), "another address has its own budget");
        assert_eq!(r.hellos_refused(), 36);
    }
}
