//! The shared-memory writer actors use: sends rows to the replay on this host over the
//! transitions channel (`crate::shm`) and collects its answers. At most [`WINDOW`] batches are
//! in flight and [`ShmWriter::flush`] waits for every answer, so an actor knows what was stored
//! and can exit without losing a batch still in its shared memory. While the tables wait for the
//! rate limiter the answers wait too: that is the backpressure.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use iceoryx2::port::client::Client;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::shm::{
    node, open, shm_err, Pending, ShmAck, ShmError, ShmHeader, ShmTransition, Svc, Transitions,
    ANSWER_TIMEOUT, DELIVERY_TIMEOUT, MAX_ROWS_PER_SAMPLE, WINDOW,
};

type Result<T> = std::result::Result<T, ShmError>;

/// Stored and refused rows, as answered.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Acked {
    pub batches: u64,
    pub accepted: u64,
    pub refused: u64,
}

/// An actor's side: sends rows to the replay on this host and collects its answers.
pub struct ShmWriter {
    service: String,
    actor_id: u32,
    seq: u64,
    /// Sent and not yet answered: (seq, rows, the answer's port).
    in_flight: VecDeque<(u64, usize, Pending)>,
    /// Rows handed to the replay so far (answered or not).
    handed: u64,
    acked: Acked,
    client: Client<Svc, [ShmTransition], ShmHeader, ShmAck, ()>,
    notifier: Notifier<Svc>,
    rr: Transitions,
    _node: Node<Svc>,
}

impl ShmWriter {
    pub fn connect(service: &str, actor_id: u32) -> Result<Self> {
        let node = node(service)?;
        let (rr, events) = open(&node, service)?;
        let client = rr
            .client_builder()
            .initial_max_slice_len(MAX_ROWS_PER_SAMPLE)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(|e| shm_err(service, e))?;
        let notifier = events.notifier_builder().create().map_err(|e| shm_err(service, e))?;
        if rr.dynamic_config().number_of_servers() == 0 {
            return Err(shm_err(service, "no replay server is serving this service on this host"));
        }
        Ok(Self {
            service: service.into(),
            actor_id,
            seq: 0,
            in_flight: VecDeque::new(),
            handed: 0,
            acked: Acked::default(),
            client,
            notifier,
            rr,
            _node: node,
        })
    }

    /// What the replay has answered so far.
    pub fn acked(&self) -> Acked {
        self.acked
    }

    /// Rows sent and not answered: after an error, the replay may or may not have stored them.
    pub fn unanswered(&self) -> u64 {
        self.in_flight.iter().map(|&(_, rows, _)| rows as u64).sum()
    }

    /// Rows handed to the replay so far, answered or not. After a failed [`ShmWriter::send`],
    /// the rows of that call beyond what this grew by never left this process.
    pub fn handed(&self) -> u64 {
        self.handed
    }

    /// Sends `rows` (checked by the replay on arrival), waiting for answers while [`WINDOW`]
    /// requests are in flight. Fails when no replay server takes a request within
    /// [`DELIVERY_TIMEOUT`], so nothing goes nowhere silently.
    pub fn send(&mut self, rows: &[ShmTransition]) -> Result<()> {
        for chunk in rows.chunks(MAX_ROWS_PER_SAMPLE) {
            while self.in_flight.len() >= WINDOW {
                self.wait_oldest()?;
            }
            let deadline = Instant::now() + DELIVERY_TIMEOUT;
            loop {
                let mut req =
                    self.client.loan_slice_uninit(chunk.len()).map_err(|e| shm_err(&self.service, e))?;
                *req.user_header_mut() = ShmHeader::new(self.actor_id, self.seq);
                let pending = req.write_from_slice(chunk).send().map_err(|e| shm_err(&self.service, e))?;
                self.notifier.notify().map_err(|e| shm_err(&self.service, e))?;
                if pending.number_of_server_connections() > 0 {
                    self.in_flight.push_back((self.seq, chunk.len(), pending));
                    self.handed += chunk.len() as u64;
                    break;
                }
                // No server at all (the replay went away): fail now, the caller reconnects.
                // A server that has not mapped this client yet and whose buffer is full is
                // skipped by iceoryx2: it connects on its next receive, so retry.
                if self.rr.dynamic_config().number_of_servers() == 0 {
                    return Err(shm_err(&self.service, "the replay server went away"));
                }
                if Instant::now() >= deadline {
                    return Err(shm_err(
                        &self.service,
                        "no replay server took the data (is one running on this host?)",
                    ));
                }
                std::thread::yield_now();
            }
            self.seq += 1;
        }
        Ok(())
    }

    /// Waits until every request sent has been answered.
    pub fn flush(&mut self) -> Result<Acked> {
        while !self.in_flight.is_empty() {
            self.wait_oldest()?;
        }
        Ok(self.acked)
    }

    fn wait_oldest(&mut self) -> Result<()> {
        let Some((seq, _, pending)) = self.in_flight.front() else { return Ok(()) };
        let t0 = Instant::now();
        let mut spins = 0u32;
        let ack = loop {
            // Read the connection state first: the server answers, then lets go of the request,
            // so an answer may arrive between a failed receive and a disconnected check.
            let connected = pending.is_connected();
            if let Some(r) = pending.receive().map_err(|e| shm_err(&self.service, e))? {
                break *r.payload();
            }
            if !connected || t0.elapsed() > ANSWER_TIMEOUT {
                return Err(shm_err(
                    &self.service,
                    format!("no answer for batch {seq}: the replay server went away"),
                ));
            }
            // Answers usually take microseconds; back off to a 50 µs poll for long waits
            // (the rate limiter holding inserts).
            spins += 1;
            if spins < 200 {
                std::thread::yield_now();
            } else {
                std::thread::sleep(Duration::from_micros(50));
            }
        };
        if ack.seq != *seq {
            return Err(shm_err(
                &self.service,
                format!("answer for batch {} while waiting for {seq}", ack.seq),
            ));
        }
        self.in_flight.pop_front();
        self.acked.batches += 1;
        self.acked.accepted += ack.accepted as u64;
        self.acked.refused += ack.refused as u64;
        Ok(())
    }
}

impl Drop for ShmWriter {
    fn drop(&mut self) {
        // A batch still in flight lives in this process's shared memory: wait for its answer.
        let _ = self.flush();
    }
}
