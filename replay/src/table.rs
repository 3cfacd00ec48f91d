//! One phase's table: a fixed-capacity FIFO ring of rows, sampled uniformly, paced by a
//! [`RateLimiter`].
//!
//! Threading: any number of inserters and samplers. The limiter's counters sit under one mutex
//! with a condition variable per side; rows sit under a reader-writer lock, so samplers copy in
//! parallel and an insert holds the write lock only while it copies its chunk in. Admission is
//! reserved under the mutex before rows move (inserts: `pending`; samples: counted at once), so
//! concurrent callers cannot overshoot the limiter's band.
//!
//! Surprises: a new row goes in *before* the oldest is evicted only in the sense that eviction
//! is overwriting — a full table never holds more than `capacity` rows. Sampling is with
//! replacement.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard, RwLock};
use std::time::{Duration, Instant};

use rand::Rng;
use tgpo_proto::shm::ShmTransition;

use crate::error::{ReplayError, Result};
use crate::rate_limiter::RateLimiter;
use tgpo_proto::sync::{lock, read, wait, write};

/// The limiter's counters.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
struct Counts {
    /// Rows stored since the table began (restored from checkpoints).
    inserts: u64,
    /// Rows admitted but still being copied in.
    pending: u64,
    /// Rows sampled (counted at admission).
    samples: u64,
    inserts_blocked: u64,
    samples_blocked: u64,
    closed: bool,
    /// Inserts waiting for the limiter, in arrival order: admitted first come, first served,
    /// so that no writer starves (one shared-memory server thread against many gRPC streams
    /// did, for minutes, when samples came slowly).
    queue: std::collections::VecDeque<u64>,
    next_ticket: u64,
}

#[derive(Debug, Default)]
struct Ring {
    rows: Vec<ShmTransition>,
    /// Where the next row goes once the ring is full (= the oldest row).
    next: usize,
}

/// Counters of a table at one moment (taken under its lock).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableCounts {
    pub size: usize,
    pub inserted: u64,
    pub sampled: u64,
    pub evicted: u64,
    pub inserts_blocked: u64,
    pub samples_blocked: u64,
    /// `inserted · samples_per_insert − sampled`.
    pub diff: f64,
}

/// The most rows one sample call may ask for, whatever the limiter allows.
pub const MAX_SAMPLE_BATCH: usize = 1 << 20;

pub struct Table {
    name: String,
    capacity: usize,
    limiter: RateLimiter,
    counts: Mutex<Counts>,
    can_insert: Condvar,
    can_sample: Condvar,
    ring: RwLock<Ring>,
    evicted: AtomicU64,
}

impl Table {
    pub fn new(name: impl Into<String>, capacity: usize, limiter: RateLimiter) -> Self {
        assert!(capacity > 0, "a table needs room for one row");
        Self {
            name: name.into(),
            capacity,
            limiter,
            counts: Mutex::default(),
            can_insert: Condvar::new(),
            can_sample: Condvar::new(),
            ring: RwLock::default(),
            evicted: AtomicU64::new(0),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }
    pub fn limiter(&self) -> &RateLimiter {
        &self.limiter
    }

    fn lock_counts(&self) -> MutexGuard<'_, Counts> {
        // A panic while holding the lock leaves only counters behind: keep going.
        lock(&self.counts)
    }

    /// Rows held now.
    pub fn len(&self) -> usize {
        read(&self.ring).rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn counts(&self) -> TableCounts {
        let c = self.counts_of(&self.lock_counts(), 0);
        TableCounts { size: self.len(), ..c }
    }

    /// The public view of the limiter's counters with `size` rows held.
    fn counts_of(&self, c: &Counts, size: usize) -> TableCounts {
        TableCounts {
            size,
            inserted: c.inserts,
            sampled: c.samples,
            evicted: self.evicted.load(Ordering::Relaxed),
            inserts_blocked: c.inserts_blocked,
            samples_blocked: c.samples_blocked,
            diff: self.limiter.diff(c.inserts, c.samples),
        }
    }

    /// Waits on `cv` until `ready` or the deadline; `Ok(false)` on timeout.
    fn wait<'a>(
        &self,
        mut g: MutexGuard<'a, Counts>,
        cv: &Condvar,
        deadline: Option<Instant>,
        ready: impl Fn(&Counts) -> bool,
    ) -> (MutexGuard<'a, Counts>, bool) {
        while !g.closed && !ready(&g) {
            match deadline {
                None => g = wait(cv, g, None),
                Some(d) => {
                    let now = Instant::now();
                    if now >= d {
                        return (g, false);
                    }
                    g = wait(cv, g, Some(d - now));
                }
            }
        }
        (g, true)
    }

    /// Stores `rows` in order, waiting for the rate limiter at most `timeout` (None: as long as
    /// it takes; the wait ends when the table is closed). Rows must be checked already.
    pub fn insert(&self, rows: &[ShmTransition], timeout: Option<Duration>) -> Result<()> {
        let deadline = timeout.map(|t| Instant::now() + t);
        let mut stored = 0;
        let mut blocked = false;
        for chunk in rows.chunks(self.limiter.max_insert_chunk()) {
            let n = chunk.len() as u64;
            {
                let mut g = self.lock_counts();
                let l = self.limiter;
                if !blocked && !g.closed && !l.can_insert(g.inserts + g.pending, g.samples, n) {
                    g.inserts_blocked += 1;
                    blocked = true;
                }
                let ticket = g.next_ticket;
                g.next_ticket += 1;
                g.queue.push_back(ticket);
                let (mut g, ok) = self.wait(g, &self.can_insert, deadline, |c| {
                    c.queue.front() == Some(&ticket) && l.can_insert(c.inserts + c.pending, c.samples, n)
                });
                g.queue.retain(|&t| t != ticket);
                // The next in line may go now (or, after a timeout, instead of this one).
                self.can_insert.notify_all();
                if g.closed {
                    return Err(ReplayError::Closed { table: self.name.clone(), stored });
                }
                if !ok {
                    return Err(ReplayError::InsertTimeout { table: self.name.clone(), stored });
                }
                g.pending += n;
            }
            self.write(chunk);
            stored += chunk.len();
            self.can_sample.notify_all();
        }
        Ok(())
    }

    /// Copies an admitted chunk in and commits its count under the same write lock, so that a
    /// snapshot's rows and counters agree.
    fn write(&self, chunk: &[ShmTransition]) {
        let mut ring = write(&self.ring);
        let mut evicted = 0;
        for row in chunk {
            let len = ring.rows.len();
            if len == ring.rows.capacity() && len < self.capacity {
                // Grow in steps, never past `capacity` (a doubling Vec could hold twice the rows).
                ring.rows.reserve_exact((self.capacity - len).min(len.max(4096)));
            }
            if len < self.capacity {
                ring.rows.push(*row);
            } else {
                let at = ring.next;
                ring.rows[at] = *row;
                ring.next = (at + 1) % self.capacity;
                evicted += 1;
            }
        }
        if evicted > 0 {
            self.evicted.fetch_add(evicted, Ordering::Relaxed);
        }
        let mut g = self.lock_counts();
        g.pending -= chunk.len() as u64;
        g.inserts += chunk.len() as u64;
    }

    /// Replaces `out` with `n` rows drawn uniformly (with replacement), waiting for the rate
    /// limiter at most `timeout`.
    pub fn sample(
        &self,
        n: usize,
        timeout: Option<Duration>,
        rng: &mut impl Rng,
        out: &mut Vec<ShmTransition>,
    ) -> Result<()> {
        let max = self.limiter.max_sample_batch().min(MAX_SAMPLE_BATCH);
        if n > max {
            return Err(ReplayError::BatchTooLarge { table: self.name.clone(), requested: n, max });
        }
        let deadline = timeout.map(|t| Instant::now() + t);
        {
            let l = self.limiter;
            let mut g = self.lock_counts();
            if !g.closed && !l.can_sample(g.inserts, g.samples, n as u64) {
                g.samples_blocked += 1;
            }
            let (mut g, ok) =
                self.wait(g, &self.can_sample, deadline, |c| l.can_sample(c.inserts, c.samples, n as u64));
            if g.closed {
                return Err(ReplayError::Closed { table: self.name.clone(), stored: 0 });
            }
            if !ok {
                drop(g); // lock order: never the ring while holding the counters
                return Err(ReplayError::SampleTimeout { table: self.name.clone(), size: self.len() });
            }
            g.samples += n as u64;
        }
        self.can_insert.notify_all();
        let ring = read(&self.ring);
        let len = ring.rows.len();
        if len == 0 {
            // Only after a restore of counters without rows (refused by `checkpoint::load`).
            return Err(ReplayError::SampleTimeout { table: self.name.clone(), size: 0 });
        }
        out.clear();
        out.extend((0..n).map(|_| ring.rows[rng.random_range(0..len)]));
        Ok(())
    }

    /// Wakes every waiter with [`ReplayError::Closed`]; later calls fail the same way.
    pub fn close(&self) {
        self.lock_counts().closed = true;
        self.can_insert.notify_all();
        self.can_sample.notify_all();
    }

    /// The rows oldest first and the counters, consistent with each other (inserts wait).
    pub fn snapshot(&self) -> (Vec<ShmTransition>, TableCounts) {
        let ring = read(&self.ring);
        // Not `counts()`: it would take the ring's read lock a second time, which deadlocks
        // when a writer queues in between.
        let counts = self.counts_of(&self.lock_counts(), ring.rows.len());
        let mut rows = Vec::with_capacity(ring.rows.len());
        if ring.rows.len() == self.capacity {
            rows.extend_from_slice(&ring.rows[ring.next..]);
            rows.extend_from_slice(&ring.rows[..ring.next]);
        } else {
            rows.extend_from_slice(&ring.rows);
        }
        let size = rows.len();
        (rows, TableCounts { size, ..counts })
    }

    /// Replaces the contents with `rows` (oldest first; only the newest `capacity` are kept) and
    /// the counters with `counts`.
    pub fn restore(&self, rows: &[ShmTransition], counts: &TableCounts) {
        let keep = &rows[rows.len().saturating_sub(self.capacity)..];
        let mut ring = write(&self.ring);
        ring.rows = keep.to_vec();
        ring.next = 0;
        let dropped = (rows.len() - keep.len()) as u64;
        self.evicted.store(counts.evicted + dropped, Ordering::Relaxed);
        let mut g = self.lock_counts();
        g.inserts = counts.inserted;
        g.samples = counts.sampled;
        g.inserts_blocked = counts.inserts_blocked;
        g.samples_blocked = counts.samples_blocked;
        drop(g);
        drop(ring);
        self.can_sample.notify_all();
        self.can_insert.notify_all();
    }

    /// Bytes held by the rows.
    pub fn bytes(&self) -> usize {
        read(&self.ring).rows.capacity() * std::mem::size_of::<ShmTransition>()
    }
}
