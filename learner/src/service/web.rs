//! The live dashboard on `[training] web_addr`: one page and its script, embedded in the
//! binary (`assets/web/`, which `actor view` embeds too), and the data it draws:
//! - `GET /api/events`: server-sent events, the learner's figures every second;
//! - `GET /api/status`: the same figures once;
//! - `GET /api/curves`: the run's training curves (episodes.csv, per bin) and validations;
//! - `GET /api/jump?policy=newest|best`: the evaluator's test jump of the newest validated
//!   policy or of the best one (`RUN/checkpoints/best_jump.json`), as the player's frames (the
//!   robot's boxes, cylinders and spheres), served as the evaluator sent them.
//!
//! The page itself is open; the data needs the cluster token when the gRPC services do
//! (`Authorization: Bearer T`, or `?token=T` for the page and its event stream).

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use http_body_util::combinators::UnsyncBoxBody;
use http_body_util::{BodyExt, Full, StreamBody};
use hyper::body::{Bytes, Frame};
use hyper::{Request, Response, StatusCode};
use hyper_util::rt::TokioIo;
use serde_json::{json, Value};
use tgpo_proto::auth::Guard;
use tgpo_proto::config::Config;
use tgpo_proto::pb;
use tgpo_proto::run_paths::RunPaths;
use tokio_stream::StreamExt;

use super::state::Shared;

/// The dashboard's page and script.
const INDEX_HTML: &str = include_str!("../../../assets/web/index.html");
const APP_JS: &str = include_str!("../../../assets/web/app.js");

/// Connections served at once (event streams stay open); more are closed at once.
const CONNECTIONS: usize = 32;
/// At most this many points per curve.
const CURVE_POINTS: usize = 400;

pub type StatusFn = Arc<dyn Fn() -> pb::LearnerStatus + Send + Sync>;

/// What the handlers read.
pub struct Web {
    pub shared: Arc<Shared>,
    pub status: StatusFn,
    pub guard: Guard,
    pub cfg: Config,
    pub run: RunPaths,
}

type Body = UnsyncBoxBody<Bytes, Infallible>;

fn full(status: StatusCode, kind: &str, body: impl Into<Bytes>) -> Response<Body> {
    let mut r = Response::new(Full::new(body.into()).boxed_unsync());
    *r.status_mut() = status;
    if let Ok(v) = kind.parse::<hyper::header::HeaderValue>() {
        r.headers_mut().insert("content-type", v);
    }
    r
}

fn json_response(v: &Value) -> Response<Body> {
    full(StatusCode::OK, "application/json", v.to_string())
}

fn query_param<'a>(query: Option<&'a str>, key: &str) -> Option<&'a str> {
    query?.split('&').find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
}

/// `%XX` escapes (and `+`) decoded, as the page's `encodeURIComponent` writes them.
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = (b[i] == b'%' && i + 3 <= b.len())
            .then(|| std::str::from_utf8(&b[i + 1..i + 3]).ok().and_then(|h| u8::from_str_radix(h, 16).ok()))
            .flatten();
        match (hex, b[i]) {
            (Some(v), _) => {
                out.push(v);
                i += 3;
                continue;
            }
            (None, b'+') => out.push(b' '),
            (None, c) => out.push(c),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

impl Web {
    /// Whether the request may read the run's data: the guard's rule for a status call, with
    /// `?token=` standing in for the header (an EventSource cannot set headers).
    fn allowed(&self, req: &Request<hyper::body::Incoming>) -> Result<(), String> {
        let mut headers = req.headers().clone();
        if let Some(t) = query_param(req.uri().query(), "token") {
            let value: hyper::header::HeaderValue = format!("Bearer {}", percent_decode(t))
                .parse()
                .map_err(|_| "token: not a header value".to_string())?;
            headers.insert("authorization", value);
        }
        self.guard.check("/tgpo.v1.Learner/Status", &headers).map_err(|s| s.message().to_string())
    }

    fn best_record(&self) -> Value {
        std::fs::read_to_string(self.run.best_record())
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(Value::Null)
    }

    /// The figures the page shows live.
    pub fn status_json(&self) -> Value {
        let s = (self.status)();
        let j = s.jumps.unwrap_or_default();
        let actors: Vec<Value> = s
            .actors
            .iter()
            .map(|a| {
                json!({"id": a.actor_id, "host": a.hostname, "pid": a.pid, "role": a.role,
                    "transport": a.transport, "acting_version": a.acting_version,
                    "lag_updates": a.policy_lag_updates, "episodes": a.episodes,
                    "heartbeat_s": a.seconds_since_heartbeat})
            })
            .collect();
        let tables: Vec<Value> = s
            .replay
            .as_ref()
            .map(|r| {
                r.tables
                    .iter()
                    .map(|t| json!({"name": t.name, "size": t.size, "inserted": t.inserted}))
                    .collect()
            })
            .unwrap_or_default();
        json!({
            "updates": s.updates, "updates_per_s": s.updates_per_s, "env_steps": s.env_steps,
            "env_steps_per_s": s.env_steps_per_s, "episodes": s.episodes,
            "policy_version": s.policy_version, "uptime_s": s.uptime_s,
            "mean_policy_lag_updates": s.mean_policy_lag_updates, "run_dir": s.run_dir,
            "max_episodes": self.cfg.training.max_episodes,
            "jumps": {"episodes": j.episodes, "mean_x_i": j.mean_x_i, "mean_z_i": j.mean_z_i,
                "max_z_i": j.max_z_i, "lift_off_rate": j.lift_off_rate, "landed_rate": j.landed_rate,
                "mean_return_take_off": j.mean_return_take_off,
                "mean_return_flight_landing": j.mean_return_flight_landing},
            "alpha": [s.alpha_take_off, s.alpha_flight_landing],
            "critic_loss": [s.critic_loss_take_off, s.critic_loss_flight_landing],
            "curiosity_reward": s.curiosity_reward,
            "actors": actors, "replay": tables, "replay_away": s.replay_away,
            "best": self.best_record(),
            "jump_version": self.shared.jumps.newest_version(),
            // A target-conditioned run draws each episode's target from ranges (METHOD.md §10).
            "target": (!self.cfg.task.target_conditioned).then_some([self.cfg.task.x_d, self.cfg.task.z_d]),
            "target_ranges": self.cfg.task.target_conditioned
                .then_some([self.cfg.task.x_d_range, self.cfg.task.z_d_range]),
            "bar": self.cfg.training.bar,
        })
    }

    /// Training curves: episodes.csv in at most [`CURVE_POINTS`] bins, and validation.csv.
    pub fn curves_json(&self) -> Value {
        let mut out = json!({});
        if let Ok(log) = crate::plots::Log::read(&self.run.episodes()) {
            let n = log.rows;
            let bin = n.div_ceil(CURVE_POINTS).max(1);
            let cols =
                ["x_i", "z_i", "lifted_off", "touched_down", "return_take_off", "return_flight_landing"];
            out["episode"] = json!((0..n).step_by(bin).map(|i| i + bin / 2).collect::<Vec<_>>());
            for c in cols {
                if let Ok(v) = log.col(c) {
                    let means: Vec<f32> =
                        v.chunks(bin).map(|ch| ch.iter().sum::<f32>() / ch.len().max(1) as f32).collect();
                    out[c] = json!(means);
                }
            }
        }
        if let Ok(log) = crate::plots::Log::read(&self.run.validation()) {
            let mut v = json!({});
            for c in ["episodes", "mean_displacement_m", "mean_height_m", "success_rate", "score"] {
                if let Ok(col) = log.col(c) {
                    v[c] = json!(col);
                }
            }
            out["validation"] = v;
        }
        out
    }

    /// The evaluator's test jump of the newest validated policy or of the best one.
    pub fn jump_json(&self, which: &str) -> Result<Vec<u8>, String> {
        match which {
            "best" => {
                std::fs::read(self.run.best_jump()).map_err(|_| "no best policy's jump yet".to_string())
            }
            _ => self
                .shared
                .jumps
                .newest()
                .map(|j| j.to_vec())
                .ok_or_else(|| "no validated jump yet".to_string()),
        }
    }

    async fn handle(
        self: Arc<Self>,
        req: Request<hyper::body::Incoming>,
    ) -> Result<Response<Body>, Infallible> {
        let path = req.uri().path().to_string();
        Ok(match path.as_str() {
            "/" | "/index.html" => full(StatusCode::OK, "text/html; charset=utf-8", INDEX_HTML),
            "/app.js" => full(StatusCode::OK, "text/javascript; charset=utf-8", APP_JS),
            p if p.starts_with("/api/") => {
                if let Err(why) = self.allowed(&req) {
                    return Ok(full(StatusCode::UNAUTHORIZED, "text/plain", why));
                }
                match p {
                    "/api/status" => json_response(&self.status_json()),
                    "/api/curves" => {
                        let web = self.clone();
                        match tokio::task::spawn_blocking(move || web.curves_json()).await {
                            Ok(v) => json_response(&v),
                            Err(e) => full(StatusCode::INTERNAL_SERVER_ERROR, "text/plain", e.to_string()),
                        }
                    }
                    "/api/jump" => {
                        let which = match query_param(req.uri().query(), "policy") {
                            Some("best") => "best",
                            _ => "newest",
                        };
                        let web = self.clone();
                        match tokio::task::spawn_blocking(move || web.jump_json(which)).await {
                            Ok(Ok(v)) => full(StatusCode::OK, "application/json", v),
                            Ok(Err(e)) => full(StatusCode::NOT_FOUND, "text/plain", e),
                            Err(e) => full(StatusCode::INTERNAL_SERVER_ERROR, "text/plain", e.to_string()),
                        }
                    }
                    "/api/events" => self.events(),
                    _ => full(StatusCode::NOT_FOUND, "text/plain", "no such resource"),
                }
            }
            _ => full(StatusCode::NOT_FOUND, "text/plain", "no such page"),
        })
    }

    /// The figures every second as server-sent events, until the client goes.
    fn events(self: Arc<Self>) -> Response<Body> {
        let ticks =
            tokio_stream::wrappers::IntervalStream::new(tokio::time::interval(Duration::from_secs(1)));
        let stream = ticks.map(move |_| {
            Ok::<_, Infallible>(Frame::data(Bytes::from(format!("data: {}\n\n", self.status_json()))))
        });
        let mut r = Response::new(StreamBody::new(stream).boxed_unsync());
        let h = r.headers_mut();
        h.insert("content-type", hyper::header::HeaderValue::from_static("text/event-stream"));
        h.insert("cache-control", hyper::header::HeaderValue::from_static("no-cache"));
        r
    }
}

/// Serves the dashboard on `listener` until the process ends.
pub async fn serve(listener: tokio::net::TcpListener, web: Arc<Web>) {
    let open = Arc::new(tokio::sync::Semaphore::new(CONNECTIONS));
    loop {
        let Ok((stream, _)) = listener.accept().await else { continue };
        let Ok(permit) = open.clone().try_acquire_owned() else { continue };
        let web = web.clone();
        tokio::spawn(async move {
            let _permit = permit;
            let svc = hyper::service::service_fn(move |req| web.clone().handle(req));
            let _ =
                hyper::server::conn::http1::Builder::new().serve_connection(TokioIo::new(stream), svc).await;
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_tokens_are_found_and_decoded() {
        assert_eq!(query_param(Some("policy=best&token=a%2Bb%3D"), "token"), Some("a%2Bb%3D"));
        assert_eq!(percent_decode("a%2Bb%3D"), "a+b=");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(query_param(Some("tokenx=1"), "token"), None);
        assert_eq!(query_param(None, "token"), None);
    }
}
