//! Shared-memory ingest over iceoryx2 for actors on the replay's host: a thread that answers
//! the transitions channel (`tgpo_proto::shm`) by storing each request's rows. iceoryx2 checks
//! payload type names, sizes and alignments when a port opens the service, so a process built
//! for another layout cannot connect.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::server::Server;
use tgpo_proto::convert::Reason;
use tgpo_proto::shm::{node, open, shm_err, ShmAck, ShmHeader, ShmTransition, Svc};
use tgpo_proto::sync::lock;
use tgpo_proto::LAYOUT_VERSION;
use tracing::warn;

use crate::error::{ReplayError, Result};
use crate::replay::{Replay, Transport};

/// The ingest's health, owned by the [`Replay`] it feeds (status, metrics, readiness).
#[derive(Debug, Default)]
pub struct IngestHealth {
    down: AtomicBool,
    restarts: AtomicU64,
    last_error: Mutex<String>,
}

impl IngestHealth {
    /// Down now: restarting after an error.
    pub fn is_down(&self) -> bool {
        self.down.load(Ordering::Acquire)
    }

    pub fn restarts(&self) -> u64 {
        self.restarts.load(Ordering::Relaxed)
    }

    pub fn last_error(&self) -> String {
        lock(&self.last_error).clone()
    }

    fn went_down(&self, e: &ReplayError) {
        warn!("shared-memory ingest failed, starting it again: {e}");
        *lock(&self.last_error) = e.to_string();
        self.down.store(true, Ordering::Release);
    }

    fn came_up(&self, again: bool) {
        if again {
            self.restarts.fetch_add(1, Ordering::Relaxed);
            warn!("shared-memory ingest serving again");
        }
        self.down.store(false, Ordering::Release);
    }
}

/// Backoff between restarts of a failed ingest: doubling from 100 ms to 2 s.
const RESTART_BACKOFF: (Duration, Duration) = (Duration::from_millis(100), Duration::from_secs(2));

/// The replay's side: a supervised thread that answers requests by storing their rows. An
/// error (iceoryx2 failing under it) does not end it: the ports are opened again with backoff,
/// and the replay's status says it is down meanwhile (docs/DESIGN.md "Shared memory").
pub struct ShmIngest {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<()>>>,
}

type Ports = (iceoryx2::node::Node<Svc>, ShmServer, Listener<Svc>);
#[cfg(test)]
type Session = Box<dyn FnOnce(&Replay, &AtomicBool) -> Result<()>>;
type ShmServer = Server<Svc, [ShmTransition], ShmHeader, ShmAck, ()>;

fn open_ports(service: &str) -> Result<Ports> {
    let node = node(service)?;
    let (rr, events) = open(&node, service)?;
    let server = rr.server_builder().create().map_err(|e| shm_err(service, e))?;
    let listener = events.listener_builder().create().map_err(|e| shm_err(service, e))?;
    Ok((node, server, listener))
}

impl ShmIngest {
    /// Starts the server thread; returns once it is serving (an error if it cannot start).
    pub fn spawn(replay: Arc<Replay>, service: &str) -> Result<Self> {
        let service = service.to_string();
        Self::supervise(replay, move || {
            let (node, server, listener) = open_ports(&service)?;
            let service = service.clone();
            Ok(move |replay: &Replay, stop: &AtomicBool| {
                let _node = node;
                serve_loop(replay, &service, &server, &listener, stop)
            })
        })
    }

    /// Runs `session` (open, then serve) until it returns Ok or `stop`; a session that fails
    /// is started again with backoff. `open` failing the first time is [`spawn`]'s error.
    fn supervise<S, F>(replay: Arc<Replay>, mut open: F) -> Result<Self>
    where
        F: FnMut() -> Result<S> + Send + 'static,
        S: FnOnce(&Replay, &AtomicBool) -> Result<()>,
    {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("replay-shm".into())
            .spawn(move || {
                let health = replay.ingest_health();
                let (mut first, mut backoff) = (true, RESTART_BACKOFF.0);
                while !flag.load(Ordering::Acquire) {
                    let failed = match open() {
                        Ok(session) => {
                            if first {
                                let _ = ready_tx.send(Ok(()));
                            }
                            health.came_up(!first);
                            backoff = RESTART_BACKOFF.0;
                            match session(&replay, &flag) {
                                Ok(()) => return Ok(()),
                                Err(e) => e,
                            }
                        }
                        Err(e) if first => {
                            let _ = ready_tx.send(Err(e));
                            return Ok(());
                        }
                        Err(e) => e,
                    };
                    health.went_down(&failed);
                    first = false;
                    wait_unless(&flag, backoff);
                    backoff = (backoff * 2).min(RESTART_BACKOFF.1);
                }
                Ok(())
            })
            .map_err(|e| shm_err("replay-shm", e))?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self { stop, thread: Some(thread) }),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(shm_err("replay-shm", "server thread ended before it was ready").into()),
        }
    }

    /// Stops the thread after it has answered what is queued.
    pub fn stop(mut self) -> Result<()> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take().map(|t| t.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(shm_err("replay-shm", "server thread panicked").into()),
            None => Ok(()),
        }
    }
}

/// Waits `d`, checking `stop` every 50 ms.
fn wait_unless(stop: &AtomicBool, d: Duration) {
    let until = std::time::Instant::now() + d;
    while !stop.load(Ordering::Acquire) && std::time::Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50).min(d));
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
    server: &ShmServer,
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
        // Woken by a writer's notification, or at the latest after 50 ms to check `stop`. A
        // signal (SIGSTOP then SIGCONT: Ctrl-Z and `fg`; a debugger) interrupts the wait:
        // that is no error, the loop goes on.
        match listener.timed_wait(|_| {}, Duration::from_millis(50)) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => return Err(shm_err(service, e).into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ReplayConfig;
    use std::time::Instant;

    /// A session that fails is started again, and the replay's health says so meanwhile.
    #[test]
    fn a_failed_ingest_is_started_again_and_reported() {
        let replay = Arc::new(Replay::new(ReplayConfig::default()).unwrap());
        let mut opened = 0;
        let ingest = ShmIngest::supervise(replay.clone(), move || {
            opened += 1;
            let n = opened;
            match n {
                // The first session fails while serving, the second cannot open: both restart.
                1 => {
                    Ok(Box::new(|_: &Replay, _: &AtomicBool| Err(shm_err("test", "gone").into())) as Session)
                }
                2 => Err(shm_err("test", "cannot open").into()),
                _ => Ok(Box::new(|_: &Replay, stop: &AtomicBool| {
                    while !stop.load(Ordering::Acquire) {
                        std::thread::sleep(Duration::from_millis(5));
                    }
                    Ok(())
                }) as Session),
            }
        })
        .unwrap();
        let h = replay.ingest_health();
        let deadline = Instant::now() + Duration::from_secs(10);
        while h.restarts() < 1 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(h.restarts(), 1);
        assert!(!h.is_down());
        assert!(h.last_error().contains("cannot open"), "{}", h.last_error());
        let s = replay.status();
        assert_eq!((s.shm_ingest_down, s.shm_ingest_restarts), (false, 1));
        ingest.stop().unwrap();
    }
}
