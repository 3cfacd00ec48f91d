//! What every listener of a tgpo process does with a connection before and while it serves it
//! (gRPC in `net.rs`, HTTP in `http.rs`): places within a total and a per-address limit, a
//! handshake deadline (TLS done and the first request sent), an idle timeout, a maximum age,
//! accept errors backed off instead of spun on, and the file descriptors all of it needs
//! checked against RLIMIT_NOFILE at start (docs/SECURITY.md "Bounds on what a peer controls").

use std::collections::HashMap;
use std::future::Future;
use std::io;
use std::net::{IpAddr, SocketAddr};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::{Instant, Sleep};
use tonic::codegen::http::Request;

use crate::auth::Refusals;
use crate::config::SecurityConfig;
use crate::pb;
use crate::sync::lock;

/// What the listeners of one process counted (beside `Refusals::connections_refused`).
#[derive(Debug, Default)]
pub struct ListenerCounts {
    /// Connections closed for not completing the handshake and their first request in time.
    pub handshake_timeouts: AtomicU64,
    /// HTTP connections closed after `security.idle_timeout_s` without a byte either way.
    pub idle_closed: AtomicU64,
    /// Accepts that failed for this process's reasons (EMFILE, ENFILE, ...), each backed off.
    pub accept_errors: AtomicU64,
    /// Dashboard requests refused for coming faster than its per-address rate.
    pub rate_limited: AtomicU64,
}

impl ListenerCounts {
    /// `refusals` with these counts added: the `auth` of a status.
    pub fn to_pb(&self, refusals: &Refusals) -> pb::AuthRefusals {
        let l = |c: &AtomicU64| c.load(Ordering::Relaxed);
        pb::AuthRefusals {
            handshake_timeouts: l(&self.handshake_timeouts),
            idle_closed: l(&self.idle_closed),
            accept_errors: l(&self.accept_errors),
            rate_limited: l(&self.rate_limited),
            ..refusals.to_pb()
        }
    }
}

/// Places taken, in all and by peer address: connections, or streams (WatchPolicy).
#[derive(Debug)]
pub struct Slots {
    max: usize,
    per_ip: usize,
    /// Places taken by peer address, and their sum under key `None`.
    open: Mutex<HashMap<Option<IpAddr>, usize>>,
    refused: AtomicU64,
}

impl Slots {
    pub fn new(max: usize, per_ip: usize) -> Arc<Self> {
        Arc::new(Self { max, per_ip, open: Mutex::default(), refused: AtomicU64::new(0) })
    }

    /// A place for `peer`, or None (counted) when it or everyone holds the most allowed.
    pub fn take(self: &Arc<Self>, peer: IpAddr) -> Option<Slot> {
        let mut open = lock(&self.open);
        let (all, one) = (open.get(&None).copied().unwrap_or(0), open.get(&Some(peer)).copied().unwrap_or(0));
        if all >= self.max || one >= self.per_ip {
            self.refused.fetch_add(1, Ordering::Relaxed);
            return None;
        }
        *open.entry(None).or_default() += 1;
        *open.entry(Some(peer)).or_default() += 1;
        Some(Slot { slots: self.clone(), peer })
    }

    /// Places taken now.
    pub fn open(&self) -> usize {
        lock(&self.open).get(&None).copied().unwrap_or(0)
    }

    /// Places refused so far.
    pub fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }
}

/// One place among [`Slots`], given back when dropped.
#[derive(Debug)]
pub struct Slot {
    slots: Arc<Slots>,
    peer: IpAddr,
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut open = lock(&self.slots.open);
        for k in [None, Some(self.peer)] {
            if let Some(n) = open.get_mut(&k) {
                *n = n.saturating_sub(1);
                if *n == 0 {
                    open.remove(&k);
                }
            }
        }
    }
}

/// Waits after an accept error: 100 ms, doubling to 1 s, from the start again after a success.
#[derive(Debug)]
pub(crate) struct Backoff(Duration);

impl Backoff {
    const FIRST: Duration = Duration::from_millis(100);
    const MAX: Duration = Duration::from_secs(1);

    pub(crate) fn new() -> Self {
        Self(Self::FIRST)
    }

    /// The wait after this error.
    pub(crate) fn next(&mut self) -> Duration {
        let d = self.0;
        self.0 = (d * 2).min(Self::MAX);
        d
    }

    pub(crate) fn reset(&mut self) {
        self.0 = Self::FIRST;
    }
}

/// An error of the peer's making (it went before we took it): the next accept may go at once.
fn peer_error(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::ConnectionAborted | io::ErrorKind::ConnectionReset | io::ErrorKind::ConnectionRefused
    )
}

/// How one listener treats its connections.
#[derive(Debug, Clone)]
pub struct Policy {
    pub slots: Arc<Slots>,
    /// Closed unless its handshake and first request are done by then.
    pub handshake: Duration,
    /// Closed after this long without a byte either way (None: kept; HTTP/2 pings instead).
    pub idle: Option<Duration>,
    /// Closed this long after it opened (None: no maximum).
    pub max_age: Option<Duration>,
    pub refusals: Arc<Refusals>,
    pub counts: Arc<ListenerCounts>,
}

impl Policy {
    /// The next connection within the limits (one beyond them is closed at once and counted).
    /// An accept error of this process (out of descriptors) is counted and waited on.
    pub(crate) async fn accept(
        &self,
        l: &TcpListener,
        backoff: &mut Backoff,
    ) -> (TcpStream, SocketAddr, Slot) {
        loop {
            match l.accept().await {
                Ok((stream, peer)) => {
                    backoff.reset();
                    let Some(slot) = self.slots.take(peer.ip()) else {
                        self.refusals.connections_refused.fetch_add(1, Ordering::Relaxed);
                        continue;
                    };
                    let _ = stream.set_nodelay(true);
                    return (stream, peer, slot);
                }
                Err(e) if peer_error(&e) => continue,
                Err(e) => {
                    let n = self.counts.accept_errors.fetch_add(1, Ordering::Relaxed) + 1;
                    let wait = backoff.next();
                    if n.is_power_of_two() {
                        tracing::warn!(error = %e, errors = n, ?wait, "accepting a connection failed; waiting");
                    }
                    tokio::time::sleep(wait).await;
                }
            }
        }
    }

    /// `io` under this policy's deadlines; `start` says when its first request has come.
    pub(crate) fn conn<S>(&self, io: S, slot: Slot, start: Start) -> Conn<S> {
        let now = Instant::now();
        let at = |d: Option<Duration>| d.map(|d| Box::pin(tokio::time::sleep_until(now + d)));
        Conn {
            _slot: slot,
            io,
            start,
            handshake: at(Some(self.handshake)),
            idle: self.idle.map(|d| (d, now, Box::pin(tokio::time::sleep_until(now + d)))),
            max_age: at(self.max_age),
            counts: self.counts.clone(),
        }
    }
}

/// How a connection shows it has sent its first request.
#[derive(Debug)]
pub(crate) enum Start {
    /// Set from outside: the gRPC server's layer marks it in [`Starting`] under its peer's
    /// address.
    Marked { flag: Arc<AtomicBool>, starting: Arc<Starting>, peer: SocketAddr },
    /// HTTP/1: the end of the first request's headers (`\r\n\r\n`) has been read; the last
    /// bytes read so far.
    HeaderEnd(u32),
}

impl Start {
    fn done(&self) -> bool {
        match self {
            Start::Marked { flag, .. } => flag.load(Ordering::Relaxed),
            Start::HeaderEnd(_) => false,
        }
    }

    /// Looks at `bytes` just read: whether the first request is in.
    fn read(&mut self, bytes: &[u8]) -> bool {
        match self {
            Start::Marked { flag, .. } => flag.load(Ordering::Relaxed),
            Start::HeaderEnd(tail) => {
                for &b in bytes {
                    *tail = (*tail << 8) | b as u32;
                    if *tail == u32::from_be_bytes(*b"\r\n\r\n") {
                        return true;
                    }
                }
                false
            }
        }
    }
}

/// The connections of a gRPC listener that have not sent a request yet, by peer address (a
/// connection's own): the server's layer marks one when its first request comes.
#[derive(Debug, Default)]
pub struct Starting(Mutex<HashMap<SocketAddr, Arc<AtomicBool>>>);

impl Starting {
    /// A connection from `peer` waiting for its first request.
    pub(crate) fn start(self: &Arc<Self>, peer: SocketAddr) -> Start {
        let flag = Arc::new(AtomicBool::new(false));
        lock(&self.0).insert(peer, flag.clone());
        Start::Marked { flag, starting: self.clone(), peer }
    }

    /// The first request of the connection from `peer` has come.
    pub fn mark(&self, peer: SocketAddr) {
        if let Some(m) = lock(&self.0).remove(&peer) {
            m.store(true, Ordering::Relaxed);
        }
    }

    fn forget(&self, peer: SocketAddr) {
        lock(&self.0).remove(&peer);
    }
}

/// The gRPC server's layer that marks a connection's first request in [`Starting`].
#[derive(Debug, Clone)]
pub struct MarkStarted(pub Arc<Starting>);

impl<S> tower::Layer<S> for MarkStarted {
    type Service = Marking<S>;
    fn layer(&self, inner: S) -> Marking<S> {
        Marking { inner, starting: self.0.clone() }
    }
}

/// [`MarkStarted`]'s service.
#[derive(Debug, Clone)]
pub struct Marking<S> {
    inner: S,
    starting: Arc<Starting>,
}

impl<S, B> tower::Service<Request<B>> for Marking<S>
where
    S: tower::Service<Request<B>>,
{
    type Response = S::Response;
    type Error = S::Error;
    type Future = S::Future;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request<B>) -> S::Future {
        use tonic::transport::server::{TcpConnectInfo, TlsConnectInfo};
        let x = req.extensions();
        let peer = x
            .get::<TcpConnectInfo>()
            .and_then(TcpConnectInfo::remote_addr)
            .or_else(|| x.get::<TlsConnectInfo<TcpConnectInfo>>().and_then(|t| t.get_ref().remote_addr()));
        if let Some(p) = peer {
            self.starting.mark(p);
        }
        self.inner.call(req)
    }
}

/// An accepted connection: it holds its [`Slot`] until dropped, and its reads fail (so the
/// server closes it) once a deadline of its [`Policy`] passes.
pub struct Conn<S> {
    /// Given back before `io` closes: a peer that saw the close finds its place free.
    _slot: Slot,
    io: S,
    start: Start,
    handshake: Option<Pin<Box<Sleep>>>,
    /// The timeout, the last byte's time, and the timer.
    idle: Option<(Duration, Instant, Pin<Box<Sleep>>)>,
    max_age: Option<Pin<Box<Sleep>>>,
    counts: Arc<ListenerCounts>,
}

fn fired(d: &mut Option<Pin<Box<Sleep>>>, cx: &mut Context<'_>) -> bool {
    d.as_mut().is_some_and(|d| d.as_mut().poll(cx).is_ready())
}

fn timed_out(what: &str) -> Poll<io::Result<()>> {
    Poll::Ready(Err(io::Error::new(io::ErrorKind::TimedOut, what.to_string())))
}

impl<S> Drop for Conn<S> {
    fn drop(&mut self) {
        if let Start::Marked { starting, peer, .. } = &self.start {
            starting.forget(*peer);
        }
    }
}

impl tonic::transport::server::Connected for Conn<TcpStream> {
    type ConnectInfo = tonic::transport::server::TcpConnectInfo;
    fn connect_info(&self) -> Self::ConnectInfo {
        self.io.connect_info()
    }
}

impl<S> Conn<S> {
    fn active(&mut self) {
        if let Some((_, last, _)) = &mut self.idle {
            *last = Instant::now();
        }
    }

    /// The deadline passed, if one did (counted).
    fn expired(&mut self, cx: &mut Context<'_>) -> Option<&'static str> {
        if self.handshake.is_some() && self.start.done() {
            self.handshake = None;
        }
        if fired(&mut self.handshake, cx) {
            self.counts.handshake_timeouts.fetch_add(1, Ordering::Relaxed);
            return Some("no handshake and first request within security.handshake_timeout_s");
        }
        if fired(&mut self.max_age, cx) {
            return Some("connection past its maximum age");
        }
        if let Some((d, last, timer)) = &mut self.idle {
            // The timer runs from the last byte: moved on (and polled again) when there was one.
            while timer.as_mut().poll(cx).is_ready() {
                if Instant::now() >= *last + *d {
                    self.counts.idle_closed.fetch_add(1, Ordering::Relaxed);
                    return Some("idle past security.idle_timeout_s");
                }
                timer.as_mut().reset(*last + *d);
            }
        }
        None
    }
}

impl<S: AsyncRead + Unpin> AsyncRead for Conn<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        if let Some(what) = self.expired(cx) {
            return timed_out(what);
        }
        let before = buf.filled().len();
        let r = Pin::new(&mut self.io).poll_read(cx, buf);
        if let Poll::Ready(Ok(())) = r {
            let new = &buf.filled()[before..];
            if !new.is_empty() {
                let this = &mut *self;
                if this.handshake.is_some() && this.start.read(new) {
                    this.handshake = None;
                }
                this.active();
            }
        }
        r
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Conn<S> {
    fn poll_write(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &[u8]) -> Poll<io::Result<usize>> {
        let r = Pin::new(&mut self.io).poll_write(cx, buf);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.active();
        }
        r
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let r = Pin::new(&mut self.io).poll_write_vectored(cx, bufs);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.active();
        }
        r
    }
    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

/// File descriptors kept beside the listeners' connections: checkpoints and logs, shared
/// memory, the runtime, local actors' pipes.
pub const FD_RESERVE: usize = 256;

/// Raises the soft RLIMIT_NOFILE to the hard one where allowed; the soft limit then.
pub fn raise_nofile() -> u64 {
    // SAFETY: getrlimit/setrlimit with a valid pointer to a local struct.
    unsafe {
        let mut l = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut l) != 0 {
            return u64::MAX;
        }
        if l.rlim_cur < l.rlim_max {
            let raised = libc::rlimit { rlim_cur: l.rlim_max, rlim_max: l.rlim_max };
            if libc::setrlimit(libc::RLIMIT_NOFILE, &raised) == 0 {
                l.rlim_cur = l.rlim_max;
            }
        }
        l.rlim_cur
    }
}

/// Checks that `sec.max_connections`, `others` (the process's HTTP listeners' connections)
/// and `reserve` fit in `nofile` descriptors. A `max_connections` left at its default is
/// lowered to fit (and `max_connections_per_ip` with it); one set is refused naming the keys.
pub fn fit_descriptors(
    sec: &mut SecurityConfig,
    others: usize,
    reserve: usize,
    nofile: u64,
) -> Result<(), String> {
    let need = sec.max_connections + others + reserve;
    if need as u64 <= nofile {
        return Ok(());
    }
    let room = (nofile as usize).saturating_sub(others + reserve);
    if sec.max_connections == SecurityConfig::default().max_connections && room >= 16 {
        tracing::warn!(
            max_connections = room,
            nofile,
            "security.max_connections lowered from its default to fit RLIMIT_NOFILE"
        );
        sec.max_connections = room;
        sec.max_connections_per_ip = sec.max_connections_per_ip.min(room);
        return Ok(());
    }
    Err(format!(
        "security.max_connections = {} (and {others} dashboard and metrics connections, {reserve} \
         descriptors kept for files, shared memory and actors) need {need} file descriptors, but \
         RLIMIT_NOFILE allows {nofile}: lower security.max_connections or raise the limit (ulimit -n)",
        sec.max_connections
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accept_errors_back_off_from_100_ms_doubling_to_1_s_and_start_again_after_a_success() {
        let mut b = Backoff::new();
        let waits: Vec<u64> = (0..6).map(|_| b.next().as_millis() as u64).collect();
        assert_eq!(waits, [100, 200, 400, 800, 1000, 1000]);
        b.reset();
        assert_eq!(b.next(), Duration::from_millis(100));
        let e = io::Error::from_raw_os_error(libc::EMFILE);
        assert!(!peer_error(&e), "EMFILE is ours: backed off");
        assert!(peer_error(&io::Error::from(io::ErrorKind::ConnectionAborted)));
    }

    #[test]
    fn connection_limits_must_fit_the_descriptors_and_a_default_is_lowered_to_fit() {
        let mut sec = SecurityConfig::default();
        fit_descriptors(&mut sec, 48, FD_RESERVE, 4096).unwrap();
        assert_eq!(sec.max_connections, 1024);
        fit_descriptors(&mut sec, 48, FD_RESERVE, 1024).unwrap();
        assert_eq!((sec.max_connections, sec.max_connections_per_ip), (1024 - 48 - 256, 128));
        let mut set = SecurityConfig { max_connections: 2000, ..SecurityConfig::default() };
        let e = fit_descriptors(&mut set, 48, FD_RESERVE, 1024).unwrap_err();
        assert!(
            e.starts_with("security.max_connections = 2000") && e.contains("RLIMIT_NOFILE allows 1024"),
            "{e}"
        );
        let mut tiny = SecurityConfig::default();
        assert!(fit_descriptors(&mut tiny, 48, FD_RESERVE, 300).is_err(), "no room at all is an error");
    }

    #[test]
    fn slots_hold_a_total_and_a_per_address_limit_and_come_back_when_dropped() {
        let s = Slots::new(3, 2);
        let (a, b) = ("127.0.0.1".parse().unwrap(), "127.0.0.2".parse().unwrap());
        let a1 = s.take(a).unwrap();
        let _a2 = s.take(a).unwrap();
        assert!(s.take(a).is_none(), "a third from one address");
        let _b1 = s.take(b).unwrap();
        assert!(s.take(b).is_none(), "a fourth in all");
        drop(a1);
        assert!(s.take(b).is_some());
        assert_eq!(s.refused(), 2);
    }

    fn policy(handshake: Duration, idle: Option<Duration>) -> Policy {
        Policy {
            slots: Slots::new(4, 4),
            handshake,
            idle,
            max_age: None,
            refusals: Arc::default(),
            counts: Arc::default(),
        }
    }

    async fn read_until_closed<S: AsyncRead + Unpin>(c: &mut S) -> io::Result<Vec<u8>> {
        use tokio::io::AsyncReadExt;
        let mut out = [0; 64];
        let mut n = 0;
        loop {
            match c.read(&mut out[n..]).await? {
                0 => return Ok(out[..n].to_vec()),
                k => n += k,
            }
        }
    }

    // On tokio's paused clock, over an in-memory pipe.
    #[tokio::test(start_paused = true)]
    async fn a_silent_peer_is_cut_at_the_handshake_deadline_and_an_idle_one_at_the_idle_timeout() {
        use tokio::io::AsyncWriteExt;
        let p = policy(Duration::from_secs(5), Some(Duration::from_secs(30)));
        let ip = "127.0.0.1".parse().unwrap();
        let (server, _client) = tokio::io::duplex(64);
        let mut silent = p.conn(server, p.slots.take(ip).unwrap(), Start::HeaderEnd(0));
        let t0 = Instant::now();
        let e = read_until_closed(&mut silent).await.unwrap_err();
        assert_eq!((e.kind(), t0.elapsed()), (io::ErrorKind::TimedOut, Duration::from_secs(5)));
        assert_eq!(p.counts.handshake_timeouts.load(Ordering::Relaxed), 1);

        // A request in time disarms the deadline; then 30 s of silence close it.
        let (server, mut client) = tokio::io::duplex(64);
        let mut c = p.conn(server, p.slots.take(ip).unwrap(), Start::HeaderEnd(0));
        client.write_all(b"GET / HTTP/1.1\r\nhost: x\r\n").await.unwrap();
        tokio::time::sleep(Duration::from_secs(3)).await;
        client.write_all(b"\r\n").await.unwrap();
        let t1 = Instant::now();
        let e = read_until_closed(&mut c).await.unwrap_err();
        assert!(e.to_string().contains("idle"), "{e}");
        assert_eq!(t1.elapsed(), Duration::from_secs(30));
        assert_eq!(p.counts.handshake_timeouts.load(Ordering::Relaxed), 1);
        assert_eq!(p.counts.idle_closed.load(Ordering::Relaxed), 1);
        drop((silent, c));
        assert_eq!(p.slots.open(), 0);
    }

    #[tokio::test(start_paused = true)]
    async fn a_connection_marked_started_keeps_its_place_past_the_deadline() {
        let p = policy(Duration::from_secs(5), None);
        let starting = Arc::new(Starting::default());
        let peer: SocketAddr = "127.0.0.1:4000".parse().unwrap();
        let (server, client) = tokio::io::duplex(64);
        let mut c = p.conn(server, p.slots.take(peer.ip()).unwrap(), starting.start(peer));
        starting.mark(peer);
        tokio::time::sleep(Duration::from_secs(6)).await;
        drop(client);
        assert_eq!(read_until_closed(&mut c).await.unwrap(), b"");
        assert_eq!(p.counts.handshake_timeouts.load(Ordering::Relaxed), 0);
    }
}
