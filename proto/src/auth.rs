//! Bearer tokens on every gRPC service (docs/SECURITY.md): the two roles, the one table of
//! which call needs which, the server's check (a tower layer in front of every service of a
//! server, so nothing reaches a handler unauthenticated) and the client's header.
//!
//! A token is read from an environment variable or a file, never from the config text the
//! learner hands out, never logged (its `Debug` is redacted) and compared in constant time.

use std::fmt;
use std::path::Path;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};

use subtle::ConstantTimeEq;
use tonic::metadata::{Ascii, MetadataValue};
use tonic::Status;

use crate::pb;

/// The cluster token's environment variable (actors, learner ↔ replay).
pub const TOKEN_ENV: &str = "TGPO_TOKEN";
/// The admin token's environment variable (calls that change a run from outside).
pub const ADMIN_TOKEN_ENV: &str = "TGPO_ADMIN_TOKEN";
/// The shortest token accepted: 16 bytes (`deploy/make-certs.sh` makes 32 random bytes, hex).
pub const MIN_TOKEN_BYTES: usize = 16;
/// The longest: a header, not a payload.
pub const MAX_TOKEN_BYTES: usize = 1024;

/// A secret token. `Debug` and `Display` never show it.
#[derive(Clone)]
pub struct Token(Arc<str>);

impl fmt::Debug for Token {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Token(<redacted>)")
    }
}

impl Token {
    /// A token from text (surrounding whitespace, such as a file's newline, removed); `source`
    /// names where it came from in errors.
    pub fn new(text: &str, source: &str) -> Result<Self, String> {
        let t = text.trim();
        if t.len() < MIN_TOKEN_BYTES || t.len() > MAX_TOKEN_BYTES {
            return Err(format!(
                "{source}: a token must be {MIN_TOKEN_BYTES}..={MAX_TOKEN_BYTES} bytes (got {})",
                t.len()
            ));
        }
        if !t.bytes().all(|b| b.is_ascii_graphic()) {
            return Err(format!("{source}: a token must be printable ASCII without spaces"));
        }
        Ok(Self(t.into()))
    }

    /// The token in environment variable `env`, or in `file`; both set is an error (which
    /// one would win is a guess), neither is `None`.
    pub fn read(env: &str, file: Option<&Path>) -> Result<Option<Self>, String> {
        let from_env = std::env::var(env).ok().filter(|v| !v.is_empty());
        match (from_env, file) {
            (Some(_), Some(f)) => {
                Err(format!("both {env} and the file {} give a token: set one", f.display()))
            }
            (Some(v), None) => Self::new(&v, env).map(Some),
            (None, Some(f)) => {
                let text =
                    std::fs::read_to_string(f).map_err(|e| format!("token file {}: {e}", f.display()))?;
                Self::new(&text, &format!("token file {}", f.display())).map(Some)
            }
            (None, None) => Ok(None),
        }
    }

    /// Constant-time comparison with what a peer presented.
    fn matches(&self, presented: &[u8]) -> bool {
        self.0.as_bytes().ct_eq(presented).into()
    }

    /// The token itself, to hand to a child process's environment (never to a log).
    pub fn expose(&self) -> &str {
        &self.0
    }

    /// The `authorization` metadata value that carries it.
    pub fn header(&self) -> MetadataValue<Ascii> {
        // Printable ASCII by construction.
        MetadataValue::try_from(format!("Bearer {}", self.0)).expect("a token is printable ASCII")
    }
}

/// What a call needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Open to anyone: grpc.health.v1 (container and load-balancer probes).
    Open,
    /// The cluster token (or the admin token): registration, weights, reports, inserts,
    /// samples, status, reflection.
    Cluster,
    /// The admin token: what changes a run from outside.
    Admin,
}

/// The one table of which call needs which token, by gRPC path (`/package.Service/Method`).
pub fn role_of(path: &str) -> Role {
    const ADMIN: [&str; 2] = ["/tgpo.v1.Replay/Checkpoint", "/tgpo.v1.Learner/Stop"];
    if path.starts_with("/grpc.health.v1.Health/") {
        Role::Open
    } else if ADMIN.contains(&path) {
        Role::Admin
    } else {
        Role::Cluster
    }
}

/// Refused calls and connections, by reason (status and metrics).
#[derive(Debug, Default)]
pub struct Refusals {
    pub missing_token: AtomicU64,
    pub wrong_token: AtomicU64,
    pub not_admin: AtomicU64,
    pub connections_refused: AtomicU64,
}

impl Refusals {
    pub fn to_pb(&self) -> pb::AuthRefusals {
        let l = |c: &AtomicU64| c.load(Ordering::Relaxed);
        pb::AuthRefusals {
            missing_token: l(&self.missing_token),
            wrong_token: l(&self.wrong_token),
            not_admin: l(&self.not_admin),
            connections_refused: l(&self.connections_refused),
            // The listeners' counts: tgpo_proto::listen::ListenerCounts::to_pb.
            ..Default::default()
        }
    }
}

/// A server's check of every call: its tokens and its refusal counts. Cloned into each
/// connection's service (one `Arc`).
#[derive(Clone, Debug)]
pub struct Guard {
    cluster: Option<Token>,
    admin: Option<Token>,
    pub refusals: Arc<Refusals>,
}

impl Guard {
    /// `cluster` None: every call is open (a loopback server, or `--insecure`). An admin
    /// token needs a cluster token, and must differ from it.
    pub fn new(cluster: Option<Token>, admin: Option<Token>) -> Result<Self, String> {
        match (&cluster, &admin) {
            (None, Some(_)) => return Err("an admin token is set but no cluster token: set both".into()),
            (Some(c), Some(a)) if c.0 == a.0 => {
                return Err("the admin token equals the cluster token: every actor would be an admin".into())
            }
            _ => {}
        }
        Ok(Self { cluster, admin, refusals: Arc::default() })
    }

    /// No tokens: everything open.
    pub fn open() -> Self {
        Self { cluster: None, admin: None, refusals: Arc::default() }
    }

    /// The tokens named by a `[security]` table (files) or the environment.
    pub fn from_config(sec: &crate::config::SecurityConfig) -> Result<Self, String> {
        let cluster = Token::read(TOKEN_ENV, sec.token_file.as_deref())?;
        let admin = Token::read(ADMIN_TOKEN_ENV, sec.admin_token_file.as_deref())?;
        Self::new(cluster, admin)
    }

    pub fn requires_token(&self) -> bool {
        self.cluster.is_some()
    }

    /// The cluster token, for this process's own calls (the learner to its replay, its local
    /// actors).
    pub fn cluster_token(&self) -> Option<&Token> {
        self.cluster.as_ref()
    }

    /// Whether a call to `path` with these headers may go on; the refusal is counted.
    pub fn check(&self, path: &str, headers: &tonic::codegen::http::HeaderMap) -> Result<(), Status> {
        let Some(cluster) = &self.cluster else { return Ok(()) };
        let role = role_of(path);
        if role == Role::Open {
            return Ok(());
        }
        let presented = headers
            .get("authorization")
            .and_then(|v| v.as_bytes().strip_prefix(b"Bearer "))
            .filter(|t| !t.is_empty());
        let Some(presented) = presented else {
            self.refusals.missing_token.fetch_add(1, Ordering::Relaxed);
            return Err(Status::unauthenticated("authorization: a `Bearer <token>` header is required"));
        };
        let is_admin = self.admin.as_ref().is_some_and(|a| a.matches(presented));
        let is_cluster = cluster.matches(presented);
        match role {
            _ if !is_admin && !is_cluster => {
                self.refusals.wrong_token.fetch_add(1, Ordering::Relaxed);
                Err(Status::unauthenticated("authorization: wrong token"))
            }
            Role::Admin if !is_admin => {
                self.refusals.not_admin.fetch_add(1, Ordering::Relaxed);
                Err(Status::permission_denied(format!(
                    "{path} needs the admin token{}",
                    if self.admin.is_none() { " (none is configured on this server)" } else { "" }
                )))
            }
            _ => Ok(()),
        }
    }
}

impl<S> tower::Layer<S> for Guard {
    type Service = Guarded<S>;
    fn layer(&self, inner: S) -> Self::Service {
        Guarded { inner, guard: self.clone() }
    }
}

/// Every service of a server behind [`Guard::check`].
#[derive(Clone, Debug)]
pub struct Guarded<S> {
    inner: S,
    guard: Guard,
}

type BoxFuture<T, E> = Pin<Box<dyn std::future::Future<Output = Result<T, E>> + Send>>;

impl<S, B, R> tower::Service<tonic::codegen::http::Request<B>> for Guarded<S>
where
    S: tower::Service<tonic::codegen::http::Request<B>, Response = tonic::codegen::http::Response<R>>,
    S::Future: Send + 'static,
    R: Default + Send + 'static,
    S::Error: Send + 'static,
{
    type Response = S::Response;
    type Error = S::Error;
    type Future = BoxFuture<Self::Response, Self::Error>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: tonic::codegen::http::Request<B>) -> Self::Future {
        match self.guard.check(req.uri().path(), req.headers()) {
            Ok(()) => Box::pin(self.inner.call(req)),
            Err(status) => Box::pin(std::future::ready(Ok(status.into_http()))),
        }
    }
}

/// The client's side: adds `authorization: Bearer <token>` to every call (nothing without a
/// token).
#[derive(Clone, Default)]
pub struct Bearer(Option<MetadataValue<Ascii>>);

impl Bearer {
    pub fn new(token: Option<&Token>) -> Self {
        Self(token.map(Token::header))
    }
}

impl tonic::service::Interceptor for Bearer {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, Status> {
        if let Some(v) = &self.0 {
            req.metadata_mut().insert("authorization", v.clone());
        }
        Ok(req)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::codegen::http::HeaderMap;

    fn headers(v: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert("authorization", v.parse().unwrap());
        h
    }

    #[test]
    fn roles_and_refusals_by_reason() {
        let c = Token::new("cluster-token-0123456789", "test").unwrap();
        let a = Token::new("admin-token-0123456789ab", "test").unwrap();
        let g = Guard::new(Some(c), Some(a)).unwrap();
        let ins = "/tgpo.v1.Replay/Insert";
        assert_eq!(g.check(ins, &HeaderMap::new()).unwrap_err().code(), tonic::Code::Unauthenticated);
        assert_eq!(
            g.check(ins, &headers("Bearer nope-nope-nope-nope")).unwrap_err().code(),
            tonic::Code::Unauthenticated
        );
        assert_eq!(
            g.check(ins, &headers("cluster-token-0123456789")).unwrap_err().code(),
            tonic::Code::Unauthenticated
        );
        assert!(g.check(ins, &headers("Bearer cluster-token-0123456789")).is_ok());
        assert!(g.check(ins, &headers("Bearer admin-token-0123456789ab")).is_ok());
        let ck = "/tgpo.v1.Replay/Checkpoint";
        assert_eq!(
            g.check(ck, &headers("Bearer cluster-token-0123456789")).unwrap_err().code(),
            tonic::Code::PermissionDenied
        );
        assert!(g.check(ck, &headers("Bearer admin-token-0123456789ab")).is_ok());
        assert!(g.check("/grpc.health.v1.Health/Check", &HeaderMap::new()).is_ok());
        let r = g.refusals.to_pb();
        assert_eq!((r.missing_token, r.wrong_token, r.not_admin), (2, 1, 1));
        assert!(Guard::open().check(ck, &HeaderMap::new()).is_ok());
    }

    #[test]
    fn tokens_are_checked_and_never_shown() {
        assert!(Token::new("short", "x").unwrap_err().contains("16"));
        assert!(Token::new("has a space in it, long", "x").is_err());
        let t = Token::new("  secret-secret-secret\n", "x").unwrap();
        assert!(!format!("{t:?}").contains("secret"));
        let same = Token::new("same-same-same-same", "x").unwrap();
        assert!(Guard::new(Some(same.clone()), Some(same)).is_err());
        assert!(Guard::new(None, Some(t)).is_err());
    }
}
