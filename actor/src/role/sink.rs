//! Where an actor's transitions go: a [`TransitionSink`] (shared memory to the replay on this
//! host, gRPC to one elsewhere), and [`Delivery`], which connects one, sends each episode,
//! reconnects with backoff and counts what was acknowledged and what was lost.
//!
//! One request per episode. Over shared memory up to 8 are in flight and each is answered once
//! stored; over gRPC each is acknowledged before the next. When a sink fails, every batch it
//! sent and got no answer for is never sent again (it may have been stored: sending it twice
//! could duplicate it); those rows are counted in `lost_unacked`, rows that never left go back
//! to the buffer, and the sink reconnects. Episodes finished while no replay answers wait in a
//! bounded buffer and go out, in order, once one does; beyond the bound the oldest are dropped
//! and counted in `dropped`. Acknowledged transitions are in the replay's tables.

use std::collections::VecDeque;

use std::time::{Duration, Instant};

use tgpo_proto::pb;
use tgpo_proto::shm::ShmTransition;
use tgpo_proto::transport::Transport;
use tgpo_proto::writer::{GrpcWriter, ShmWriter};
use tokio::runtime::Handle;
use tracing::warn;

/// The largest message an actor sends or takes from the replay.
const MAX_MESSAGE: usize = 64 << 20;

/// A replay's answer that retrying cannot change: credentials or a request it refuses.
fn refused(s: &tonic::Status) -> bool {
    use tonic::Code::*;
    matches!(s.code(), Unauthenticated | PermissionDenied | InvalidArgument)
}

/// One way to the replay.
pub(crate) trait TransitionSink {
    /// [`Transport::Shm`] or [`Transport::Grpc`], as reported to the learner.
    fn transport(&self) -> Transport;
    /// Sends one episode's rows. After an error the sink is done with: what it had sent
    /// without an answer is [`TransitionSink::unanswered`], and the rows of this call beyond
    /// what [`TransitionSink::handed`] grew by never left.
    fn send(&mut self, rows: &[ShmTransition]) -> anyhow::Result<()>;
    /// Rows the replay has acknowledged through this sink.
    fn acked(&self) -> u64;
    /// Rows sent and not answered (stored or not: nobody knows).
    fn unanswered(&self) -> u64;
    /// Rows handed to the replay through this sink, answered or not.
    fn handed(&self) -> u64;
    /// Waits for every answer still owed.
    fn flush(&mut self) -> anyhow::Result<()>;
}

pub(crate) struct ShmSink(ShmWriter);

impl TransitionSink for ShmSink {
    fn transport(&self) -> Transport {
        Transport::Shm
    }
    fn send(&mut self, rows: &[ShmTransition]) -> anyhow::Result<()> {
        Ok(self.0.send(rows)?)
    }
    fn acked(&self) -> u64 {
        self.0.acked().accepted
    }
    fn unanswered(&self) -> u64 {
        self.0.unanswered()
    }
    fn handed(&self) -> u64 {
        self.0.handed()
    }
    fn flush(&mut self) -> anyhow::Result<()> {
        self.0.flush()?;
        Ok(())
    }
}

pub(crate) struct GrpcSink {
    writer: GrpcWriter,
    rt: Handle,
    acked: u64,
    handed: u64,
    /// The rows of the request awaiting its acknowledgement.
    unanswered: u64,
}

impl TransitionSink for GrpcSink {
    fn transport(&self) -> Transport {
        Transport::Grpc
    }
    fn send(&mut self, rows: &[ShmTransition]) -> anyhow::Result<()> {
        let w = &mut self.writer;
        self.rt.block_on(w.send(rows))?;
        self.handed += rows.len() as u64;
        self.unanswered = rows.len() as u64;
        let ack = self.rt.block_on(w.ack())?;
        self.unanswered = 0;
        self.acked += ack.accepted as u64;
        Ok(())
    }
    fn acked(&self) -> u64 {
        self.acked
    }
    fn unanswered(&self) -> u64 {
        self.unanswered
    }
    fn handed(&self) -> u64 {
        self.handed
    }
    fn flush(&mut self) -> anyhow::Result<()> {
        Ok(()) // every batch was acknowledged before the next
    }
}

/// Where the replay is, as the learner said.
#[derive(Debug, Clone)]
pub(crate) struct ReplayAddress {
    pub(crate) grpc_url: String,
    /// Empty when the replay serves no shared memory here (a standalone replay).
    pub(crate) shm_service: String,
    pub(crate) same_host: bool,
    pub(crate) creds: tgpo_proto::net::ClientCreds,
}

impl ReplayAddress {
    pub(crate) fn from_hello(
        h: &pb::HelloReply,
        same_host: bool,
        creds: tgpo_proto::net::ClientCreds,
    ) -> Self {
        Self {
            grpc_url: h.replay_grpc_url.clone(),
            shm_service: h.replay_shm_service.clone(),
            same_host,
            creds,
        }
    }
}

/// The actor's delivery of episodes: one sink at a time, reconnected with backoff.
pub(crate) struct Delivery {
    sink: Option<Box<dyn TransitionSink>>,
    want: Transport,
    addr: ReplayAddress,
    actor_id: u32,
    rt: Handle,
    /// Acknowledged through sinks since closed.
    acked_before: u64,
    /// Sent but not acknowledged: the replay went away mid-batch (never resent).
    pub(crate) lost_unacked: u64,
    /// Finished but never sent: the buffer was full (or the actor stopped with it unsent).
    pub(crate) dropped: u64,
    /// Episodes' rows waiting for a replay, oldest first, at most `max_buffered` episodes.
    buffer: VecDeque<Vec<ShmTransition>>,
    max_buffered: usize,
    backoff: Duration,
    retry_at: Instant,
    /// A gRPC connection being made in the background: episodes go on meanwhile (a partition
    /// makes each attempt last its whole deadline).
    connecting: Option<tokio::task::JoinHandle<Result<GrpcWriter, tonic::Status>>>,
}

impl Delivery {
    /// Connects at once. A replay that does not answer yet (it starts after the actor, or is
    /// restarting) is not an error: the actor starts without a sink, its episodes wait in the
    /// buffer, and the connection is retried with backoff. What no retry can mend is: shared
    /// memory asked of a replay that serves none, and credentials or a request the replay
    /// refuses.
    pub(crate) fn connect(
        want: Transport,
        addr: ReplayAddress,
        actor_id: u32,
        rt: Handle,
        max_buffered: usize,
    ) -> anyhow::Result<Self> {
        let mut d = Self {
            sink: None,
            want,
            addr,
            actor_id,
            rt,
            acked_before: 0,
            lost_unacked: 0,
            dropped: 0,
            buffer: VecDeque::new(),
            max_buffered,
            backoff: Duration::from_millis(100),
            retry_at: Instant::now(),
            connecting: None,
        };
        if d.want == Transport::Shm && d.addr.shm_service.is_empty() {
            if let Some(Err(e)) = d.open_shm() {
                return Err(e);
            }
        }
        let first: anyhow::Result<Box<dyn TransitionSink>> = match d.open_shm() {
            Some(s) => s,
            None => match d.rt.block_on(GrpcWriter::connect(&d.addr.grpc_url, &d.addr.creds, MAX_MESSAGE)) {
                Ok(w) => Ok(d.grpc_sink(w)),
                Err(s) if refused(&s) => {
                    anyhow::bail!("replay {}: refused: {} ({:?})", d.addr.grpc_url, s.message(), s.code())
                }
                Err(s) => Err(s.into()),
            },
        };
        match first {
            Ok(s) => d.sink = Some(s),
            Err(e) => {
                warn!(
                    "replay unavailable at start: {e}; episodes wait in the buffer (retrying in {:?})",
                    d.backoff
                );
                d.retry_at = Instant::now() + d.backoff;
            }
        }
        Ok(d)
    }

    fn grpc_sink(&self, writer: GrpcWriter) -> Box<dyn TransitionSink> {
        Box::new(GrpcSink { writer, rt: self.rt.clone(), acked: 0, handed: 0, unanswered: 0 })
    }

    /// The shared-memory sink if this actor should use one (`None`: gRPC).
    fn open_shm(&self) -> Option<anyhow::Result<Box<dyn TransitionSink>>> {
        let shm = match self.want {
            Transport::Shm => true,
            Transport::Grpc => false,
            Transport::Auto | Transport::Local => self.addr.same_host && !self.addr.shm_service.is_empty(),
        };
        if shm && self.addr.shm_service.is_empty() {
            return Some(Err(anyhow::anyhow!(
                "--transport shm: this replay serves no shared memory (a standalone replay is reached \
                 over gRPC): use --transport grpc or auto"
            )));
        }
        if shm {
            match ShmWriter::connect(&self.addr.shm_service, self.actor_id) {
                Ok(w) => return Some(Ok(Box::new(ShmSink(w)))),
                Err(e) if self.want == Transport::Auto => {
                    warn!("shared memory unavailable ({e}); using gRPC")
                }
                Err(e) => return Some(Err(e.into())),
            }
        }
        None
    }

    /// Without a sink: takes a finished background connection, or starts the next attempt
    /// once the backoff has passed.
    fn reconnect(&mut self) {
        let result: anyhow::Result<Box<dyn TransitionSink>> = if let Some(h) = self.connecting.take() {
            if !h.is_finished() {
                self.connecting = Some(h);
                return;
            }
            match self.rt.block_on(h) {
                Ok(Ok(w)) => Ok(self.grpc_sink(w)),
                Ok(Err(e)) => Err(e.into()),
                Err(e) => Err(e.into()),
            }
        } else {
            if Instant::now() < self.retry_at {
                return;
            }
            match self.open_shm() {
                Some(r) => r,
                None => {
                    let (url, creds) = (self.addr.grpc_url.clone(), self.addr.creds.clone());
                    self.connecting = Some(
                        self.rt.spawn(async move { GrpcWriter::connect(&url, &creds, MAX_MESSAGE).await }),
                    );
                    return;
                }
            }
        };
        match result {
            Ok(s) => {
                self.sink = Some(s);
                self.backoff = Duration::from_millis(100);
            }
            Err(e) => {
                warn!("replay unavailable: {e} (retrying in {:?})", self.backoff);
                self.retry_at = Instant::now() + self.backoff;
                self.backoff = (self.backoff * 2).min(Duration::from_secs(5));
            }
        }
    }

    /// The transport of the sink (None while disconnected).
    pub(crate) fn transport(&self) -> Option<Transport> {
        self.sink.as_ref().map(|s| s.transport())
    }

    pub(crate) fn acked(&self) -> u64 {
        self.acked_before + self.sink.as_ref().map_or(0, |s| s.acked())
    }

    /// Rows waiting in the buffer.
    pub(crate) fn buffered(&self) -> u64 {
        self.buffer.iter().map(|r| r.len() as u64).sum()
    }

    /// Queues one episode's rows and sends what is queued, oldest first. Without a replay they
    /// wait (a reconnection is tried once the backoff has passed); a full buffer drops its
    /// oldest episode.
    pub(crate) fn deliver(&mut self, episode_id: u64, rows: Vec<ShmTransition>) {
        self.buffer.push_back(rows);
        while self.buffer.len() > self.max_buffered.max(1) {
            let old = self.buffer.pop_front().map_or(0, |r| r.len() as u64);
            self.dropped += old;
            warn!(
                episode_id,
                rows = old,
                "replay away and the buffer is full: the oldest episode is dropped"
            );
        }
        if self.sink.is_none() {
            self.reconnect();
        }
        while let Some(sink) = self.sink.as_mut() {
            let Some(mut rows) = self.buffer.pop_front() else { break };
            let before = sink.handed();
            if let Err(e) = sink.send(&rows) {
                let unanswered = sink.unanswered();
                let left = ((sink.handed() - before) as usize).min(rows.len());
                warn!(
                    "episode {episode_id}: {e}; {unanswered} transitions sent and not acknowledged \
                     (not resent), {} kept to send again",
                    rows.len() - left
                );
                self.lost_unacked += unanswered;
                rows.drain(..left);
                if !rows.is_empty() {
                    self.buffer.push_front(rows);
                }
                if let Some(s) = self.sink.take() {
                    self.acked_before += s.acked();
                }
                self.retry_at = Instant::now() + self.backoff;
            }
        }
    }

    /// Waits for every answer still owed (before the actor exits); what is still buffered for
    /// an absent replay is dropped and counted.
    pub(crate) fn flush(&mut self) {
        let unsent = self.buffered();
        if unsent > 0 {
            warn!(rows = unsent, "stopping with the replay away: buffered transitions dropped");
            self.dropped += unsent;
            self.buffer.clear();
        }
        if let Some(s) = self.sink.as_mut() {
            if let Err(e) = s.flush() {
                warn!("flushing {}: {e}", s.transport());
            }
        }
    }
}
