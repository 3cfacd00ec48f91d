//! Every gRPC channel's and server's timeouts and keepalives, defined once, so that a dead or
//! black-holed peer is noticed instead of waited on forever.

use std::time::Duration;

use tonic::transport::{Endpoint, Server};

/// How long a connection attempt may take.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
/// HTTP/2 pings on idle and busy connections, and how long an unanswered one may wait before
/// the connection is closed (calls on it then fail and the caller reconnects).
pub const KEEPALIVE_INTERVAL: Duration = Duration::from_secs(10);
pub const KEEPALIVE_TIMEOUT: Duration = Duration::from_secs(20);
/// The deadline of one unary call (registration, a report, a validation).
pub const CALL_TIMEOUT: Duration = Duration::from_secs(15);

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
    match tokio::time::timeout(CALL_TIMEOUT, f).await {
        Ok(r) => r.map(tonic::Response::into_inner),
        Err(_) => Err(tonic::Status::deadline_exceeded(format!("no answer within {CALL_TIMEOUT:?}"))),
    }
}
