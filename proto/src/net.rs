//! Every gRPC channel's and server's timeouts, keepalives, credentials and bounds, defined
//! once, so that a dead or black-holed peer is noticed instead of waited on forever and a
//! hostile one holds no more than its share (docs/SECURITY.md).

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use tokio::net::TcpStream;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Channel, ClientTlsConfig, Endpoint, Server};

use crate::auth::{Bearer, Guard, Token, TOKEN_ENV};
use crate::config::SecurityConfig;
use crate::listen::{Backoff, Conn, ListenerCounts, MarkStarted, Policy, Slots, Starting};
use crate::tls;

/// How long a connection attempt may take, TCP and HTTP/2 handshake together ([`connect`]).
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
/// HTTP/2 pings on idle and busy connections, and how long an unanswered one may wait before
/// the connection is closed (calls and streams on it then fail and the caller reconnects): a
/// partitioned peer is noticed within 15 s.
pub const KEEPALIVE_INTERVAL: Duration = Duration::from_secs(5);
pub const KEEPALIVE_TIMEOUT: Duration = Duration::from_secs(10);
/// The deadline of one unary call (registration, a validation).
pub const CALL_TIMEOUT: Duration = Duration::from_secs(15);
/// The deadline of an actor's report: small, answered at once, and the actor's loop waits on
/// it (a partition costs the actor this much stepping per try).
pub const REPORT_TIMEOUT: Duration = Duration::from_secs(3);

/// A client's credentials: the token its calls carry and the TLS it speaks to `https://` URLs.
#[derive(Clone, Default)]
pub struct ClientCreds {
    pub token: Option<Token>,
    pub tls: Option<ClientTlsConfig>,
    /// An actor's credential from its Hello (`x-tgpo-actor`), on every call once registered.
    pub actor: Option<Arc<str>>,
}

impl std::fmt::Debug for ClientCreds {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClientCreds")
            .field("token", &self.token)
            .field("tls", &self.tls.is_some())
            .field("actor", &self.actor.as_ref().map(|_| "<redacted>"))
            .finish()
    }
}

fn env_path(k: &str) -> Option<PathBuf> {
    std::env::var_os(k).filter(|v| !v.is_empty()).map(PathBuf::from)
}

impl ClientCreds {
    /// No token, no TLS (loopback).
    pub fn none() -> Self {
        Self::default()
    }

    /// The token (`TGPO_TOKEN`, or `token_file`) and TLS files given.
    pub fn from_files(
        token_file: Option<&Path>,
        ca: Option<&Path>,
        cert: Option<&Path>,
        key: Option<&Path>,
        domain: Option<&str>,
    ) -> Result<Self, String> {
        Ok(Self {
            token: Token::read(TOKEN_ENV, token_file)?,
            tls: tls::client_config(ca, cert, key, domain)?,
            actor: None,
        })
    }

    /// An evaluator's: the evaluator token (`TGPO_EVALUATOR_TOKEN`) instead of the cluster
    /// token, when it is set.
    pub fn as_evaluator(mut self) -> Result<Self, String> {
        if let Some(t) = Token::read(crate::auth::EVALUATOR_TOKEN_ENV, None)? {
            self.token = Some(t);
        }
        Ok(self)
    }

    /// These credentials with an actor's credential from its Hello.
    pub fn with_actor(mut self, credential: &str) -> Self {
        self.actor = (!credential.is_empty()).then(|| credential.into());
        self
    }

    /// Everything from the environment: `TGPO_TOKEN` or `TGPO_TOKEN_FILE`, `TGPO_TLS_CA`,
    /// `TGPO_TLS_CERT`, `TGPO_TLS_KEY`, `TGPO_TLS_DOMAIN` (health checks, tools).
    pub fn from_env() -> Result<Self, String> {
        let domain = std::env::var(tls::DOMAIN_ENV).ok().filter(|d| !d.is_empty());
        Self::from_files(
            env_path("TGPO_TOKEN_FILE").as_deref(),
            env_path(tls::CA_ENV).as_deref(),
            env_path(tls::CERT_ENV).as_deref(),
            env_path(tls::KEY_ENV).as_deref(),
            domain.as_deref(),
        )
    }

    /// A server's own calls to its peers (the learner to a standalone replay): its cluster
    /// token, `security.tls_ca` to trust and its certificate to present.
    pub fn of_server(sec: &SecurityConfig, guard: &Guard) -> Result<Self, String> {
        Ok(Self {
            actor: None,
            token: guard.cluster_token().cloned(),
            tls: tls::client_config(
                sec.tls_ca.as_deref(),
                sec.tls_cert.as_deref(),
                sec.tls_key.as_deref(),
                None,
            )?,
        })
    }
}

/// A channel whose every call carries the token.
pub type AuthChannel = InterceptedService<Channel, Bearer>;

/// A client endpoint for `url` with the project's timeouts, keepalives and TLS (no
/// per-request deadline: streams such as WatchPolicy and Insert live long; unary calls use
/// [`call`]). An `https://` URL needs a CA to trust.
pub fn endpoint(url: &str, creds: &ClientCreds) -> Result<Endpoint, tonic::Status> {
    let bad = |e: String| tonic::Status::invalid_argument(format!("address {url:?}: {e}"));
    let mut ep = Endpoint::from_shared(url.to_string())
        .map_err(|e| bad(e.to_string()))?
        .connect_timeout(CONNECT_TIMEOUT)
        .http2_keep_alive_interval(KEEPALIVE_INTERVAL)
        .keep_alive_timeout(KEEPALIVE_TIMEOUT)
        .keep_alive_while_idle(true)
        .tcp_nodelay(true);
    if url.starts_with("https://") {
        let Some(t) = &creds.tls else {
            return Err(bad(
                "an https:// URL needs a CA certificate to trust (--tls-ca or TGPO_TLS_CA)".into()
            ));
        };
        ep = ep.tls_config(t.clone()).map_err(|e| bad(e.to_string()))?;
    }
    Ok(ep)
}

/// Connects to `url` within [`CONNECT_TIMEOUT`] (a peer that accepts TCP but never completes
/// the HTTP/2 handshake, as behind a partition, is given up on too).
pub async fn connect(url: &str, creds: &ClientCreds) -> Result<AuthChannel, tonic::Status> {
    connect_endpoint(endpoint(url, creds)?, url, creds).await
}

/// `channel` with `creds`' token on every call.
fn with_token(channel: Channel, creds: &ClientCreds) -> AuthChannel {
    InterceptedService::new(channel, Bearer::new(creds.token.as_ref(), creds.actor.as_deref()))
}

/// A channel that connects on first use (a peer not up yet is waited for by the caller, not
/// an error now); needs a runtime entered.
pub fn connect_lazy(ep: Endpoint, creds: &ClientCreds) -> AuthChannel {
    with_token(ep.connect_lazy(), creds)
}

/// [`connect`] for an endpoint already configured (windows, limits).
pub async fn connect_endpoint(
    ep: Endpoint,
    url: &str,
    creds: &ClientCreds,
) -> Result<AuthChannel, tonic::Status> {
    match tokio::time::timeout(CONNECT_TIMEOUT, ep.connect()).await {
        Ok(Ok(ch)) => Ok(with_token(ch, creds)),
        Ok(Err(e)) => Err(tonic::Status::unavailable(format!("{url}: {}", error_chain(&e)))),
        Err(_) => Err(tonic::Status::unavailable(format!("{url}: no connection within {CONNECT_TIMEOUT:?}"))),
    }
}

/// An error with its sources ("transport error: invalid peer certificate: UnknownIssuer").
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        s.push_str(": ");
        s.push_str(&c.to_string());
        src = c.source();
    }
    s
}

/// What a server checks and bounds: its tokens, its TLS, its limits.
#[derive(Clone, Debug)]
pub struct ServerSecurity {
    pub guard: Guard,
    pub tls: Option<tonic::transport::ServerTlsConfig>,
    pub limits: SecurityConfig,
    /// What this process's listeners counted (gRPC, dashboard, metrics).
    pub counts: Arc<ListenerCounts>,
    /// gRPC connections waiting for their first request.
    starting: Arc<Starting>,
}

impl ServerSecurity {
    /// From `[security]` for a server bound to `bound`. Without a cluster token a server
    /// bound to anything but a loopback address refuses to start, unless `insecure`.
    pub fn new(sec: &SecurityConfig, bound: SocketAddr, insecure: bool) -> Result<Self, String> {
        let guard = Guard::from_config(sec)?;
        if !guard.requires_token() && !bound.ip().is_loopback() && !insecure {
            return Err(format!(
                "{bound} is not a loopback address and no token is set: anyone who reaches it could                  insert, sample and stop the run. Set {TOKEN_ENV} or security.token_file (and TLS:                  security.tls_cert, security.tls_key), or start with --insecure to accept that"
            ));
        }
        if insecure && !guard.requires_token() {
            tracing::warn!(%bound, "--insecure: serving without a token; anyone who reaches this port controls the run");
        }
        let tls = tls::server_config(sec)?;
        if guard.requires_token() && tls.is_none() && !bound.ip().is_loopback() {
            tracing::warn!(%bound, "no TLS (security.tls_cert): tokens cross the network in plaintext");
        }
        Ok(Self { guard, tls, limits: sec.clone(), counts: Arc::default(), starting: Arc::default() })
    }

    /// No tokens, no TLS, default bounds (tests and loopback servers).
    pub fn open() -> Self {
        Self {
            guard: Guard::open(),
            tls: None,
            limits: SecurityConfig::default(),
            counts: Arc::default(),
            starting: Arc::default(),
        }
    }

    /// An HTTP listener (dashboard, metrics, `actor view`) on `bound` for `key`: refused off
    /// loopback unless `insecure`, since it speaks plain HTTP (a `?token=` would cross the
    /// network in plaintext).
    pub fn check_http_addr(key: &str, bound: SocketAddr, insecure: bool) -> Result<(), String> {
        if bound.ip().is_loopback() {
            return Ok(());
        }
        if !insecure {
            return Err(format!(
                "{key} {bound} is not a loopback address: it serves plain HTTP (no TLS), so its \
                 data and any ?token= would cross the network in the clear. Bind it to 127.0.0.1 \
                 (a proxy or an SSH tunnel can carry it further), \"\" turns it off, or start with \
                 --insecure to accept that"
            ));
        }
        tracing::warn!(%bound, key, "--insecure: plain HTTP off loopback");
        Ok(())
    }

    /// How an HTTP listener of this process treats connections: `connections` in all, `per_ip`
    /// from one address, the handshake deadline, the idle timeout, `max_age`.
    pub fn http_policy(&self, connections: usize, per_ip: usize, max_age: Option<Duration>) -> Policy {
        Policy {
            idle: Some(Duration::from_secs_f64(self.limits.idle_timeout_s)),
            max_age,
            ..self.policy(Slots::new(connections, per_ip))
        }
    }

    fn policy(&self, slots: Arc<Slots>) -> Policy {
        Policy {
            slots,
            handshake: Duration::from_secs_f64(self.limits.handshake_timeout_s),
            idle: None,
            max_age: None,
            refusals: self.guard.refusals.clone(),
            counts: self.counts.clone(),
        }
    }

    /// The URL scheme clients must use.
    pub fn scheme(&self) -> &'static str {
        if self.tls.is_some() {
            "https"
        } else {
            "http"
        }
    }

    /// The server builder: keepalives (a client that vanished is dropped), TLS, streams per
    /// connection, a cap on every call's deadline, small headers, the token check in front
    /// of every service, and the mark of a connection's first request (its handshake deadline).
    #[allow(clippy::type_complexity)]
    pub fn server(
        &self,
    ) -> Result<Server<Stack<Guard, Stack<MarkStarted, tower::layer::util::Identity>>>, String> {
        let l = &self.limits;
        let mut b = Server::builder()
            .http2_keepalive_interval(Some(KEEPALIVE_INTERVAL))
            .http2_keepalive_timeout(Some(KEEPALIVE_TIMEOUT))
            .max_concurrent_streams(l.max_streams_per_connection as u32)
            .concurrency_limit_per_connection(l.max_streams_per_connection)
            .timeout(Duration::from_secs_f64(l.max_wait_s) + CALL_GRACE)
            .http2_max_header_list_size(MAX_HEADER_BYTES)
            .http2_max_pending_accept_reset_streams(Some(64));
        if let Some(t) = &self.tls {
            // The connection's own deadline (counted) fires first.
            let t =
                t.clone().timeout(Duration::from_secs_f64(l.handshake_timeout_s) + Duration::from_secs(1));
            b = b.tls_config(t).map_err(|e| format!("TLS: {}", error_chain(&e)))?;
        }
        // Marked before the token check: a refused call is still a request.
        Ok(b.layer(MarkStarted(self.starting.clone())).layer(self.guard.clone()))
    }

    /// Accepted connections within `max_connections` in all and `max_connections_per_ip`
    /// from one address (one beyond them is closed at once and counted), each closed unless
    /// it has done its handshake and sent a request within `handshake_timeout_s`.
    pub fn incoming(
        &self,
        listener: tokio::net::TcpListener,
    ) -> impl tokio_stream::Stream<Item = std::io::Result<Conn<TcpStream>>> + Send + 'static {
        let policy = self.policy(Slots::new(self.limits.max_connections, self.limits.max_connections_per_ip));
        let starting = self.starting.clone();
        futures_util::stream::unfold(
            (listener, policy, starting, Backoff::new()),
            |(listener, policy, starting, mut backoff)| async move {
                let (stream, peer, slot) = policy.accept(&listener, &mut backoff).await;
                let conn = policy.conn(stream, slot, starting.start(peer));
                Some((Ok(conn), (listener, policy, starting, backoff)))
            },
        )
    }
}

type Stack<A, B> = tower::layer::util::Stack<A, B>;

/// Headers one call may carry (a token is small).
pub const MAX_HEADER_BYTES: u32 = 16 << 10;
/// What a server adds to `security.max_wait_s` before it cuts a call off (the handler's own
/// deadline fires first and says more).
pub const CALL_GRACE: Duration = Duration::from_secs(5);

/// Runs one unary call with [`CALL_TIMEOUT`]: a peer that does not answer in time gives
/// DEADLINE_EXCEEDED.
pub async fn call<T>(
    f: impl std::future::Future<Output = Result<tonic::Response<T>, tonic::Status>>,
) -> Result<T, tonic::Status> {
    call_within(CALL_TIMEOUT, f).await
}

/// [`call`] with another deadline.
pub async fn call_within<T>(
    deadline: Duration,
    f: impl std::future::Future<Output = Result<tonic::Response<T>, tonic::Status>>,
) -> Result<T, tonic::Status> {
    match tokio::time::timeout(deadline, f).await {
        Ok(r) => r.map(tonic::Response::into_inner),
        Err(_) => Err(tonic::Status::deadline_exceeded(format!("no answer within {deadline:?}"))),
    }
}

/// A grpc.health.v1 check of `service` ("" = the whole server) at `url`, as container health
/// checks run it (`learner health`, `replay health`): Ok when SERVING, else what was found.
pub async fn check_health(url: &str, service: &str, creds: &ClientCreds) -> Result<(), String> {
    use tonic_health::pb::{
        health_check_response::ServingStatus, health_client::HealthClient, HealthCheckRequest,
    };
    let ch = connect(url, creds).await.map_err(|s| s.message().to_string())?;
    let req = HealthCheckRequest { service: service.to_string() };
    let r = call(HealthClient::new(ch).check(req)).await.map_err(|s| format!("{url}: {}", s.message()))?;
    match ServingStatus::try_from(r.status) {
        Ok(ServingStatus::Serving) => Ok(()),
        Ok(other) => Err(format!("{url} {service:?}: {}", other.as_str_name())),
        Err(_) => Err(format!("{url} {service:?}: unknown status {}", r.status)),
    }
}

/// The `health` subcommand of the binaries: exits 0 when SERVING, 1 otherwise (with the
/// reason on stderr). TLS from the environment ([`ClientCreds::from_env`]); health needs no
/// token.
pub fn health_command(url: &str, service: &str) -> ! {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build();
    let r = match (rt, ClientCreds::from_env()) {
        (Ok(rt), Ok(creds)) => rt.block_on(check_health(url, service, &creds)),
        (Err(e), _) => Err(e.to_string()),
        (_, Err(e)) => Err(e),
    };
    match r {
        Ok(()) => {
            println!("SERVING");
            std::process::exit(0)
        }
        Err(e) => {
            eprintln!("not serving: {e}");
            std::process::exit(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A peer that answers after `after` (on tokio's clock).
    async fn answer_after(after: Duration) -> Result<tonic::Response<u32>, tonic::Status> {
        tokio::time::sleep(after).await;
        Ok(tonic::Response::new(7))
    }

    // On tokio's paused clock: the 15 s deadline is checked without waiting 15 s.
    #[tokio::test(start_paused = true)]
    async fn a_call_gets_its_answer_within_the_deadline_and_deadline_exceeded_after_it() {
        let t0 = tokio::time::Instant::now();
        assert_eq!(call(answer_after(CALL_TIMEOUT - Duration::from_millis(1))).await.unwrap(), 7);
        let late = call(answer_after(CALL_TIMEOUT + Duration::from_millis(1))).await.unwrap_err();
        assert_eq!(late.code(), tonic::Code::DeadlineExceeded);
        assert!(late.message().contains("15s"), "{}", late.message());
        // The late one was given up at the deadline, not when its answer would have come.
        assert_eq!(t0.elapsed(), 2 * CALL_TIMEOUT - Duration::from_millis(1));
        let report =
            call_within(REPORT_TIMEOUT, std::future::pending::<Result<tonic::Response<u32>, _>>()).await;
        assert_eq!(report.unwrap_err().code(), tonic::Code::DeadlineExceeded);
    }
}
