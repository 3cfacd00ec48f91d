//! The one way tgpo serves HTTP: the learner's dashboard and metrics, and `actor view`. An axum
//! router over a listener whose connections follow a [`Policy`] (`listen.rs`: a total and a
//! per-address limit, the handshake deadline, an idle timeout, a maximum age, accept errors
//! backed off), and a per-address rate for heavy endpoints ([`Rate`]); it stops with a token.

use std::collections::HashMap;
use std::io;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use tokio::net::{TcpListener, TcpStream};
use tokio_util::sync::CancellationToken;

use crate::listen::{Backoff, Conn, ListenerCounts, Policy, Start};
use crate::sync::lock;

/// Serves `app` on `listener` until `stop` is cancelled; handlers may extract
/// `ConnectInfo<Peer>`.
pub async fn serve(listener: TcpListener, app: axum::Router, policy: Policy, stop: CancellationToken) {
    let bounded = Bounded { inner: listener, policy, backoff: Backoff::new() };
    let app = app.into_make_service_with_connect_info::<Peer>();
    let served = axum::serve(bounded, app).with_graceful_shutdown(stop.cancelled_owned()).await;
    if let Err(e) = served {
        tracing::warn!("http server: {e}");
    }
}

/// The peer of a request's connection.
#[derive(Debug, Clone, Copy)]
pub struct Peer(pub SocketAddr);

impl axum::extract::connect_info::Connected<axum::serve::IncomingStream<'_, Bounded>> for Peer {
    fn connect_info(stream: axum::serve::IncomingStream<'_, Bounded>) -> Self {
        Peer(*stream.remote_addr())
    }
}

struct Bounded {
    inner: TcpListener,
    policy: Policy,
    backoff: Backoff,
}

impl axum::serve::Listener for Bounded {
    type Io = Conn<TcpStream>;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Conn<TcpStream>, SocketAddr) {
        let (stream, addr, slot) = self.policy.accept(&self.inner, &mut self.backoff).await;
        (self.policy.conn(stream, slot, Start::HeaderEnd(0)), addr)
    }

    fn local_addr(&self) -> io::Result<SocketAddr> {
        self.inner.local_addr()
    }
}

/// Requests per second one address may make to an endpoint, on average, with bursts of
/// `burst`; beyond it 429 Too Many Requests, counted as `rate_limited`.
pub struct Rate {
    per_s: f64,
    burst: f64,
    /// Tokens left and when, by address (bounded: the fullest are forgotten).
    buckets: Mutex<HashMap<IpAddr, (f64, Instant)>>,
    counts: Arc<ListenerCounts>,
}

/// Addresses a [`Rate`] remembers; beyond them those with full buckets are forgotten.
const RATE_ADDRESSES: usize = 4096;

impl Rate {
    pub fn new(per_s: f64, burst: f64, counts: Arc<ListenerCounts>) -> Arc<Self> {
        Arc::new(Self { per_s, burst, buckets: Mutex::default(), counts })
    }

    /// Whether `peer` may go on now (a refusal is counted).
    pub fn allow(&self, peer: IpAddr) -> bool {
        let now = Instant::now();
        let mut b = lock(&self.buckets);
        if b.len() >= RATE_ADDRESSES && !b.contains_key(&peer) {
            let (per_s, burst) = (self.per_s, self.burst);
            b.retain(|_, (t, at)| *t + now.duration_since(*at).as_secs_f64() * per_s < burst);
        }
        let (tokens, at) = b.entry(peer).or_insert((self.burst, now));
        *tokens = (*tokens + now.duration_since(*at).as_secs_f64() * self.per_s).min(self.burst);
        *at = now;
        if *tokens < 1.0 {
            self.counts.rate_limited.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        *tokens -= 1.0;
        true
    }
}

/// A middleware answering 429 to a peer over `rate` (`from_fn_with_state(rate, limit)`).
pub async fn limit(
    axum::extract::State(rate): axum::extract::State<Arc<Rate>>,
    axum::extract::ConnectInfo(Peer(peer)): axum::extract::ConnectInfo<Peer>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> axum::response::Response {
    if rate.allow(peer.ip()) {
        return next.run(req).await;
    }
    text(axum::http::StatusCode::TOO_MANY_REQUESTS, "too many requests from this address: wait a moment")
}

/// A response of `status` with a plain-text body (what went wrong, for people).
pub fn text(status: axum::http::StatusCode, body: impl Into<String>) -> axum::response::Response {
    use axum::response::IntoResponse;
    (status, [(axum::http::header::CONTENT_TYPE, "text/plain; charset=utf-8")], body.into()).into_response()
}

/// A response with `body` as `content_type`.
pub fn bytes(content_type: &'static str, body: impl Into<axum::body::Bytes>) -> axum::response::Response {
    use axum::response::IntoResponse;
    ([(axum::http::header::CONTENT_TYPE, content_type)], body.into()).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::listen::Slots;
    use std::time::Duration;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    async fn get(addr: SocketAddr) -> String {
        let mut s = TcpStream::connect(addr).await.unwrap();
        // A connection closed at once may refuse the write: what it answered is what counts.
        let _ = s.write_all(b"GET / HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n").await;
        let mut out = String::new();
        let _ = s.read_to_string(&mut out).await;
        out
    }

    fn policy(connections: usize, per_ip: usize, max_age: Option<Duration>) -> Policy {
        Policy {
            slots: Slots::new(connections, per_ip),
            handshake: Duration::from_millis(300),
            idle: Some(Duration::from_secs(30)),
            max_age,
            refusals: Arc::default(),
            counts: Arc::default(),
        }
    }

    #[tokio::test]
    async fn connections_over_the_limit_are_closed_and_old_ones_expire_and_stop_ends_it() {
        let app = axum::Router::new().route("/", axum::routing::get(|| async { "hello" }));
        let l = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = l.local_addr().unwrap();
        let stop = CancellationToken::new();
        let p = policy(1, 1, Some(Duration::from_millis(300)));
        let server = tokio::spawn(serve(l, app, p.clone(), stop.clone()));
        // One idle connection takes the only place: the next is closed unanswered.
        let idle = TcpStream::connect(addr).await.unwrap();
        tokio::task::yield_now().await;
        let refused = tokio::time::timeout(Duration::from_secs(5), get(addr)).await.unwrap();
        assert!(!refused.contains("hello"), "served over the limit: {refused:?}");
        // The silent one is closed at its handshake deadline, and its place is free again.
        let mut idle = idle;
        let mut buf = [0u8; 1];
        let n = tokio::time::timeout(Duration::from_secs(5), idle.read(&mut buf)).await.unwrap();
        assert!(matches!(n, Ok(0) | Err(_)), "the idle connection closed: {n:?}");
        let served = tokio::time::timeout(Duration::from_secs(5), get(addr)).await.unwrap();
        assert!(served.contains("200 OK") && served.contains("hello"), "{served:?}");
        assert_eq!(p.counts.handshake_timeouts.load(Ordering::Relaxed), 1);
        assert!(p.refusals.connections_refused.load(Ordering::Relaxed) >= 1);
        stop.cancel();
        tokio::time::timeout(Duration::from_secs(5), server).await.unwrap().unwrap();
    }

    #[test]
    fn a_rate_refuses_a_peer_past_its_burst_and_lets_others_and_it_later_through() {
        let counts = Arc::new(ListenerCounts::default());
        let r = Rate::new(1000.0, 3.0, counts.clone());
        let (a, b) = ("10.0.0.1".parse().unwrap(), "10.0.0.2".parse().unwrap());
        assert!((0..3).all(|_| r.allow(a)));
        assert!(!r.allow(a), "past its burst");
        assert!(r.allow(b), "another address has its own");
        let until = Instant::now() + Duration::from_secs(5);
        while !r.allow(a) {
            assert!(Instant::now() < until, "a's bucket never refilled");
            std::thread::yield_now();
        }
        assert!(counts.rate_limited.load(Ordering::Relaxed) >= 1);
    }
}
