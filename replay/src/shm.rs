//! Shared-memory ingest over iceoryx2 for actors on the replay's host: a thread that answers
//! the transitions channel (`tgpo_proto::shm`) by storing each request's rows. iceoryx2 checks
//! payload type names, sizes and alignments when a port opens the service, so a process built
//! for another layout cannot connect.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::server::Server;
use tgpo_proto::convert::Reason;
use tgpo_proto::shm::{node, open, shm_err, ShmAck, ShmHeader, ShmTransition, Svc};
use tgpo_proto::LAYOUT_VERSION;

use crate::error::{ReplayError, Result};
use crate::replay::{Replay, Transport};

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
