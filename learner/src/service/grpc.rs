//! The learner's gRPC face: `tgpo.v1.Learner` (actors' registration, weights, reports; status;
//! Stop), plus grpc.health.v1 and server reflection on the same address, behind the server's
//! tokens, TLS and bounds ([`tgpo_proto::net::ServerSecurity`]). What a peer sends is bounded
//! here: string lengths, episodes per report, reports per second, actors tracked.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use tgpo_proto::convert::check_layout;
use tgpo_proto::identity::{ActorRole, Caller, Presented};
use tgpo_proto::pb::learner_server::{Learner as LearnerApi, LearnerServer};
use tgpo_proto::pb::{self};
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status};

use super::best::Best;
use super::state::{ActorEntry, Role, Shared};
use tgpo_proto::spaces::Phase;
use tgpo_proto::sync::lock;

/// Where status gets the replay's figures.
pub(crate) type ReplayStatusFn = Arc<dyn Fn() -> Option<pb::ReplayStatus> + Send + Sync>;

#[derive(Clone)]
pub(crate) struct LearnerGrpc {
    pub(crate) shared: Arc<Shared>,
    pub(crate) replay_status: ReplayStatusFn,
    /// The validation judge (absent when the best policy is judged by training window).
    pub(crate) best: Option<Arc<std::sync::Mutex<Best>>>,
    /// The largest message accepted (`replay.max_message_bytes`).
    pub(crate) max_message_bytes: usize,
    /// The longest episode (`task.max_steps`): no reported episode has more steps.
    pub(crate) max_steps: u32,
}

/// The longest hostname, host id or transport name accepted (a DNS name is at most 253).
pub(crate) const MAX_NAME_BYTES: usize = 256;
/// Episodes one report may carry (an actor keeps at most 1,000 unsent).
pub(crate) const MAX_EPISODES_PER_REPORT: usize = 4096;
/// The largest test jump an evaluator may send for the dashboard (a jump is ~0.3 MB).
pub(crate) const MAX_JUMP_JSON: usize = 16 << 20;

fn check_name(field: &str, v: &str) -> Result<(), Status> {
    if v.len() > MAX_NAME_BYTES {
        return Err(Status::invalid_argument(format!(
            "{field}: {} bytes, at most {MAX_NAME_BYTES}",
            v.len()
        )));
    }
    Ok(())
}

/// The most control steps one report may add (an actor reports twice a second).
pub(crate) const MAX_ENV_STEPS_PER_REPORT: u64 = 1 << 32;

/// A report's figures must be ones an episode can have: every float finite, bounded counts,
/// 1 to `max_steps` steps that its phases' steps add up to (its stored transitions back it,
/// docs/SECURITY.md "Identity"). A bad one is refused whole (INVALID_ARGUMENT naming the
/// field), nothing of it counted.
pub(crate) fn check_report(r: &pb::ReportRequest, max_steps: u32) -> Result<(), Status> {
    if r.episodes.len() > MAX_EPISODES_PER_REPORT {
        return Err(Status::invalid_argument(format!(
            "episodes: {} in one report, at most {MAX_EPISODES_PER_REPORT}",
            r.episodes.len()
        )));
    }
    if r.env_steps > MAX_ENV_STEPS_PER_REPORT {
        return Err(Status::invalid_argument(format!(
            "env_steps: {} in one report, at most {MAX_ENV_STEPS_PER_REPORT}",
            r.env_steps
        )));
    }
    for (i, e) in r.episodes.iter().enumerate() {
        if !(1..=max_steps).contains(&e.steps) {
            return Err(Status::invalid_argument(format!(
                "episodes[{i}].steps: {} is not in 1..={max_steps} (task.max_steps)",
                e.steps
            )));
        }
        if e.take_off_steps as u64 + e.flight_landing_steps as u64 != e.steps as u64 {
            return Err(Status::invalid_argument(format!(
                "episodes[{i}]: take_off_steps {} + flight_landing_steps {} is not steps {}",
                e.take_off_steps, e.flight_landing_steps, e.steps
            )));
        }
        let floats = [
            ("x_i", e.x_i),
            ("z_i", e.z_i),
            ("max_height", e.max_height),
            ("max_forward", e.max_forward),
            ("lift_off_pitch", e.lift_off_pitch),
            ("touch_down_pitch", e.touch_down_pitch),
            ("lambda", e.lambda),
            ("take_off_factor", e.take_off_factor),
            ("return_take_off", e.return_take_off),
            ("return_flight_landing", e.return_flight_landing),
            ("x_d", e.x_d),
            ("z_d", e.z_d),
        ];
        if let Some((name, v)) = floats.iter().find(|(_, v)| !v.is_finite()) {
            return Err(Status::invalid_argument(format!("episodes[{i}].{name}: not finite ({v})")));
        }
    }
    Ok(())
}

/// Seeds of actor `id`'s episodes start here (distinct per actor and per run seed).
fn actor_seed(run_seed: u64, id: u32) -> u64 {
    run_seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add((id as u64) << 32)
}

pub(crate) fn status(shared: &Shared, replay: Option<pb::ReplayStatus>) -> pb::LearnerStatus {
    let (ups, sps) = shared.counters.rates();
    let actors = shared.actor_statuses();
    let lag = if actors.is_empty() {
        0.0
    } else {
        actors.iter().map(|a| a.policy_lag_updates as f64).sum::<f64>() / actors.len() as f64
    };
    let u = shared.training.last_update();
    let ck = shared.training.checkpoints();
    pb::LearnerStatus {
        updates: shared.counters.updates(),
        updates_per_s: ups,
        env_steps_per_s: sps,
        env_steps: shared.counters.env_steps(),
        episodes: shared.counters.episodes(),
        policy_version: shared.policy.version(),
        uptime_s: shared.run.started.elapsed().as_secs_f64(),
        jumps: Some(shared.episodes.jump_stats()),
        actors,
        replay,
        mean_policy_lag_updates: lag,
        run_dir: shared.run.run_dir.clone(),
        alpha_take_off: u.phase(Phase::TakeOff).alpha as f64,
        alpha_flight_landing: u.phase(Phase::FlightLanding).alpha as f64,
        critic_loss_take_off: u.phase(Phase::TakeOff).critic_loss as f64,
        critic_loss_flight_landing: u.phase(Phase::FlightLanding).critic_loss as f64,
        curiosity_reward: u.curiosity_reward as f64,
        replay_away: shared.replay_is_away(),
        replay_outages: shared.replay_away.as_ref().map_or(0, |a| a.outages.load(Ordering::Relaxed)),
        checkpoint_failures: ck.failures,
        actors_lost: shared.actors.lost(),
        local_actor_restarts: shared.counters.local_actor_restarts(),
        last_checkpoint_error: ck.last_error.clone(),
        seconds_since_checkpoint: ck.last_ok.map(|t| t.elapsed().as_secs_f64()),
        incarnation: shared.run.incarnation,
        last_checkpoint_set: ck.last_set.clone(),
        auth: Some(shared.listen.to_pb(&shared.auth)),
        watch_streams: shared.watch.open() as u64,
        watch_streams_refused: shared.watch.refused(),
        nonfinite_batches: shared.counters.nonfinite_batches(),
        reports_refused: shared.actors.refused(),
        actors_evicted: shared.actors.evicted(),
        cannot_train: shared.training.cannot_train().unwrap_or_default(),
        episodes_pending: shared.actors.episodes_pending(),
        episodes_unbacked: shared.actors.episodes_unbacked(),
        hellos_refused: shared.actors.hellos_refused(),
        validations_refused: shared.validations_refused(),
        log_write_failures: shared.log_writes.count(),
        last_log_write_error: shared.log_writes.last_error(),
        best_write_failures: shared.training.best_writes.count(),
        last_best_write_error: shared.training.best_writes.last_error(),
    }
}

/// What the server's guard learnt of a call's caller (None: no guard, as in unit tests).
fn caller<T>(request: &Request<T>) -> Option<Caller> {
    request.extensions().get::<Caller>().copied()
}

/// A validation's figures must be ones `actor eval` can measure: a score and success rates in
/// [0, 1], finite distances within 100 m, at least one jump, and the nominal and drawn jumps no
/// more than all of them (INVALID_ARGUMENT naming the field).
pub(crate) fn check_validation(v: &pb::ValidationReport) -> Result<(), Status> {
    if !(0.0..=1.0).contains(&v.score) {
        return Err(Status::invalid_argument(format!("score: {} is not in [0, 1]", v.score)));
    }
    check_figures("", &v.all(), 1..=100_000)?;
    let parts = [("nominal.", &v.nominal), ("drawn.", &v.drawn)];
    for (prefix, f) in parts.iter().filter_map(|(p, f)| Some((p, f.as_ref()?))) {
        check_figures(prefix, f, 1..=v.jumps)?;
    }
    let apart: u32 = parts.iter().filter_map(|(_, f)| f.as_ref()).map(|f| f.jumps).sum();
    if apart > v.jumps {
        return Err(Status::invalid_argument(format!(
            "nominal.jumps + drawn.jumps: {apart} > jumps {}",
            v.jumps
        )));
    }
    Ok(())
}

fn check_figures(
    prefix: &str,
    f: &pb::JumpFigures,
    jumps: std::ops::RangeInclusive<u32>,
) -> Result<(), Status> {
    if !(0.0..=1.0).contains(&f.success_rate) {
        return Err(Status::invalid_argument(format!(
            "{prefix}success_rate: {} is not in [0, 1]",
            f.success_rate
        )));
    }
    let metres = [("mean_displacement_m", f.mean_displacement_m), ("mean_height_m", f.mean_height_m)];
    if let Some((name, x)) = metres.iter().find(|(_, x)| !(x.is_finite() && x.abs() <= 100.0)) {
        return Err(Status::invalid_argument(format!(
            "{prefix}{name}: {x} is not a distance a jump can have"
        )));
    }
    if !jumps.contains(&f.jumps) {
        let (lo, hi) = (jumps.start(), jumps.end());
        return Err(Status::invalid_argument(format!("{prefix}jumps: {} is not in {lo}..={hi}", f.jumps)));
    }
    Ok(())
}

impl LearnerGrpc {
    /// A call made as an actor must name its credential's actor (and, where `evaluator`, carry
    /// an evaluator's credential); without identity checks (no guard) anything goes.
    fn check_actor(
        &self,
        who: Option<Caller>,
        field: &str,
        named: u32,
        evaluator: bool,
    ) -> Result<(), Status> {
        let Some(c) = who.filter(|c| c.actor.is_some()) else { return Ok(()) };
        let actor = c.actor.expect("filtered");
        if actor.actor_id != named || actor.run_id != self.shared.run.run_id_u64() {
            return Err(self.shared.auth.not_this_actor(field, named, &c));
        }
        if evaluator && actor.role != ActorRole::Evaluate {
            return Err(self.shared.auth.not_this_actor("evaluator", named, &c));
        }
        Ok(())
    }
}

#[tonic::async_trait]
impl LearnerApi for LearnerGrpc {
    async fn hello(&self, request: Request<pb::HelloRequest>) -> Result<Response<pb::HelloReply>, Status> {
        let token = caller(&request).map_or(Presented::Open, |c| c.token);
        let ip = request.remote_addr().map(|a| a.ip());
        let req = request.into_inner();
        let layout = req.layout.ok_or_else(|| Status::invalid_argument("layout: required"))?;
        check_layout(&layout).map_err(|e| Status::invalid_argument(e.to_string()))?;
        check_name("hostname", &req.hostname)?;
        check_name("host_id", &req.host_id)?;
        let s = &self.shared;
        if req.evaluator && !token.may_evaluate() {
            s.auth.not_this_actor.fetch_add(1, Ordering::Relaxed);
            return Err(Status::permission_denied(format!(
                "evaluator: registering as an evaluator needs the evaluator token ({}, or \
                 security.evaluator_token_file) or the admin token",
                tgpo_proto::auth::EVALUATOR_TOKEN_ENV
            )));
        }
        if !s.actors.admit_hello(ip) {
            return Err(Status::resource_exhausted(
                "more registrations from this address than security.hellos_per_s allows",
            ));
        }
        let actor_id =
            s.run.ids.next().map_err(|e| Status::unavailable(format!("recording actor ids: {e}")))?;
        let role = Role::of(req.evaluator, req.relay);
        s.actors.add(actor_id, ActorEntry::joined(req.hostname.clone(), req.pid, role));
        tracing::info!(actor_id, host = %req.hostname, pid = req.pid, role = role.name(), "actor joined");
        let actor_credential = s.run.identity.issue(s.run.run_id_u64(), actor_id, role.credential());
        let policy = s.policy.newest();
        let run = &s.run;
        Ok(Response::new(pb::HelloReply {
            actor_id,
            config_toml: run.config_text.clone(),
            replay_grpc_url: run.replay_grpc_url.clone(),
            replay_shm_service: run.replay_shm_service.clone(),
            host_id: run.host_id.clone(),
            policy_version: policy.0,
            policy_blob: policy.1.clone(),
            weights_shm_service: run.weights_shm_service.clone(),
            seed: actor_seed(run.seed, actor_id),
            incarnation: run.incarnation,
            run_id: run.run_id.clone(),
            actor_credential,
        }))
    }

    type WatchPolicyStream = ReceiverStream<Result<pb::PolicyUpdate, Status>>;

    async fn watch_policy(
        &self,
        request: Request<pb::WatchPolicyRequest>,
    ) -> Result<Response<Self::WatchPolicyStream>, Status> {
        let who = caller(&request);
        let peer = request.remote_addr().map_or(std::net::Ipv4Addr::UNSPECIFIED.into(), |a| a.ip());
        let r = request.into_inner();
        self.check_actor(who, "actor_id", r.actor_id, false)?;
        // Each stream holds a task and up to two updates (shared blobs): bounded per address.
        let Some(slot) = self.shared.watch.take(peer) else {
            return Err(Status::resource_exhausted(format!(
                "WatchPolicy: as many streams as security.max_watch_streams (in all) or \
                 max_watch_streams_per_ip (from {peer}) allow are open"
            )));
        };
        let incarnation = self.shared.run.incarnation;
        let mut rx = self.shared.policy.subscribe();
        let (tx, out) = tokio::sync::mpsc::channel(2);
        tokio::spawn(async move {
            let _slot = slot;
            // Weights are ordered by (incarnation, version): an actor that outlived an earlier
            // start of this learner takes this one's weights at once.
            let mut have = (r.have_incarnation, r.have_version);
            loop {
                let p = rx.borrow_and_update().clone();
                if (incarnation, p.0) > have {
                    have = (incarnation, p.0);
                    let u = pb::PolicyUpdate { version: p.0, policy_blob: p.1.clone(), incarnation };
                    if tx.send(Ok(u)).await.is_err() {
                        return;
                    }
                }
                // A stream its caller dropped gives its place back now, not at the next update.
                tokio::select! {
                    changed = rx.changed() => if changed.is_err() { return },
                    () = tx.closed() => return,
                }
            }
        });
        Ok(Response::new(ReceiverStream::new(out)))
    }

    async fn report(&self, request: Request<pb::ReportRequest>) -> Result<Response<pb::ReportReply>, Status> {
        let who = caller(&request);
        let r = request.into_inner();
        self.check_actor(who, "actor_id", r.actor_id, r.evaluator)?;
        check_name("hostname", &r.hostname)?;
        check_name("transport", &r.transport)?;
        check_report(&r, self.max_steps)?;
        self.shared.report(&r).map_err(Status::resource_exhausted)?;
        Ok(Response::new(pb::ReportReply {
            latest_version: self.shared.policy.version(),
            stop: self.shared.stopping(),
            episodes: self.shared.counters.episodes(),
        }))
    }

    async fn report_validation(
        &self,
        request: Request<pb::ValidationReport>,
    ) -> Result<Response<pb::ValidationReply>, Status> {
        let who = caller(&request);
        let v = request.into_inner();
        self.check_actor(who, "actor_id", v.actor_id, true)?;
        if let Err(e) = check_validation(&v) {
            self.shared.validation_refused();
            return Err(e);
        }
        let Some(best) = self.best.clone() else {
            return Err(Status::failed_precondition(
                "this run keeps its best policy by training window (training.validate_every_s = 0)",
            ));
        };
        if !self.shared.policy.published(v.policy_version, &v.policy_blob) {
            return Err(Status::failed_precondition(format!(
                "policy_blob: not the weights this learner published as version {}",
                v.policy_version
            )));
        }
        let is_json = |b: &[u8]| serde_json::from_slice::<serde::de::IgnoredAny>(b).is_ok();
        if v.jump_json.len() > MAX_JUMP_JSON || !(v.jump_json.is_empty() || is_json(&v.jump_json)) {
            return Err(Status::invalid_argument(format!(
                "jump_json: not a JSON document of at most {MAX_JUMP_JSON} bytes"
            )));
        }
        if !v.jump_json.is_empty() {
            self.shared.policy.set_jump(v.policy_version, v.jump_json.clone());
        }
        let shared = self.shared.clone();
        let kept = tokio::task::spawn_blocking(move || lock(&best).on_validation(&shared, &v))
            .await
            .map_err(|e| Status::internal(e.to_string()))?
            .map_err(|e| Status::internal(format!("keeping the best policy: {e:#}")))?;
        Ok(Response::new(pb::ValidationReply { kept }))
    }

    async fn status(
        &self,
        _: Request<pb::LearnerStatusRequest>,
    ) -> Result<Response<pb::LearnerStatus>, Status> {
        let replay = (self.replay_status)();
        Ok(Response::new(status(&self.shared, replay)))
    }

    /// Admin (tgpo_proto::auth::role_of): ends the run as SIGTERM does.
    async fn stop(&self, _: Request<pb::StopRequest>) -> Result<Response<pb::StopReply>, Status> {
        let already = self.shared.stopping();
        if !already {
            tracing::warn!("stop requested over gRPC (admin token)");
            self.shared.cancel.cancel();
        }
        Ok(Response::new(pb::StopReply { already }))
    }
}

/// Serves the learner service, health and reflection — and the embedded replay's service, so
/// remote actors reach both on one address — until `shutdown` resolves.
pub(crate) async fn serve(
    svc: LearnerGrpc,
    replay: Option<(
        tgpo_proto::pb::replay_server::ReplayServer<tgpo_replay::grpc::ReplayGrpc>,
        Arc<tgpo_replay::Replay>,
    )>,
    sec: tgpo_proto::net::ServerSecurity,
    listener: tokio::net::TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send,
) -> anyhow::Result<()> {
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<LearnerServer<LearnerGrpc>>().await;
    // "" stays SERVING while the process answers (liveness); `tgpo.v1.Learner` is SERVING only
    // while training can go on: NOT_SERVING while a standalone replay is away, while training
    // cannot go on (batch after batch not finite, or the loop failed) and once the run is
    // ending (readiness).
    let (shared, h) = (svc.shared.clone(), health.clone());
    tokio::spawn(async move {
        let mut was = true;
        loop {
            let ready =
                !shared.stopping() && !shared.replay_is_away() && shared.training.cannot_train().is_none();
            if ready != was {
                if ready {
                    h.set_serving::<LearnerServer<LearnerGrpc>>().await;
                } else {
                    h.set_not_serving::<LearnerServer<LearnerGrpc>>().await;
                }
                was = ready;
            }
            tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        }
    });
    let (v1, v1alpha) = tgpo_replay::grpc::reflection_services()?;
    let replay = match replay {
        Some((svc, tables)) => {
            health
                .set_serving::<tgpo_proto::pb::replay_server::ReplayServer<tgpo_replay::grpc::ReplayGrpc>>()
                .await;
            // NOT_SERVING while the shared-memory ingest restarts.
            tokio::spawn(tgpo_replay::grpc::watch_ingest(tables, health.clone()));
            Some(svc)
        }
        None => None,
    };
    // Evaluators send a policy blob back (ReportValidation): decoding allows the replay's size.
    let max_in = svc.max_message_bytes;
    sec.server()
        .map_err(anyhow::Error::msg)?
        .initial_stream_window_size(tgpo_proto::writer::STREAM_WINDOW)
        .initial_connection_window_size(tgpo_proto::writer::CONNECTION_WINDOW)
        .add_service(health_service)
        .add_service(v1)
        .add_service(v1alpha)
        .add_service(
            LearnerServer::new(svc).max_encoding_message_size(1 << 30).max_decoding_message_size(max_in),
        )
        .add_optional_service(replay)
        .serve_with_incoming_shutdown(sec.incoming(listener), shutdown)
        .await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(e: pb::EpisodeReport) -> pb::ReportRequest {
        let ok = episode(pb::EpisodeReport::default());
        pb::ReportRequest { episodes: vec![ok, episode(e)], env_steps: 300, ..Default::default() }
    }

    #[test]
    fn a_validation_with_a_kind_of_jumps_out_of_range_is_refused_naming_it() {
        let kind = |jumps, h| {
            Some(pb::JumpFigures { jumps, mean_height_m: h, success_rate: 1.0, ..Default::default() })
        };
        let v = pb::ValidationReport {
            jumps: 20,
            score: 0.5,
            nominal: kind(10, 0.4),
            drawn: kind(10, 0.3),
            ..Default::default()
        };
        assert!(check_validation(&v).is_ok());
        let refused = |v: pb::ValidationReport| check_validation(&v).unwrap_err().message().to_string();
        let e = refused(pb::ValidationReport { drawn: kind(10, f32::NAN), ..v.clone() });
        assert!(e.starts_with("drawn.mean_height_m: NaN"), "{e}");
        let e = refused(pb::ValidationReport { nominal: kind(15, 0.4), ..v.clone() });
        assert!(e.starts_with("nominal.jumps + drawn.jumps: 25"), "{e}");
        let e = refused(pb::ValidationReport { nominal: kind(0, 0.4), ..v.clone() });
        assert!(e.starts_with("nominal.jumps: 0 is not in 1..=20"), "{e}");
        let e = refused(pb::ValidationReport { success_rate: 1.5, ..v });
        assert!(e.starts_with("success_rate: 1.5"), "{e}");
    }

    /// An episode of 120 steps, 60 in each phase.
    fn episode(e: pb::EpisodeReport) -> pb::EpisodeReport {
        pb::EpisodeReport { steps: 120, take_off_steps: 60, flight_landing_steps: 60, ..e }
    }

    #[test]
    fn a_report_with_a_non_finite_figure_or_too_many_steps_is_refused_naming_it() {
        let check = |r: &pb::ReportRequest| check_report(r, 150);
        assert!(check(&report(pb::EpisodeReport { z_i: 0.4, ..Default::default() })).is_ok());
        let e = check(&report(pb::EpisodeReport { z_i: f32::INFINITY, ..Default::default() })).unwrap_err();
        assert_eq!(e.code(), tonic::Code::InvalidArgument);
        assert_eq!(e.message(), "episodes[1].z_i: not finite (inf)");
        let e = check(&report(pb::EpisodeReport { return_take_off: f32::NAN, ..Default::default() }))
            .unwrap_err();
        assert!(e.message().starts_with("episodes[1].return_take_off"), "{}", e.message());
        // Episodes must be ones the transitions can back: 1..=task.max_steps steps, split
        // between the phases.
        let mut r = report(Default::default());
        r.episodes[1].steps = 151;
        assert!(check(&r).unwrap_err().message().starts_with("episodes[1].steps: 151"));
        r.episodes[1] = pb::EpisodeReport::default();
        assert!(check(&r).unwrap_err().message().starts_with("episodes[1].steps: 0"));
        r.episodes[1] = pb::EpisodeReport { take_off_steps: 1, ..episode(Default::default()) };
        assert!(check(&r).unwrap_err().message().contains("is not steps 120"));
        let many = pb::ReportRequest { env_steps: u64::MAX, ..Default::default() };
        assert!(check(&many).unwrap_err().message().starts_with("env_steps:"));
    }
}
