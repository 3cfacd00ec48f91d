//! Prometheus text exposition of the learner's figures on `GET /metrics` (any path answers).
//! Names follow Prometheus conventions: `tgpo_` prefix, base units, `_total` for counters.

use std::fmt::Write;
use std::sync::Arc;

use http_body_util::Full;
use hyper::body::Bytes;
use hyper::{Request, Response};
use hyper_util::rt::TokioIo;
use tgpo_proto::pb;

/// The text for one scrape.
pub fn render(s: &pb::LearnerStatus) -> String {
    let mut out = String::new();
    let mut metric = |name: &str, kind: &str, help: &str, samples: &[(String, f64)]| {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}");
        for (labels, v) in samples {
            let _ = writeln!(out, "{name}{labels} {v}");
        }
    };
    let one = |v: f64| [(String::new(), v)];
    metric(
        "tgpo_updates_total",
        "counter",
        "Combined updates (both SACs and the ICM).",
        &one(s.updates as f64),
    );
    metric(
        "tgpo_updates_per_second",
        "gauge",
        "Updates per second over the last 10 s.",
        &one(s.updates_per_s),
    );
    metric("tgpo_env_steps_total", "counter", "Control steps reported by actors.", &one(s.env_steps as f64));
    metric(
        "tgpo_env_steps_per_second",
        "gauge",
        "Control steps per second over the last 10 s.",
        &one(s.env_steps_per_s),
    );
    metric("tgpo_episodes_total", "counter", "Episodes reported by actors.", &one(s.episodes as f64));
    metric(
        "tgpo_policy_version",
        "gauge",
        "Version of the newest published weights.",
        &one(s.policy_version as f64),
    );
    metric(
        "tgpo_policy_lag_updates",
        "gauge",
        "Mean over actors of learner updates minus acting version.",
        &one(s.mean_policy_lag_updates),
    );
    if let Some(j) = &s.jumps {
        metric("tgpo_jump_height_meters", "gauge", "Mean z_i of the last 100 episodes.", &one(j.mean_z_i));
        metric(
            "tgpo_jump_displacement_meters",
            "gauge",
            "Mean x_i of the last 100 episodes.",
            &one(j.mean_x_i),
        );
        metric(
            "tgpo_lift_off_ratio",
            "gauge",
            "Share of the last 100 episodes that lifted off.",
            &one(j.lift_off_rate),
        );
        metric(
            "tgpo_return_take_off",
            "gauge",
            "Mean take-off return of the last 100 episodes.",
            &one(j.mean_return_take_off),
        );
    }
    metric(
        "tgpo_alpha",
        "gauge",
        "SAC temperature per phase.",
        &[
            ("{phase=\"take_off\"}".into(), s.alpha_take_off),
            ("{phase=\"flight_landing\"}".into(), s.alpha_flight_landing),
        ],
    );
    metric(
        "tgpo_curiosity_reward",
        "gauge",
        "Mean r_c of the last take-off batch (eq. 22).",
        &one(s.curiosity_reward),
    );
    metric(
        "tgpo_actors_lost_total",
        "counter",
        "Actors dropped after a heartbeat timeout.",
        &one(s.actors_lost as f64),
    );
    metric(
        "tgpo_local_actor_restarts_total",
        "counter",
        "Local actor processes started again after they died.",
        &one(s.local_actor_restarts as f64),
    );
    metric(
        "tgpo_checkpoint_failures_total",
        "counter",
        "Scheduled checkpoints that failed (training went on).",
        &one(s.checkpoint_failures as f64),
    );
    let auth = s.auth.unwrap_or_default();
    metric(
        "tgpo_auth_refused_total",
        "counter",
        "Calls refused before any handler, and connections closed over the limits, by reason.",
        &[
            ("{reason=\"missing_token\"}".into(), auth.missing_token as f64),
            ("{reason=\"wrong_token\"}".into(), auth.wrong_token as f64),
            ("{reason=\"not_admin\"}".into(), auth.not_admin as f64),
            ("{reason=\"connection_limit\"}".into(), auth.connections_refused as f64),
        ],
    );
    metric(
        "tgpo_nonfinite_batches_total",
        "counter",
        "Batches skipped because a loss or gradient was not finite (weights untouched).",
        &one(s.nonfinite_batches as f64),
    );
    metric(
        "tgpo_reports_refused_total",
        "counter",
        "Actor reports refused for coming faster than security.reports_per_s.",
        &one(s.reports_refused as f64),
    );
    metric(
        "tgpo_can_train",
        "gauge",
        "0 while training cannot go on (health NOT_SERVING), else 1.",
        &one(s.cannot_train.is_empty() as u8 as f64),
    );
    metric(
        "tgpo_incarnation",
        "gauge",
        "Which start of the run this learner is (1, then one more per resume).",
        &one(s.incarnation as f64),
    );
    metric(
        "tgpo_seconds_since_checkpoint",
        "gauge",
        "Age of the newest complete checkpoint set (-1: none yet).",
        &one(s.seconds_since_checkpoint),
    );
    metric(
        "tgpo_replay_away",
        "gauge",
        "1 while a standalone replay does not answer (training waits).",
        &one(s.replay_away as u8 as f64),
    );
    metric(
        "tgpo_replay_outages_total",
        "counter",
        "Times the standalone replay went away.",
        &one(s.replay_outages as f64),
    );
    if let Some(r) = &s.replay {
        let rows: Vec<(String, f64)> =
            r.tables.iter().map(|t| (format!("{{table=\"{}\"}}", t.name), t.size as f64)).collect();
        metric("tgpo_replay_rows", "gauge", "Rows held per replay table.", &rows);
        let ins: Vec<(String, f64)> =
            r.tables.iter().map(|t| (format!("{{table=\"{}\"}}", t.name), t.inserted as f64)).collect();
        metric("tgpo_replay_inserted_total", "counter", "Rows inserted per replay table.", &ins);
    }
    let actors: Vec<(String, f64)> = s
        .actors
        .iter()
        .map(|a| (format!("{{actor=\"{}\"}}", a.actor_id), a.seconds_since_heartbeat))
        .collect();
    metric("tgpo_actor_heartbeat_age_seconds", "gauge", "Seconds since each actor's last report.", &actors);
    let lost: Vec<(String, f64)> = s
        .actors
        .iter()
        .flat_map(|a| {
            [("lost_unacked", a.transitions_lost_unacked), ("dropped", a.transitions_dropped)]
                .map(|(why, n)| (format!("{{actor=\"{}\",reason=\"{why}\"}}", a.actor_id), n as f64))
        })
        .collect();
    metric("tgpo_actor_transitions_lost_total", "counter", "Transitions an actor lost, by reason.", &lost);
    out
}

/// Serves the metrics on `listener` until the process ends.
/// Metrics connections served at once; more are closed at once.
const METRICS_CONNECTIONS: usize = 16;

pub async fn serve(
    listener: tokio::net::TcpListener,
    status: Arc<dyn Fn() -> pb::LearnerStatus + Send + Sync>,
) {
    // Read-only and open (Prometheus scrapes without a token: bind it to loopback or a private
    // network), but bounded: a few connections at once, each closed after 10 s.
    let open = Arc::new(tokio::sync::Semaphore::new(METRICS_CONNECTIONS));
    loop {
        let Ok((stream, _)) = listener.accept().await else { continue };
        let Ok(permit) = open.clone().try_acquire_owned() else { continue };
        let status = status.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let svc = hyper::service::service_fn(move |_req: Request<hyper::body::Incoming>| {
                let body = render(&status());
                async move {
                    Response::builder()
                        .header("content-type", "text/plain; version=0.0.4")
                        .body(Full::new(Bytes::from(body)))
                }
            });
            let conn = hyper::server::conn::http1::Builder::new().serve_connection(TokioIo::new(stream), svc);
            let _ = tokio::time::timeout(std::time::Duration::from_secs(10), conn).await;
        });
    }
}
