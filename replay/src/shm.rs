//! Shared-memory ingest over iceoryx2 for actors on the replay's host.
//!
//! One publish-subscribe service carries slices of [`ShmTransition`] (up to
//! [`MAX_ROWS_PER_SAMPLE`] per sample) with a [`ShmHeader`]; an event service of the same name
//! wakes the replay's subscriber thread. Publishers use `RetryUntilDelivered`: when the
//! subscriber's buffer is full (the tables are waiting for the rate limiter) a send waits rather
//! than dropping data. iceoryx2 checks the payload type's name, size and alignment when a port
//! opens the service, so a process built for another layout cannot connect.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use tgpo_proto::convert::Reason;
use tgpo_proto::shm::{ShmHeader, ShmTransition};
use tgpo_proto::LAYOUT_VERSION;

use crate::error::{ReplayError, Result};
use crate::replay::{Replay, Transport};

type Svc = ipc::Service;
/// The transitions service's port factory.
type Transitions = publish_subscribe::PortFactory<Svc, [ShmTransition], ShmHeader>;

/// Rows in one shared-memory sample (1 MiB).
pub const MAX_ROWS_PER_SAMPLE: usize = 4096;
/// Samples the subscriber can hold before publishers wait.
const SUBSCRIBER_BUFFER: usize = 16;
const MAX_PUBLISHERS: usize = 64;
const MAX_NODES: usize = 128;
/// How long a send waits for a subscriber to take its sample.
pub const DELIVERY_TIMEOUT: Duration = Duration::from_secs(10);

fn shm_err(service: &str, e: impl std::fmt::Debug) -> ReplayError {
    ReplayError::Shm { service: service.into(), message: format!("{e:?}") }
}

fn node(service: &str) -> Result<Node<Svc>> {
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(|e| shm_err(service, e))
}

/// Both services, opened (or created) with the same settings by every side.
fn open(node: &Node<Svc>, service: &str) -> Result<(Transitions, event::PortFactory<Svc>)> {
    let name = ServiceName::new(service).map_err(|e| shm_err(service, e))?;
    let pubsub = node
        .service_builder(&name)
        .publish_subscribe::<[ShmTransition]>()
        .user_header::<ShmHeader>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(4)
        .max_nodes(MAX_NODES)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .enable_safe_overflow(false)
        .open_or_create()
        .map_err(|e| shm_err(service, e))?;
    let events = node
        .service_builder(&name)
        .event()
        .max_notifiers(MAX_PUBLISHERS)
        .max_listeners(4)
        .max_nodes(MAX_NODES)
        .open_or_create()
        .map_err(|e| shm_err(service, e))?;
    Ok((pubsub, events))
}

/// An actor's side: sends rows to the replay on this host.
pub struct ShmWriter {
    service: String,
    actor_id: u32,
    seq: u64,
    publisher: Publisher<Svc, [ShmTransition], ShmHeader>,
    notifier: Notifier<Svc>,
    _node: Node<Svc>,
}

impl ShmWriter {
    pub fn connect(service: &str, actor_id: u32) -> Result<Self> {
        let node = node(service)?;
        let (pubsub, events) = open(&node, service)?;
        let publisher = pubsub
            .publisher_builder()
            .initial_max_slice_len(MAX_ROWS_PER_SAMPLE)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .create()
            .map_err(|e| shm_err(service, e))?;
        let notifier = events.notifier_builder().create().map_err(|e| shm_err(service, e))?;
        Ok(Self { service: service.into(), actor_id, seq: 0, publisher, notifier, _node: node })
    }

    /// Sends `rows` (checked by the replay on arrival). Waits while the replay's buffer is full;
    /// fails when no replay subscriber takes a sample within [`DELIVERY_TIMEOUT`], so nothing
    /// goes nowhere silently.
    pub fn send(&mut self, rows: &[ShmTransition]) -> Result<()> {
        for chunk in rows.chunks(MAX_ROWS_PER_SAMPLE) {
            let deadline = Instant::now() + DELIVERY_TIMEOUT;
            loop {
                let mut sample =
                    self.publisher.loan_slice_uninit(chunk.len()).map_err(|e| shm_err(&self.service, e))?;
                *sample.user_header_mut() = ShmHeader::new(self.actor_id, self.seq);
                let delivered =
                    sample.write_from_slice(chunk).send().map_err(|e| shm_err(&self.service, e))?;
                self.notifier.notify().map_err(|e| shm_err(&self.service, e))?;
                if delivered > 0 {
                    break;
                }
                // No subscriber, or one that has not mapped this publisher yet and whose buffer
                // is full (iceoryx2 then skips it): it connects on its next receive.
                if Instant::now() >= deadline {
                    return Err(shm_err(
                        &self.service,
                        "no replay server took the data (is one subscribed on this host?)",
                    ));
                }
                std::thread::yield_now();
            }
            self.seq += 1;
        }
        Ok(())
    }
}

/// The replay's side: a thread that drains the service into the tables.
pub struct ShmIngest {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<()>>>,
}

impl ShmIngest {
    /// Starts the subscriber thread; returns once it is subscribed.
    pub fn spawn(replay: Arc<Replay>, service: &str) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let (service, flag) = (service.to_string(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("replay-shm".into())
            .spawn(move || {
                let ports = (|| {
                    let node = node(&service)?;
                    let (pubsub, events) = open(&node, &service)?;
                    let sub = pubsub
                        .subscriber_builder()
                        .buffer_size(SUBSCRIBER_BUFFER)
                        .create()
                        .map_err(|e| shm_err(&service, e))?;
                    let listener = events.listener_builder().create().map_err(|e| shm_err(&service, e))?;
                    Ok((node, sub, listener))
                })();
                let (_node, sub, listener) = match ports {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return Ok(());
                    }
                };
                drain_loop(&replay, &service, &sub, &listener, &flag)
            })
            .map_err(|e| shm_err("replay-shm", e))?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self { stop, thread: Some(thread) }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(shm_err("replay-shm", "subscriber thread ended before it was ready")),
        }
    }

    /// Stops the thread after it has drained what is queued.
    pub fn stop(mut self) -> Result<()> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(shm_err("replay-shm", "subscriber thread panicked")),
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

fn drain_loop(
    replay: &Replay,
    service: &str,
    sub: &iceoryx2::port::subscriber::Subscriber<Svc, [ShmTransition], ShmHeader>,
    listener: &Listener<Svc>,
    stop: &AtomicBool,
) -> Result<()> {
    loop {
        let stopping = stop.load(Ordering::Acquire);
        while let Some(sample) = sub.receive().map_err(|e| shm_err(service, e))? {
            let rows = sample.payload();
            if sample.user_header().layout_version != LAYOUT_VERSION {
                replay.count_refused(Some(Reason::WrongLayout), rows.len() as u64);
                continue;
            }
            match replay.insert(rows, Transport::Shm, None) {
                Ok(_) => {}
                Err(ReplayError::Closed { .. }) => return Ok(()),
                Err(e) => return Err(e),
            }
        }
        if stopping {
            return Ok(());
        }
        // Woken by a publisher's notification, or at the latest after 50 ms to check `stop`.
        listener.timed_wait(|_| {}, Duration::from_millis(50)).map_err(|e| shm_err(service, e))?;
    }
}
