//! Shared-memory ingest over iceoryx2 for actors on the replay's host.
//!
//! One request-response service: a request is a slice of up to [`MAX_ROWS_PER_SAMPLE`]
//! [`ShmTransition`]s with a [`ShmHeader`], answered by a [`ShmAck`] once the rows are in the
//! tables. An event service of the same name wakes the replay's server thread. The writer keeps
//! at most [`WINDOW`] batches in flight and [`ShmWriter::flush`] waits for every answer, so an
//! actor knows what was stored and can exit without losing a batch still in its shared memory.
//! While the tables wait for the rate limiter the answers wait too: that is the backpressure.
//! iceoryx2 checks payload type names, sizes and alignments when a port opens the service, so
//! a process built for another layout cannot connect.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::pending_response::PendingResponse;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, request_response};
use tgpo_proto::convert::Reason;
use tgpo_proto::shm::{ShmAck, ShmHeader, ShmTransition};
use tgpo_proto::LAYOUT_VERSION;

use crate::error::{ReplayError, Result};
use crate::replay::{Replay, Transport};

type Svc = ipc::Service;
/// The transitions service's port factory.
type Transitions = request_response::PortFactory<Svc, [ShmTransition], ShmHeader, ShmAck, ()>;
type Pending = PendingResponse<Svc, [ShmTransition], ShmHeader, ShmAck, ()>;

/// Rows in one shared-memory request (1 MiB).
pub const MAX_ROWS_PER_SAMPLE: usize = 4096;
/// Requests a writer keeps in flight before it waits for the oldest answer.
pub const WINDOW: usize = 8;
const MAX_CLIENTS: usize = 64;
const MAX_NODES: usize = 128;
/// How long a writer waits for a replay server to take a request.
pub const DELIVERY_TIMEOUT: Duration = Duration::from_secs(30);
/// How long a writer waits for the answer of a connected server (the rate limiter may hold
/// inserts while a slow learner catches up).
pub const ANSWER_TIMEOUT: Duration = Duration::from_secs(600);

fn shm_err(service: &str, e: impl std::fmt::Debug) -> ReplayError {
    ReplayError::Shm { service: service.into(), message: format!("{e:?}") }
}

fn node(service: &str) -> Result<Node<Svc>> {
    // iceoryx2 warns on every start that it has no config file; its defaults are what we use.
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| set_log_level(LogLevel::Error));
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| shm_err(service, e))
}

/// Both services, opened (or created) with the same settings by every side.
fn open(node: &Node<Svc>, service: &str) -> Result<(Transitions, event::PortFactory<Svc>)> {
    let name = ServiceName::new(service).map_err(|e| shm_err(service, e))?;
    let rr = node
        .service_builder(&name)
        .request_response::<[ShmTransition], ShmAck>()
        .request_user_header::<ShmHeader>()
        .max_clients(MAX_CLIENTS)
        // One server: iceoryx2 delivers a request to every server, so a second replay on the
        // same service would store every row twice; it fails at start instead.
        .max_servers(1)
        .max_nodes(MAX_NODES)
        .max_active_requests_per_client(WINDOW)
        .max_response_buffer_size(2)
        .enable_fire_and_forget_requests(false)
        .open_or_create()
        .map_err(|e| shm_err(service, e))?;
    let events = node
        .service_builder(&name)
        .event()
        .max_notifiers(MAX_CLIENTS)
        .max_listeners(4)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| shm_err(service, e))?;
    Ok((rr, events))
}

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
    in_flight: VecDeque<(u64, Pending)>,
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
                    self.in_flight.push_back((self.seq, pending));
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
        let Some((seq, pending)) = self.in_flight.front() else { return Ok(()) };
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

/// The replay's side: a thread that answers requests by storing their rows.
pub struct ShmIngest {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<()>>>,
}

impl ShmIngest {
    /// Starts the server thread; returns once it is serving.
    pub fn spawn(replay: Arc<Replay>, service: &str) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let (service, flag) = (service.to_string(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("replay-shm".into())
            .spawn(move || {
                let ports = (|| {
                    let node = node(&service)?;
                    let (rr, events) = open(&node, &service)?;
                    let server = rr.server_builder().create().map_err(|e| shm_err(&service, e))?;
                    let listener = events.listener_builder().create().map_err(|e| shm_err(&service, e))?;
                    Ok((node, server, listener))
                })();
                let (_node, server, listener) = match ports {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return Ok(());
                    }
                };
                serve_loop(&replay, &service, &server, &listener, &flag)
            })
            .map_err(|e| shm_err("replay-shm", e))?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self { stop, thread: Some(thread) }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(shm_err("replay-shm", "server thread ended before it was ready")),
        }
    }

    /// Stops the thread after it has answered what is queued.
    pub fn stop(mut self) -> Result<()> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(shm_err("replay-shm", "server thread panicked")),
            None => Ok(()),
        }
    }
}

impl Drop for ShmIngest {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve_loop(
    replay: &Replay,
    service: &str,
    server: &Server<Svc, [ShmTransition], ShmHeader, ShmAck, ()>,
    listener: &Listener<Svc>,
    stop: &AtomicBool,
) -> Result<()> {
    loop {
        let stopping = stop.load(Ordering::Acquire);
        // Everything waiting, served round-robin over writers: iceoryx2 hands out requests in
        // connection order, so a writer that always has one queued would starve the others
        // while the rate limiter makes each insert wait (seen with two actors).
        let mut queued = Vec::new();
        while let Some(active) = server.receive().map_err(|e| shm_err(service, e))? {
            queued.push(active);
        }
        let mut turn: std::collections::HashMap<u32, usize> = std::collections::HashMap::new();
        let mut order: Vec<(usize, usize)> = queued
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let k = turn.entry(a.user_header().actor_id).or_insert(0);
                *k += 1;
                (*k, i)
            })
            .collect();
        order.sort_unstable();
        let mut queued: Vec<Option<_>> = queued.into_iter().map(Some).collect();
        for (_, i) in order {
            let Some(active) = queued[i].take() else { continue };
            let rows = active.payload();
            let header = *active.user_header();
            let ack = if header.layout_version != LAYOUT_VERSION {
                replay.count_refused(Some(Reason::WrongLayout), rows.len() as u64);
                ShmAck::new(header.seq, 0, rows.len() as u32, Some((0, "layout_version")))
            } else {
                match replay.insert(rows, Transport::Shm, None) {
                    Ok(out) => {
                        let first = out.refused.first().map(|(i, e)| (*i as u32, e.field.as_str()));
                        ShmAck::new(header.seq, out.accepted as u32, out.refused.len() as u32, first)
                    }
                    // Closed while waiting: no answer; the writer sees the server go away.
                    Err(ReplayError::Closed { .. }) => return Ok(()),
                    Err(e) => return Err(e),
                }
            };
            // A writer that went away no longer needs its answer.
            let _ = active.send_copy(ack);
        }
        if stopping {
            return Ok(());
        }
        // Woken by a writer's notification, or at the latest after 50 ms to check `stop`.
        listener.timed_wait(|_| {}, Duration::from_millis(50)).map_err(|e| shm_err(service, e))?;
    }
}
