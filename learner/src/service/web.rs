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

use std::collections::HashMap;
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{Query, Request, State};
use axum::http::StatusCode;
use axum::middleware::Next;
use axum::response::sse::{Event, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde_json::{json, Value};
use tgpo_proto::auth::Guard;
use tgpo_proto::config::Config;
use tgpo_proto::http::{bytes, text};
use tgpo_proto::run_paths::RunPaths;
use tokio_stream::StreamExt;
use tokio_util::sync::CancellationToken;

use super::metrics::StatusFn;
use super::state::Shared;

/// The dashboard's page and script.
const INDEX_HTML: &str = include_str!("../../../assets/web/index.html");
const APP_JS: &str = include_str!("../../../assets/web/app.js");

/// Connections served at once, and from one address (event streams stay open); more are
/// closed at once.
pub(crate) const CONNECTIONS: usize = 32;
const PER_ADDRESS: usize = 16;
/// Requests per second one address may make to the heavy endpoints (curves, jump), on
/// average, and its burst (a page load takes three).
const HEAVY_PER_S: f64 = 2.0;
const HEAVY_BURST: f64 = 10.0;
/// At most this many points per curve.
const CURVE_POINTS: usize = 400;

/// What the handlers read.
pub(crate) struct Web {
    pub(crate) shared: Arc<Shared>,
    pub(crate) status: StatusFn,
    pub(crate) guard: Guard,
    pub(crate) cfg: Config,
    pub(crate) run: RunPaths,
}

type Params = Query<HashMap<String, String>>;

impl Web {
    fn best_record(&self) -> Value {
        std::fs::read_to_string(self.run.best_record())
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(Value::Null)
    }

    /// The figures the page shows live: the status message as it is (serde), with the run's
    /// target, bar and budget, the best policy's record and the newest validated jump's version.
    pub(crate) fn status_json(&self) -> Value {
        let mut v = serde_json::to_value((self.status)()).unwrap_or_else(|_| json!({}));
        let task = &self.cfg.task;
        // A target-conditioned run draws each episode's target from ranges (METHOD.md §10).
        let run = json!({
            "max_episodes": self.cfg.training.max_episodes,
            "target": (!task.target_conditioned).then_some([task.x_d, task.z_d]),
            "target_ranges": task.target_conditioned.then_some([task.x_d_range, task.z_d_range]),
            "bar": self.cfg.training.bar,
            "best": self.best_record(),
            "jump_version": self.shared.policy.jump_version(),
        });
        if let (Some(o), Value::Object(extra)) = (v.as_object_mut(), run) {
            o.extend(extra);
        }
        v
    }

    /// Training curves: episodes.csv in at most [`CURVE_POINTS`] bins, and validation.csv.
    pub(crate) fn curves_json(&self) -> Value {
        let mut out = json!({});
        if let Ok(log) = crate::tools::plots::Log::read(&self.run.episodes()) {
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
        if let Ok(log) = crate::tools::plots::Log::read(&self.run.validation()) {
            let mut v = json!({});
            let apart = ["displacement_m", "height_m", "success_rate"]
                .iter()
                .flat_map(|c| [format!("nominal_{c}"), format!("drawn_{c}")]);
            let cols = ["episodes", "mean_displacement_m", "mean_height_m", "success_rate", "score"];
            for c in cols.iter().map(|c| c.to_string()).chain(apart) {
                if let Ok(col) = log.col(&c) {
                    v[c] = json!(col);
                }
            }
            out["validation"] = v;
        }
        out
    }

    /// The evaluator's test jump of the newest validated policy or of the best one.
    pub(crate) fn jump_json(&self, which: &str) -> Result<axum::body::Bytes, String> {
        match which {
            "best" => std::fs::read(self.run.best_jump())
                .map(Into::into)
                .map_err(|_| "no best policy's jump yet".to_string()),
            _ => self.shared.policy.jump().ok_or_else(|| "no validated jump yet".to_string()),
        }
    }
}

/// The run's data needs the guard's leave for a status call, with `?token=` standing in for
/// the header (an EventSource cannot set headers).
async fn require_token(State(web): State<Arc<Web>>, Query(q): Params, req: Request, next: Next) -> Response {
    let mut headers = req.headers().clone();
    if let Some(t) = q.get("token") {
        match format!("Bearer {t}").parse() {
            Ok(value) => drop(headers.insert("authorization", value)),
            Err(_) => return text(StatusCode::UNAUTHORIZED, "token: not a header value"),
        }
    }
    match web.guard.check("/tgpo.v1.Learner/Status", &headers) {
        Ok(_) => next.run(req).await,
        Err(s) => text(StatusCode::UNAUTHORIZED, s.message()),
    }
}

const JSON: &str = "application/json";

async fn status(State(web): State<Arc<Web>>) -> Response {
    bytes(JSON, web.status_json().to_string())
}

async fn curves(State(web): State<Arc<Web>>) -> Response {
    match tokio::task::spawn_blocking(move || web.curves_json()).await {
        Ok(v) => bytes(JSON, v.to_string()),
        Err(e) => text(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

async fn jump(State(web): State<Arc<Web>>, Query(q): Params) -> Response {
    let which = if q.get("policy").is_some_and(|p| p == "best") { "best" } else { "newest" };
    match tokio::task::spawn_blocking(move || web.jump_json(which)).await {
        Ok(Ok(v)) => bytes(JSON, v),
        Ok(Err(e)) => text(StatusCode::NOT_FOUND, e),
        Err(e) => text(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

/// The figures every second as server-sent events, until the client goes.
async fn events(State(web): State<Arc<Web>>) -> impl IntoResponse {
    let ticks = tokio_stream::wrappers::IntervalStream::new(tokio::time::interval(Duration::from_secs(1)));
    let stream =
        ticks.map(move |_| Ok::<_, Infallible>(Event::default().data(web.status_json().to_string())));
    ([(axum::http::header::CACHE_CONTROL, "no-cache")], Sse::new(stream))
}

fn router(web: Arc<Web>, heavy: Arc<tgpo_proto::http::Rate>) -> axum::Router {
    let heavy = axum::Router::new()
        .route("/api/curves", get(curves))
        .route("/api/jump", get(jump))
        .route_layer(axum::middleware::from_fn_with_state(heavy, tgpo_proto::http::limit));
    let api = axum::Router::new()
        .route("/api/status", get(status))
        .route("/api/events", get(events))
        .merge(heavy)
        .route_layer(axum::middleware::from_fn_with_state(web.clone(), require_token));
    let page = || async { bytes("text/html; charset=utf-8", INDEX_HTML) };
    axum::Router::new()
        .route("/", get(page))
        .route("/index.html", get(page))
        .route("/app.js", get(|| async { bytes("text/javascript; charset=utf-8", APP_JS) }))
        .merge(api)
        .fallback(|| async { text(StatusCode::NOT_FOUND, "no such page") })
        .with_state(web)
}

/// Serves the dashboard on `listener` until `stop`.
pub(crate) fn serve(
    listener: tokio::net::TcpListener,
    web: Arc<Web>,
    sec: &tgpo_proto::net::ServerSecurity,
    stop: CancellationToken,
) -> impl std::future::Future<Output = ()> + Send + 'static {
    let policy = sec.http_policy(CONNECTIONS, PER_ADDRESS, None);
    let heavy = tgpo_proto::http::Rate::new(HEAVY_PER_S, HEAVY_BURST, sec.counts.clone());
    tgpo_proto::http::serve(listener, router(web, heavy), policy, stop)
}
