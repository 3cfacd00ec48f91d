//! The replay's gRPC face: the `tgpo.v1.Replay` service, grpc.health.v1 and server reflection
//! (so `grpcurl HOST:PORT list` works), behind the server's tokens, TLS and bounds
//! ([`tgpo_proto::net::ServerSecurity`]), served until a shutdown future resolves.

use std::future::Future;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tgpo_proto::auth::Refusals;
use tgpo_proto::listen::ListenerCounts;
use tgpo_proto::net::ServerSecurity;

use tgpo_proto::convert::{check_layout, Reason};
use tgpo_proto::pb::replay_server::{Replay as ReplayApi, ReplayServer};
use tgpo_proto::pb::{self, Phase};
use tgpo_proto::shm::ShmTransition;
use tgpo_proto::{ACT_DIM, OBS_DIM};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};

use crate::checkpoint;
use crate::error::ReplayError;
use crate::replay::{Replay, Transport};

/// HTTP/2 flow-control windows. The 64 KiB default holds a quarter of a 1024-transition batch
/// and costs a round trip per window: one stream then stalls at ~110k transitions/s (measured).
pub use tgpo_proto::writer::{CONNECTION_WINDOW, STREAM_WINDOW};

/// How long one gRPC insert may wait for the rate limiter before it fails with
/// DEADLINE_EXCEEDED (the rows stored by then are reported in the message).
pub const INSERT_TIMEOUT: Duration = Duration::from_secs(60);

/// Bytes of one row in a `SampleReply`, an upper bound (obs, action, reward, next_obs, flags,
/// version, with tags).
const SAMPLE_ROW_BYTES: usize = 4 * (2 * OBS_DIM + ACT_DIM + 1) + 2 + 8 + 32;

/// google.rpc.Code INVALID_ARGUMENT and PERMISSION_DENIED, as carried in `Refusal.code`.
const INVALID_ARGUMENT: i32 = 3;
const PERMISSION_DENIED: i32 = 7;

/// The service implementation: a handle on the shared state, and what bounds its callers.
#[derive(Clone)]
pub struct ReplayGrpc {
    replay: Arc<Replay>,
    /// The server's refusals (status).
    auth: Arc<Refusals>,
    /// Sample calls waiting now, at most `security.max_pending_samples`; the longest wait.
    pending_samples: Arc<tokio::sync::Semaphore>,
    max_wait: Duration,
    samples_shed: Arc<AtomicU64>,
    replies: Arc<ReplyBudget>,
    /// What the server's listener counted.
    listen: Arc<ListenerCounts>,
}

/// Bytes of Sample replies being built at once, at most `security.max_reply_bytes_in_flight`
/// (permits of 1 KiB): a reply that does not fit waits for room within its call's timeout.
struct ReplyBudget {
    room: Arc<tokio::sync::Semaphore>,
    kib: u32,
    waited: AtomicU64,
    refused: AtomicU64,
    peak_bytes: AtomicU64,
}

impl ReplyBudget {
    fn new(bytes: usize) -> Self {
        let kib = (bytes / 1024).clamp(1, u32::MAX as usize) as u32;
        Self {
            room: Arc::new(tokio::sync::Semaphore::new(kib as usize)),
            kib,
            waited: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            peak_bytes: AtomicU64::new(0),
        }
    }

    fn in_flight_bytes(&self) -> u64 {
        (self.kib as u64).saturating_sub(self.room.available_permits() as u64) * 1024
    }

    /// Room for a reply of `bytes` (one larger than the budget takes all of it), waited for
    /// `within` at most; RESOURCE_EXHAUSTED after that (counted).
    async fn take(
        &self,
        bytes: usize,
        within: Duration,
    ) -> Result<tokio::sync::OwnedSemaphorePermit, Status> {
        let kib = (bytes.div_ceil(1024).min(self.kib as usize) as u32).max(1);
        let permit = match self.room.clone().try_acquire_many_owned(kib) {
            Ok(p) => p,
            Err(_) => {
                self.waited.fetch_add(1, Ordering::Relaxed);
                match tokio::time::timeout(within, self.room.clone().acquire_many_owned(kib)).await {
                    Ok(Ok(p)) => p,
                    _ => {
                        self.refused.fetch_add(1, Ordering::Relaxed);
                        return Err(Status::resource_exhausted(format!(
                            "a reply of {bytes} bytes did not fit in {within:?}: Sample replies of \
                             security.max_reply_bytes_in_flight = {} bytes are being built",
                            self.kib as u64 * 1024
                        )));
                    }
                }
            }
        };
        self.peak_bytes.fetch_max(self.in_flight_bytes(), Ordering::Relaxed);
        Ok(permit)
    }
}

impl ReplayGrpc {
    pub fn new(replay: Arc<Replay>, sec: &ServerSecurity) -> Self {
        Self {
            replay,
            auth: sec.guard.refusals.clone(),
            pending_samples: Arc::new(tokio::sync::Semaphore::new(sec.limits.max_pending_samples)),
            max_wait: Duration::from_secs_f64(sec.limits.max_wait_s),
            samples_shed: Arc::default(),
            replies: Arc::new(ReplyBudget::new(sec.limits.max_reply_bytes_in_flight)),
            listen: sec.counts.clone(),
        }
    }

    /// The tables' status with this server's refusals.
    pub fn status(&self) -> pb::ReplayStatus {
        pb::ReplayStatus {
            auth: Some(self.listen.to_pb(&self.auth)),
            samples_shed: self.samples_shed.load(Ordering::Relaxed),
            samples_waited_for_memory: self.replies.waited.load(Ordering::Relaxed),
            samples_refused_for_memory: self.replies.refused.load(Ordering::Relaxed),
            reply_bytes_in_flight: self.replies.in_flight_bytes(),
            reply_bytes_peak: self.replies.peak_bytes.load(Ordering::Relaxed),
            ..self.replay.status()
        }
    }

    /// The tonic service, with the configured message size limit both ways.
    pub fn into_server(self) -> ReplayServer<Self> {
        let max = self.replay.config().max_message_bytes;
        ReplayServer::new(self).max_decoding_message_size(max).max_encoding_message_size(max)
    }
}

/// A blocking task that did not finish: cancelled when the server shuts down (the caller should
/// come back: Unavailable), or a panic (Internal).
fn task_status(what: &str, e: tokio::task::JoinError) -> Status {
    if e.is_cancelled() {
        Status::unavailable(format!("{what}: the replay server is shutting down"))
    } else {
        Status::internal(format!("{what} task: {e}"))
    }
}

fn status_of(e: ReplayError) -> Status {
    match e {
        ReplayError::SampleTimeout { .. } | ReplayError::InsertTimeout { .. } => {
            Status::deadline_exceeded(e.to_string())
        }
        ReplayError::BatchTooLarge { .. } => Status::invalid_argument(e.to_string()),
        ReplayError::Closed { .. } => Status::unavailable(e.to_string()),
        _ => Status::internal(e.to_string()),
    }
}

/// Who inserts: with identity checks on, the credential's actor, whose id every row must carry
/// (counted in `auth.not_this_actor` when not).
#[derive(Clone)]
struct Inserter {
    actor: Option<u32>,
    auth: Arc<Refusals>,
}

impl Inserter {
    fn of<T>(request: &Request<T>, auth: &Arc<Refusals>) -> Self {
        let caller = request.extensions().get::<tgpo_proto::identity::Caller>();
        Self { actor: caller.and_then(|c| c.actor).map(|a| a.actor_id), auth: auth.clone() }
    }

    /// Whether a row of `actor_id` may be stored; the refusal's wording if not.
    fn refuses(&self, actor_id: u32) -> Option<String> {
        let own = self.actor?;
        (actor_id != own).then(|| {
            self.auth.not_this_actor.fetch_add(1, Ordering::Relaxed);
            format!("not this credential's actor ({actor_id}; the credential is actor {own}'s)")
        })
    }
}

/// Checks a request (layout, then each transition, then its actor against the caller's
/// credential) and stores what is valid. `layout_seen` carries a stream's state: its first
/// request must name the layout.
async fn handle_insert(
    replay: &Arc<Replay>,
    req: pb::InsertRequest,
    layout_seen: &mut bool,
    who: &Inserter,
) -> Result<pb::InsertAck, Status> {
    let n = req.transitions.len() as u64;
    match &req.layout {
        Some(l) => check_layout(l).map_err(|e| {
            replay.count_refused(Some(Reason::WrongLayout), n);
            Status::invalid_argument(e.to_string())
        })?,
        None if !*layout_seen => {
            replay.count_refused(Some(Reason::WrongLayout), n);
            return Err(Status::invalid_argument("layout: required on the first InsertRequest of a stream"));
        }
        None => {}
    }
    *layout_seen = true;
    let mut rows = Vec::with_capacity(req.transitions.len());
    let mut refusals = Vec::new();
    for (i, t) in req.transitions.iter().enumerate() {
        if let Some(reason) = who.refuses(t.actor_id) {
            refusals.push(pb::Refusal {
                index: i as u32,
                field: format!("transitions[{i}].actor_id"),
                reason,
                code: PERMISSION_DENIED,
            });
            continue;
        }
        match ShmTransition::from_pb(t, replay.config().max_abs_value) {
            Ok(r) => rows.push(r),
            Err(e) => {
                replay.count_refused(Some(e.reason), 1);
                refusals.push(pb::Refusal {
                    index: i as u32,
                    field: format!("transitions[{i}].{}", e.field),
                    reason: format!("{} ({})", e.reason.as_str(), e.detail),
                    code: INVALID_ARGUMENT,
                });
            }
        }
    }
    let accepted = rows.len() as u32;
    if !rows.is_empty() {
        // Waiting for the rate limiter blocks a thread, not the runtime.
        let r = replay.clone();
        tokio::task::spawn_blocking(move || r.insert(&rows, Transport::Grpc, Some(INSERT_TIMEOUT)))
            .await
            .map_err(|e| task_status("insert", e))?
            .map_err(status_of)?;
    }
    Ok(pb::InsertAck { seq: req.seq, accepted, refused: refusals.len() as u32, refusals })
}

#[tonic::async_trait]
impl ReplayApi for ReplayGrpc {
    type InsertStream = ReceiverStream<Result<pb::InsertAck, Status>>;

    async fn insert(
        &self,
        request: Request<Streaming<pb::InsertRequest>>,
    ) -> Result<Response<Self::InsertStream>, Status> {
        let who = Inserter::of(&request, &self.auth);
        let mut inbound = request.into_inner();
        let (tx, rx) = mpsc::channel(16);
        let replay = self.replay.clone();
        tokio::spawn(async move {
            let mut layout_seen = false;
            loop {
                let req = match inbound.message().await {
                    Ok(Some(req)) => req,
                    Ok(None) => break,
                    Err(status) => {
                        // Undecodable (INVALID_ARGUMENT, counted by the codec) or oversized
                        // (OUT_OF_RANGE, counted here); the stream ends, the server goes on.
                        if status.code() == tonic::Code::OutOfRange {
                            replay.count_refused(None, 1);
                        }
                        let _ = tx.send(Err(status)).await;
                        break;
                    }
                };
                match handle_insert(&replay, req, &mut layout_seen, &who).await {
                    Ok(ack) => {
                        if tx.send(Ok(ack)).await.is_err() {
                            break;
                        }
                    }
                    Err(status) => {
                        let _ = tx.send(Err(status)).await;
                        break;
                    }
                }
            }
        });
        Ok(Response::new(ReceiverStream::new(rx)))
    }

    async fn insert_batch(
        &self,
        request: Request<pb::InsertRequest>,
    ) -> Result<Response<pb::InsertAck>, Status> {
        let who = Inserter::of(&request, &self.auth);
        let ack = handle_insert(&self.replay, request.into_inner(), &mut false, &who).await?;
        if let Some(first) = ack.refusals.first() {
            let text = format!(
                "{}: {}; {} transitions stored, {} refused",
                first.field, first.reason, ack.accepted, ack.refused
            );
            return Err(match first.code {
                PERMISSION_DENIED => Status::permission_denied(text),
                _ => Status::invalid_argument(text),
            });
        }
        Ok(Response::new(ack))
    }

    async fn sample(&self, request: Request<pb::SampleRequest>) -> Result<Response<pb::SampleReply>, Status> {
        let req = request.into_inner();
        let phase = Phase::try_from(req.phase).unwrap_or(Phase::Unspecified);
        if self.replay.table(phase).is_none() {
            return Err(Status::invalid_argument(format!("phase: unknown value {}", req.phase)));
        }
        let max = self.replay.config().max_message_bytes / SAMPLE_ROW_BYTES;
        if req.batch_size == 0 || req.batch_size as usize > max {
            return Err(Status::invalid_argument(format!(
                "batch_size: {} is out of range (1..={max} for max_message_bytes = {})",
                req.batch_size,
                self.replay.config().max_message_bytes
            )));
        }
        // A peer's wait is capped, and so is the number of waiting samples: held calls cannot
        // take the blocking pool that inserts need.
        let timeout = Duration::from_millis(if req.timeout_ms == 0 { 1000 } else { req.timeout_ms as u64 })
            .min(self.max_wait);
        let Ok(permit) = self.pending_samples.clone().try_acquire_owned() else {
            self.samples_shed.fetch_add(1, Ordering::Relaxed);
            return Err(Status::resource_exhausted(
                "as many Sample calls as security.max_pending_samples allows are waiting already",
            ));
        };
        // Room for the reply before any row is read; the wait counts against the timeout.
        let t0 = std::time::Instant::now();
        let _room = self.replies.take(req.batch_size as usize * SAMPLE_ROW_BYTES, timeout).await?;
        let timeout = timeout.saturating_sub(t0.elapsed());
        let replay = self.replay.clone();
        let rows = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            let mut rows = Vec::new();
            let table = replay.table(phase).expect("checked above");
            table.sample(req.batch_size as usize, Some(timeout), &mut rand::rng(), &mut rows).map(|()| rows)
        })
        .await
        .map_err(|e| task_status("sample", e))?
        .map_err(status_of)?;
        Ok(Response::new(sample_reply(&rows)))
    }

    async fn status(&self, _: Request<pb::StatusRequest>) -> Result<Response<pb::ReplayStatus>, Status> {
        Ok(Response::new(self.status()))
    }

    async fn checkpoint(
        &self,
        _: Request<pb::CheckpointRequest>,
    ) -> Result<Response<pb::CheckpointReply>, Status> {
        let Some(path) = self.replay.config().checkpoint.clone() else {
            return Err(Status::failed_precondition("no checkpoint file configured ([replay] checkpoint)"));
        };
        let replay = self.replay.clone();
        let info = tokio::task::spawn_blocking(move || checkpoint::save(&replay, &path))
            .await
            .map_err(|e| task_status("checkpoint", e))?
            .map_err(|e| Status::internal(e.to_string()))?;
        Ok(Response::new(pb::CheckpointReply {
            path: info.path.display().to_string(),
            bytes: info.bytes,
            digest: info.digest,
            seconds: info.seconds,
        }))
    }
}

/// Rows as the column-wise reply.
pub fn sample_reply(rows: &[ShmTransition]) -> pb::SampleReply {
    pb::SampleReply {
        batch_size: rows.len() as u32,
        obs: rows.iter().flat_map(|r| r.obs).collect(),
        action: rows.iter().flat_map(|r| r.action).collect(),
        reward: rows.iter().map(|r| r.reward).collect(),
        next_obs: rows.iter().flat_map(|r| r.next_obs).collect(),
        terminal: rows.iter().map(|r| r.terminal != 0).collect(),
        truncated: rows.iter().map(|r| r.truncated != 0).collect(),
        policy_version: rows.iter().map(|r| r.policy_version).collect(),
    }
}

/// Server reflection (v1, and v1alpha for older grpcurl) over every tgpo service and health.
pub fn reflection_services() -> anyhow::Result<(
    tonic_reflection::server::v1::ServerReflectionServer<impl tonic_reflection::server::v1::ServerReflection>,
    tonic_reflection::server::v1alpha::ServerReflectionServer<
        impl tonic_reflection::server::v1alpha::ServerReflection,
    >,
)> {
    let builder = || {
        tonic_reflection::server::Builder::configure()
            .register_encoded_file_descriptor_set(tgpo_proto::FILE_DESCRIPTOR_SET)
            .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
    };
    Ok((builder().build_v1()?, builder().build_v1alpha()?))
}

/// `tgpo.v1.Replay` NOT_SERVING while the shared-memory ingest is down (restarting), SERVING
/// again once it is back (readiness; the process answers meanwhile).
pub async fn watch_ingest(replay: Arc<Replay>, health: tonic_health::server::HealthReporter) {
    let ingest = replay.ingest_health();
    let mut was_down = false;
    loop {
        let down = ingest.is_down();
        if down != was_down {
            if down {
                health.set_not_serving::<ReplayServer<ReplayGrpc>>().await;
            } else {
                health.set_serving::<ReplayServer<ReplayGrpc>>().await;
            }
            was_down = down;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// Serves the replay service, health and reflection on `listener` until `shutdown` resolves.
/// Health says NOT_SERVING (the whole server and `tgpo.v1.Replay`) from the moment `shutdown`
/// resolves, while open calls finish.
pub async fn serve(
    replay: Arc<Replay>,
    sec: ServerSecurity,
    listener: tokio::net::TcpListener,
    shutdown: impl Future<Output = ()> + Send,
) -> anyhow::Result<()> {
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<ReplayServer<ReplayGrpc>>().await;
    tokio::spawn(watch_ingest(replay.clone(), health.clone()));
    let (reflection, reflection_alpha) = reflection_services()?;
    let shutdown = async move {
        shutdown.await;
        health.set_not_serving::<ReplayServer<ReplayGrpc>>().await;
        health.set_service_status("", tonic_health::ServingStatus::NotServing).await;
    };
    sec.server()
        .map_err(anyhow::Error::msg)?
        .initial_stream_window_size(STREAM_WINDOW)
        .initial_connection_window_size(CONNECTION_WINDOW)
        .tcp_nodelay(true)
        .add_service(health_service)
        .add_service(reflection)
        .add_service(reflection_alpha)
        .add_service(ReplayGrpc::new(replay, &sec).into_server())
        .serve_with_incoming_shutdown(sec.incoming(listener), shutdown)
        .await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_reply_that_does_not_fit_waits_for_room_and_is_refused_after_its_timeout() {
        let b = Arc::new(ReplyBudget::new(4 << 20));
        let first = b.take(3 << 20, Duration::from_secs(1)).await.unwrap();
        assert_eq!(b.in_flight_bytes(), 3 << 20);
        // No room for 2 MiB more: refused after its wait, counted.
        let e = b.take(2 << 20, Duration::from_millis(50)).await.unwrap_err();
        assert_eq!(e.code(), tonic::Code::ResourceExhausted);
        assert!(e.message().contains("security.max_reply_bytes_in_flight"), "{}", e.message());
        // One that waits gets its room as soon as the first reply is done.
        let waiting = tokio::spawn({
            let b = b.clone();
            async move { b.take(2 << 20, Duration::from_secs(30)).await.map(|_| ()) }
        });
        let end = std::time::Instant::now() + Duration::from_secs(10);
        while b.waited.load(Ordering::Relaxed) < 2 {
            assert!(std::time::Instant::now() < end, "the second reply never waited");
            tokio::task::yield_now().await;
        }
        drop(first);
        waiting.await.unwrap().unwrap();
        // Larger than the whole budget: it takes all of it rather than never fitting.
        drop(b.take(64 << 20, Duration::from_secs(1)).await.unwrap());
        assert_eq!((b.refused.load(Ordering::Relaxed), b.peak_bytes.load(Ordering::Relaxed)), (1, 4 << 20));
    }
}
