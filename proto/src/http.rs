//! The one way tgpo serves HTTP: the learner's dashboard and metrics, and `actor view`. An axum
//! router over a listener that bounds the connections open at once (one more is closed at
//! once), closes a connection after a maximum age where one is set, backs off on accept errors
//! (axum's accept loop: 1 s after an error that is not the peer's) and stops with a token.

use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio_util::sync::CancellationToken;

/// How much one server takes from its peers.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Connections served at once.
    pub connections: usize,
    /// A connection is closed this long after it opened (None: kept while the peer wants, for
    /// event streams).
    pub max_age: Option<Duration>,
}

/// Serves `app` on `listener` until `stop` is cancelled.
pub async fn serve(listener: TcpListener, app: axum::Router, limits: Limits, stop: CancellationToken) {
    let bounded = Bounded { inner: listener, open: Arc::new(Semaphore::new(limits.connections)), limits };
    let served = axum::serve(bounded, app).with_graceful_shutdown(stop.cancelled_owned()).await;
    if let Err(e) = served {
        tracing::warn!("http server: {e}");
    }
}

struct Bounded {
    inner: TcpListener,
    open: Arc<Semaphore>,
    limits: Limits,
}

impl axum::serve::Listener for Bounded {
    type Io = Conn;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Conn, SocketAddr) {
        loop {
            let (stream, addr) = axum::serve::Listener::accept(&mut self.inner).await;
            // Over the limit: the connection is dropped (closed) at once.
            if let Ok(permit) = self.open.clone().try_acquire_owned() {
                let deadline = self.limits.max_age.map(|d| Box::pin(tokio::time::sleep(d)));
                return (Conn { stream, deadline, _permit: permit }, addr);
            }
        }
    }

    fn local_addr(&self) -> io::Result<SocketAddr> {
        self.inner.local_addr()
    }
}

/// An accepted connection: it holds its place among [`Limits::connections`] until dropped and
/// reads end with an error once its maximum age is reached.
pub struct Conn {
    stream: TcpStream,
    deadline: Option<Pin<Box<tokio::time::Sleep>>>,
    _permit: OwnedSemaphorePermit,
}

impl Conn {
    fn expired(&mut self, cx: &mut Context<'_>) -> bool {
        self.deadline.as_mut().is_some_and(|d| d.as_mut().poll(cx).is_ready())
    }
}

impl AsyncRead for Conn {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        if self.expired(cx) {
            return Poll::Ready(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "connection past its maximum age",
            )));
        }
        Pin::new(&mut self.stream).poll_read(cx, buf)
    }
}

impl AsyncWrite for Conn {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }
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
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    async fn get(addr: SocketAddr) -> String {
        let mut s = TcpStream::connect(addr).await.unwrap();
        // A connection closed at once may refuse the write: what it answered is what counts.
        let _ = s.write_all(b"GET / HTTP/1.1\r\nhost: x\r\nconnection: close\r\n\r\n").await;
        let mut out = String::new();
        let _ = s.read_to_string(&mut out).await;
        out
    }

    #[tokio::test]
    async fn connections_over_the_limit_are_closed_and_old_ones_expire_and_stop_ends_it() {
        let app = axum::Router::new().route("/", axum::routing::get(|| async { "hello" }));
        let l = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = l.local_addr().unwrap();
        let stop = CancellationToken::new();
        let limits = Limits { connections: 1, max_age: Some(Duration::from_millis(300)) };
        let server = tokio::spawn(serve(l, app, limits, stop.clone()));
        // One idle connection takes the only place: the next is closed unanswered.
        let idle = TcpStream::connect(addr).await.unwrap();
        tokio::task::yield_now().await;
        let refused = tokio::time::timeout(Duration::from_secs(5), get(addr)).await.unwrap();
        assert!(!refused.contains("hello"), "served over the limit: {refused:?}");
        // The idle one is closed at its maximum age, and its place is free again.
        let mut idle = idle;
        let mut buf = [0u8; 1];
        let n = tokio::time::timeout(Duration::from_secs(5), idle.read(&mut buf)).await.unwrap();
        assert!(matches!(n, Ok(0) | Err(_)), "the idle connection closed: {n:?}");
        let served = tokio::time::timeout(Duration::from_secs(5), get(addr)).await.unwrap();
        assert!(served.contains("200 OK") && served.contains("hello"), "{served:?}");
        stop.cancel();
        tokio::time::timeout(Duration::from_secs(5), server).await.unwrap().unwrap();
    }
}
