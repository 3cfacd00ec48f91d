//! Every gRPC channel's and server's timeouts and keepalives, defined once, so that a dead or
//! black-holed peer is noticed instead of waited on forever.

use std::time::Duration;

use tonic::transport::{Endpoint, Server};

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

/// A client endpoint for `url` with the project's timeouts and keepalives (no per-request
/// deadline: streams such as WatchPolicy and Insert live long; unary calls use [`call`]).
pub fn endpoint(url: &str) -> Result<Endpoint, tonic::transport::Error> {
    Ok(Endpoint::from_shared(url.to_string())?
        .connect_timeout(CONNECT_TIMEOUT)
        .http2_keep_alive_interval(KEEPALIVE_INTERVAL)
        .keep_alive_timeout(KEEPALIVE_TIMEOUT)
        .keep_alive_while_idle(true)
        .tcp_nodelay(true))
}

/// Connects to `url` within [`CONNECT_TIMEOUT`] (a peer that accepts TCP but never completes
/// the HTTP/2 handshake, as behind a partition, is given up on too).
pub async fn connect(url: &str) -> Result<tonic::transport::Channel, tonic::Status> {
    let ep = endpoint(url).map_err(|e| tonic::Status::invalid_argument(format!("address {url:?}: {e}")))?;
    connect_endpoint(ep, url).await
}

/// [`connect`] for an endpoint already configured (windows, limits).
pub async fn connect_endpoint(ep: Endpoint, url: &str) -> Result<tonic::transport::Channel, tonic::Status> {
    match tokio::time::timeout(CONNECT_TIMEOUT, ep.connect()).await {
        Ok(Ok(ch)) => Ok(ch),
        Ok(Err(e)) => Err(tonic::Status::unavailable(format!("{url}: {e}"))),
        Err(_) => Err(tonic::Status::unavailable(format!("{url}: no connection within {CONNECT_TIMEOUT:?}"))),
    }
}

/// A server builder with the same keepalives (a client that vanished is dropped).
pub fn server() -> Server {
    Server::builder()
        .http2_keepalive_interval(Some(KEEPALIVE_INTERVAL))
        .http2_keepalive_timeout(Some(KEEPALIVE_TIMEOUT))
}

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
pub async fn check_health(url: &str, service: &str) -> Result<(), String> {
    use tonic_health::pb::{
        health_check_response::ServingStatus, health_client::HealthClient, HealthCheckRequest,
    };
    let ch = connect(url).await.map_err(|s| s.message().to_string())?;
    let req = HealthCheckRequest { service: service.to_string() };
    let r = call(HealthClient::new(ch).check(req)).await.map_err(|s| format!("{url}: {}", s.message()))?;
    match ServingStatus::try_from(r.status) {
        Ok(ServingStatus::Serving) => Ok(()),
        Ok(other) => Err(format!("{url} {service:?}: {}", other.as_str_name())),
        Err(_) => Err(format!("{url} {service:?}: unknown status {}", r.status)),
    }
}

/// The `health` subcommand of the binaries: exits 0 when SERVING, 1 otherwise (with the
/// reason on stderr).
pub fn health_command(url: &str, service: &str) -> ! {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build();
    let r = match rt {
        Ok(rt) => rt.block_on(check_health(url, service)),
        Err(e) => Err(e.to_string()),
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
