//! `actor view --checkpoint P`: the dashboard's 3D player for test jumps of a saved policy,
//! without training, on `http://ADDR/`. The page and its script (`assets/web/`) are the
//! learner's dashboard's; in this mode it shows only the player.

use std::convert::Infallible;
use std::sync::Arc;

use anyhow::Context;
use http_body_util::Full;
use hyper::body::Bytes;
use hyper::{Request, Response, StatusCode};
use hyper_util::rt::TokioIo;
use serde_json::json;
use tgpo_proto::policy::PolicySet;

use crate::config::Config;

/// The dashboard's page and script, embedded in the actor and the learner.
pub const INDEX_HTML: &str = include_str!("../../../assets/web/index.html");
pub const APP_JS: &str = include_str!("../../../assets/web/app.js");

struct View {
    policies: PolicySet,
    cfg: Config,
    checkpoint: String,
    seed: u64,
}

fn respond(status: StatusCode, kind: &'static str, body: impl Into<Bytes>) -> Response<Full<Bytes>> {
    let mut r = Response::new(Full::new(body.into()));
    *r.status_mut() = status;
    r.headers_mut().insert("content-type", hyper::header::HeaderValue::from_static(kind));
    r
}

async fn handle(
    v: Arc<View>,
    req: Request<hyper::body::Incoming>,
) -> Result<Response<Full<Bytes>>, Infallible> {
    let seed = req
        .uri()
        .query()
        .and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("seed=")))
        .and_then(|s| s.parse().ok())
        .unwrap_or(v.seed);
    Ok(match req.uri().path() {
        "/" | "/index.html" => respond(StatusCode::OK, "text/html; charset=utf-8", INDEX_HTML),
        "/app.js" => respond(StatusCode::OK, "text/javascript; charset=utf-8", APP_JS),
        "/api/status" => {
            let s = json!({"mode": "view", "checkpoint": v.checkpoint, "seed": v.seed,
                "policy_version": v.policies.version,
                "target": (!v.cfg.task.target_conditioned).then_some([v.cfg.task.x_d, v.cfg.task.z_d])});
            respond(StatusCode::OK, "application/json", s.to_string())
        }
        "/api/jump" => {
            let view = v.clone();
            match tokio::task::spawn_blocking(move || {
                crate::tools::render::jump_json(&view.policies, &view.cfg, seed)
            })
            .await
            {
                Ok(Ok(j)) => respond(StatusCode::OK, "application/json", j.to_string()),
                Ok(Err(e)) => respond(StatusCode::INTERNAL_SERVER_ERROR, "text/plain", format!("{e:#}")),
                Err(e) => respond(StatusCode::INTERNAL_SERVER_ERROR, "text/plain", e.to_string()),
            }
        }
        _ => respond(StatusCode::NOT_FOUND, "text/plain", "no such page"),
    })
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
        let view = Arc::new(View { policies, cfg, checkpoint, seed });
        loop {
            let accepted = tokio::select! {
                r = listener.accept() => r,
                _ = tokio::signal::ctrl_c() => return Ok::<(), anyhow::Error>(()),
            };
            let Ok((stream, _)) = accepted else { continue };
            let view = view.clone();
            tokio::spawn(async move {
                let svc = hyper::service::service_fn(move |req| handle(view.clone(), req));
                let _ = hyper::server::conn::http1::Builder::new()
                    .serve_connection(TokioIo::new(stream), svc)
                    .await;
            });
        }
    })
}
