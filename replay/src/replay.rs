//! The replay service's state: one [`Table`] per phase, validation of what comes in, and the
//! counts that status reports. Both transports (shared memory, gRPC) and the embedded learner
//! go through [`Replay`].

use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use tgpo_proto::convert::{FieldError, Reason};
use tgpo_proto::pb::{self, Phase};
use tgpo_proto::shm::ShmTransition;

use tgpo_proto::config::ReplayConfig;

use crate::error::Result;
use crate::rate_limiter::RateLimiter;
use crate::shm::IngestHealth;
use crate::table::{Table, TableCounts};
use tgpo_proto::sync::lock;

/// The phases in table order.
pub const PHASES: [Phase; 2] = [Phase::TakeOff, Phase::FlightLanding];

/// Table name of a phase (as in status and checkpoints).
pub fn table_name(phase: Phase) -> &'static str {
    match phase {
        Phase::TakeOff => "take_off",
        Phase::FlightLanding => "flight_landing",
        Phase::Unspecified => "unspecified",
    }
}

/// Where a batch came from.
pub use tgpo_proto::transport::Transport;

/// What became of a batch: every row is either accepted (stored) or refused (listed).
#[derive(Debug, Default, Clone, PartialEq)]
pub struct InsertOutcome {
    pub accepted: usize,
    /// (index in the batch, why).
    pub refused: Vec<(usize, FieldError)>,
}

#[derive(Debug, Default)]
struct Refused {
    wrong_length: AtomicU64,
    not_finite: AtomicU64,
    unknown_phase: AtomicU64,
    wrong_layout: AtomicU64,
    malformed: AtomicU64,
    bad_flag: AtomicU64,
    too_large: AtomicU64,
}

impl Refused {
    fn count(&self, reason: Reason, n: u64) {
        let c = match reason {
            Reason::WrongLength => &self.wrong_length,
            Reason::NotFinite => &self.not_finite,
            Reason::UnknownPhase => &self.unknown_phase,
            Reason::BadFlag => &self.bad_flag,
            Reason::WrongLayout => &self.wrong_layout,
            Reason::TooLarge => &self.too_large,
        };
        c.fetch_add(n, Ordering::Relaxed);
    }

    fn to_pb(&self) -> pb::RefusedCounts {
        let l = |c: &AtomicU64| c.load(Ordering::Relaxed);
        pb::RefusedCounts {
            wrong_length: l(&self.wrong_length),
            not_finite: l(&self.not_finite),
            unknown_phase: l(&self.unknown_phase),
            wrong_layout: l(&self.wrong_layout),
            malformed: l(&self.malformed) + tgpo_proto::codec::malformed_count(),
            bad_flag: l(&self.bad_flag),
            too_large: l(&self.too_large),
        }
    }
}

/// Insert and sample counts at one moment, for rates.
#[derive(Debug, Clone, Copy)]
struct Mark {
    at: Instant,
    inserted: [u64; 2],
    sampled: [u64; 2],
}

/// Actors the replay keeps figures for (status); beyond it the longest unseen are forgotten.
pub const MAX_ACTORS_SEEN: usize = 65_536;

pub struct Replay {
    config: ReplayConfig,
    tables: [Table; 2],
    refused: Refused,
    by_transport: [AtomicU64; 4],
    actors: Mutex<HashMap<u32, pb::ActorSeen>>,
    marks: Mutex<Vec<Mark>>,
    started: Instant,
    /// One checkpoint save at a time (they share the temporary file).
    pub(crate) save_lock: Mutex<()>,
    /// The shared-memory ingest's health (written by its thread).
    ingest: Arc<IngestHealth>,
}

/// Window over which status computes rates.
const RATE_WINDOW: Duration = Duration::from_secs(10);

impl Replay {
    pub fn new(config: ReplayConfig) -> Result<Self> {
        let limiter = RateLimiter::from_config(&config)?;
        let tables = PHASES.map(|p| Table::new(table_name(p), config.capacity, limiter));
        Ok(Self {
            config,
            tables,
            refused: Refused::default(),
            by_transport: Default::default(),
            actors: Mutex::default(),
            marks: Mutex::default(),
            started: Instant::now(),
            save_lock: Mutex::default(),
            ingest: Arc::default(),
        })
    }

    /// The shared-memory ingest's health: down (restarting) or not, restarts, last error.
    pub fn ingest_health(&self) -> Arc<IngestHealth> {
        self.ingest.clone()
    }

    /// Rows of actor `id` stored so far (as far as this replay remembers it).
    pub fn transitions_of(&self, id: u32) -> u64 {
        lock(&self.actors).get(&id).map_or(0, |a| a.transitions)
    }

    pub fn config(&self) -> &ReplayConfig {
        &self.config
    }

    /// The table of a phase; `None` for `PHASE_UNSPECIFIED`.
    pub fn table(&self, phase: Phase) -> Option<&Table> {
        match phase {
            Phase::TakeOff => Some(&self.tables[0]),
            Phase::FlightLanding => Some(&self.tables[1]),
            Phase::Unspecified => None,
        }
    }

    pub fn tables(&self) -> &[Table; 2] {
        &self.tables
    }

    /// Counts a refusal that happened before rows could be read: a wrong layout (`rows`
    /// transitions), or a message the transport refused (`None`: one request; undecodable ones
    /// are counted by the codec).
    pub fn count_refused(&self, reason: Option<Reason>, rows: u64) {
        match reason {
            Some(r) => self.refused.count(r, rows),
            None => {
                self.refused.malformed.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Checks each row and stores the good ones in their phase's table, in order, waiting for
    /// the rate limiter as long as `timeout` allows. A refused row is counted and listed;
    /// nothing of it is stored.
    pub fn insert(
        &self,
        rows: &[ShmTransition],
        transport: Transport,
        timeout: Option<Duration>,
    ) -> Result<InsertOutcome> {
        let mut by_phase: [Vec<ShmTransition>; 2] = [Vec::new(), Vec::new()];
        let mut out = InsertOutcome::default();
        for (i, row) in rows.iter().enumerate() {
            match row.check_within(self.config.max_abs_value) {
                // Padding zeroed: equal contents give equal checkpoint digests.
                Ok(()) => by_phase[(row.phase - 1) as usize].push(ShmTransition { _pad0: [0; 2], ..*row }),
                Err(e) => {
                    self.refused.count(e.reason, 1);
                    out.refused.push((i, e));
                }
            }
        }
        for (table, rows) in self.tables.iter().zip(&by_phase) {
            if !rows.is_empty() {
                let r = table.insert(rows, timeout);
                let stored = match &r {
                    Ok(()) => rows.len(),
                    Err(
                        crate::ReplayError::InsertTimeout { stored, .. }
                        | crate::ReplayError::Closed { stored, .. },
                    ) => *stored,
                    Err(_) => 0,
                };
                out.accepted += stored;
                self.by_transport[transport.index()].fetch_add(stored as u64, Ordering::Relaxed);
                // Per actor, what was stored (the learner counts episodes against it).
                self.note_actors(&rows[..stored], transport);
                r?;
            }
        }
        Ok(out)
    }

    fn note_actors(&self, rows: &[ShmTransition], transport: Transport) {
        let Some(first) = rows.first() else { return };
        let now_ms = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64);
        let mut actors = lock(&self.actors);
        let mut note = |id: u32, n: u64| {
            let a = actors.entry(id).or_insert_with(|| pb::ActorSeen { actor_id: id, ..Default::default() });
            a.last_seen_unix_ms = now_ms;
            a.transitions += n;
            a.transport = transport.name().into();
        };
        if rows.iter().all(|r| r.actor_id == first.actor_id) {
            note(first.actor_id, rows.len() as u64);
        } else {
            for r in rows {
                note(r.actor_id, 1);
            }
        }
        // Actor ids come from peers: the longest unseen quarter goes beyond the bound.
        if actors.len() > MAX_ACTORS_SEEN {
            let mut seen: Vec<u64> = actors.values().map(|a| a.last_seen_unix_ms).collect();
            seen.sort_unstable();
            let cut = seen[seen.len() / 4];
            actors.retain(|_, a| a.last_seen_unix_ms > cut);
        }
    }

    /// Closes both tables: every waiting insert and sample returns `Closed`.
    pub fn close(&self) {
        for t in &self.tables {
            t.close();
        }
    }

    /// Counters of both tables, in [`PHASES`] order.
    pub fn counts(&self) -> [TableCounts; 2] {
        [self.tables[0].counts(), self.tables[1].counts()]
    }

    /// Rows stored through a transport.
    pub fn inserted_by(&self, transport: Transport) -> u64 {
        self.by_transport[transport.index()].load(Ordering::Relaxed)
    }

    pub fn status(&self) -> pb::ReplayStatus {
        let counts = self.counts();
        let now = Mark {
            at: Instant::now(),
            inserted: counts.map(|c| c.inserted),
            sampled: counts.map(|c| c.sampled),
        };
        let then = {
            let mut marks = lock(&self.marks);
            // Keep the newest mark older than the window and all younger ones.
            let old = marks.iter().rposition(|m| now.at.duration_since(m.at) > RATE_WINDOW);
            if let Some(i) = old {
                marks.drain(..i);
            }
            marks.push(now);
            marks[0]
        };
        let dt = now.at.duration_since(then.at).as_secs_f64();
        let rate = |a: u64, b: u64| if dt > 0.0 { (a - b) as f64 / dt } else { 0.0 };
        let tables = self
            .tables
            .iter()
            .zip(counts)
            .enumerate()
            .map(|(i, (t, c))| {
                let l = t.limiter();
                pb::TableStatus {
                    name: t.name().into(),
                    size: c.size as u64,
                    capacity: t.capacity() as u64,
                    inserted: c.inserted,
                    sampled: c.sampled,
                    evicted: c.evicted,
                    insert_rate: rate(now.inserted[i], then.inserted[i]),
                    sample_rate: rate(now.sampled[i], then.sampled[i]),
                    bytes: t.bytes() as u64,
                    limiter: Some(pb::RateLimiterStatus {
                        samples_per_insert: l.samples_per_insert(),
                        min_size_to_sample: l.min_size_to_sample(),
                        min_diff: l.min_diff(),
                        max_diff: l.max_diff(),
                        diff: c.diff,
                        inserts_blocked: c.inserts_blocked,
                        samples_blocked: c.samples_blocked,
                    }),
                }
            })
            .collect();
        let mut actors: Vec<_> = lock(&self.actors).values().cloned().collect();
        actors.sort_by_key(|a| a.actor_id);
        pb::ReplayStatus {
            layout: Some(tgpo_proto::layout()),
            tables,
            refused: Some(self.refused.to_pb()),
            actors,
            shm_inserted: self.inserted_by(Transport::Shm),
            grpc_inserted: self.inserted_by(Transport::Grpc),
            uptime_s: self.started.elapsed().as_secs_f64(),
            peak_rss_bytes: tgpo_proto::host::peak_rss_bytes(),
            shm_ingest_down: self.ingest.is_down(),
            shm_ingest_restarts: self.ingest.restarts(),
            shm_ingest_error: self.ingest.last_error(),
            ..Default::default()
        }
    }
}
