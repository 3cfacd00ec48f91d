//! `actor view --checkpoint P`: the dashboard's 3D player for test jumps of a saved policy,
//! without training, on `http://ADDR/`. The page and its script (`assets/web/`) are the
//! learner's dashboard's; in this mode it shows only the player.

use std::collections::HashMap;
use std::sync::Arc;

use anyhow::Context;
use axum::extract::{Query, State};
use axum::http::StatusCode;
use axum::response::Response;
use axum::routing::get;
use serde_json::json;
use tgpo_proto::http::{bytes, text};
use tgpo_proto::policy::PolicySet;

use crate::config::Config;

/// The dashboard's page and script (the learner embeds the same files).
const INDEX_HTML: &str = include_str!("../../../assets/web/index.html");
const APP_JS: &str = include_str!("../../../assets/web/app.js");

/// Connections served at once.
const CONNECTIONS: usize = 32;
const PER_ADDRESS: usize = 16;
/// Test jumps one address may ask for per second on average (each is simulated), and its burst.
const JUMPS_PER_S: f64 = 2.0;
const JUMPS_BURST: f64 = 10.0;

struct View {
    policies: PolicySet,
    cfg: Config,
    checkpoint: String,
    seed: u64,
}

async fn status(State(v): State<Arc<View>>) -> Response {
    let task = &v.cfg.task;
    let s = json!({"mode": "view", "checkpoint": v.checkpoint, "seed": v.seed,
        "policy_version": v.policies.version,
        "target": (!task.target_conditioned).then_some([task.x_d, task.z_d])});
    bytes("application/json", s.to_string())
}

/// One test jump from `?seed=` (default: the first test seed), as the player's frames.
async fn jump(State(v): State<Arc<View>>, Query(q): Query<HashMap<String, String>>) -> Response {
    let seed = q.get("seed").and_then(|s| s.parse().ok()).unwrap_or(v.seed);
    match tokio::task::spawn_blocking(move || crate::tools::render::jump_json(&v.policies, &v.cfg, seed))
        .await
    {
        Ok(Ok(j)) => bytes("application/json", j.to_string()),
        Ok(Err(e)) => text(StatusCode::INTERNAL_SERVER_ERROR, format!("{e:#}")),
        Err(e) => text(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

/// Serves the player for `policies` on `addr` until Ctrl-C; prints
/// `actor view on http://ADDR/` first.
pub fn serve(
    policies: PolicySet,
    cfg: Config,
    checkpoint: String,
    addr: &str,
    seed: u64,
) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    rt.block_on(async move {
        let listener =
            tokio::net::TcpListener::bind(addr).await.with_context(|| format!("binding --addr {addr}"))?;
        println!("actor view on http://{}/ ({checkpoint})", listener.local_addr()?);
        // The config's handshake deadline and idle timeout; each jump is simulated: rated.
        let mut sec = tgpo_proto::net::ServerSecurity::open();
        sec.limits = cfg.security.clone();
        let rate = tgpo_proto::http::Rate::new(JUMPS_PER_S, JUMPS_BURST, sec.counts.clone());
        let view = Arc::new(View { policies, cfg, checkpoint, seed });
        let page = || async { bytes("text/html; charset=utf-8", INDEX_HTML) };
        let app = axum::Router::new()
            .route("/", get(page))
            .route("/index.html", get(page))
            .route("/app.js", get(|| async { bytes("text/javascript; charset=utf-8", APP_JS) }))
            .route("/api/status", get(status))
            .route(
                "/api/jump",
                get(jump).route_layer(axum::middleware::from_fn_with_state(rate, tgpo_proto::http::limit)),
            )
            .fallback(|| async { text(StatusCode::NOT_FOUND, "no such page") })
            .with_state(view);
        let stop = tokio_util::sync::CancellationToken::new();
        let on_signal = stop.clone();
        tokio::spawn(async move {
            let _ = tokio::signal::ctrl_c().await;
            on_signal.cancel();
        });
        let policy = sec.http_policy(CONNECTIONS, PER_ADDRESS, None);
        tgpo_proto::http::serve(listener, app, policy, stop).await;
        Ok(())
    })
}
