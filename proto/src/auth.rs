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

use crate::identity::{Caller, IdentityKey, Presented};
use crate::pb;

/// The cluster token's environment variable (actors, learner ↔ replay).
pub const TOKEN_ENV: &str = "TGPO_TOKEN";
/// The admin token's environment variable (calls that change a run from outside).
pub const ADMIN_TOKEN_ENV: &str = "TGPO_ADMIN_TOKEN";
/// The evaluator token's environment variable: who may register as an evaluator and report
/// validation scores (docs/SECURITY.md).
pub const EVALUATOR_TOKEN_ENV: &str = "TGPO_EVALUATOR_TOKEN";
/// Every secret a process may hold in its environment: a child gets none of them unless it is
/// handed one on purpose.
pub const SECRET_ENVS: [&str; 4] = [TOKEN_ENV, ADMIN_TOKEN_ENV, EVALUATOR_TOKEN_ENV, "TGPO_TOKEN_FILE"];
/// The metadata key of an actor's credential (issued at Hello; docs/SECURITY.md "Identity").
pub const ACTOR_HEADER: &str = "x-tgpo-actor";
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

/// The calls made as an actor: they need its credential (issued at Hello) when the server
/// checks identities, and the handler compares it with the ids the request names.
pub fn needs_credential(path: &str) -> bool {
    const AS_ACTOR: [&str; 5] = [
        "/tgpo.v1.Learner/Report",
        "/tgpo.v1.Learner/ReportValidation",
        "/tgpo.v1.Learner/WatchPolicy",
        "/tgpo.v1.Replay/Insert",
        "/tgpo.v1.Replay/InsertBatch",
    ];
    AS_ACTOR.contains(&path)
}

/// Refused calls and connections, by reason (status and metrics).
#[derive(Debug, Default)]
pub struct Refusals {
    pub missing_token: AtomicU64,
    pub wrong_token: AtomicU64,
    pub not_admin: AtomicU64,
    pub connections_refused: AtomicU64,
    /// Actor calls without a credential this server can check, or with a forged one.
    pub bad_credential: AtomicU64,
    /// Calls naming an actor id (or role) other than their credential's.
    pub not_this_actor: AtomicU64,
}

impl Refusals {
    pub fn to_pb(&self) -> pb::AuthRefusals {
        let l = |c: &AtomicU64| c.load(Ordering::Relaxed);
        pb::AuthRefusals {
            missing_token: l(&self.missing_token),
            wrong_token: l(&self.wrong_token),
            not_admin: l(&self.not_admin),
            connections_refused: l(&self.connections_refused),
            bad_credential: l(&self.bad_credential),
            not_this_actor: l(&self.not_this_actor),
            // The listeners' counts: tgpo_proto::listen::ListenerCounts::to_pb.
            ..Default::default()
        }
    }

    /// Counts and words a request that names another actor than its credential's.
    pub fn not_this_actor(&self, field: &str, named: u32, caller: &Caller) -> Status {
        self.not_this_actor.fetch_add(1, Ordering::Relaxed);
        let own = caller.actor.map_or("none".to_string(), |c| c.actor_id.to_string());
        Status::permission_denied(format!("{field}: {named}, but this credential is actor {own}'s"))
    }
}

/// A server's check of every call: its tokens, the identity key actor credentials are checked
/// with, and its refusal counts. Cloned into each connection's service (`Arc`s).
#[derive(Clone, Debug)]
pub struct Guard {
    cluster: Option<Token>,
    admin: Option<Token>,
    evaluator: Option<Token>,
    identity: Option<IdentityKey>,
    pub refusals: Arc<Refusals>,
}

impl Guard {
    /// `cluster` None: every call is open (a loopback server, or `--insecure`). The admin and
    /// evaluator tokens need a cluster token, and all must differ.
    pub fn new(
        cluster: Option<Token>,
        admin: Option<Token>,
        evaluator: Option<Token>,
    ) -> Result<Self, String> {
        if cluster.is_none() && (admin.is_some() || evaluator.is_some()) {
            return Err(
                "an admin or evaluator token is set but no cluster token: set the cluster token too".into()
            );
        }
        let same = |a: &Option<Token>, b: &Option<Token>| matches!((a, b), (Some(x), Some(y)) if x.0 == y.0);
        if same(&cluster, &admin) {
            return Err("the admin token equals the cluster token: every actor would be an admin".into());
        }
        if same(&cluster, &evaluator) || same(&admin, &evaluator) {
            return Err(
                "the evaluator token equals the cluster or the admin token: set a token of its own".into()
            );
        }
        Ok(Self { cluster, admin, evaluator, identity: None, refusals: Arc::default() })
    }

    /// No tokens: everything open.
    pub fn open() -> Self {
        Self { cluster: None, admin: None, evaluator: None, identity: None, refusals: Arc::default() }
    }

    /// The tokens named by a `[security]` table (files) or the environment.
    pub fn from_config(sec: &crate::config::SecurityConfig) -> Result<Self, String> {
        let cluster = Token::read(TOKEN_ENV, sec.token_file.as_deref())?;
        let admin = Token::read(ADMIN_TOKEN_ENV, sec.admin_token_file.as_deref())?;
        let evaluator = Token::read(EVALUATOR_TOKEN_ENV, sec.evaluator_token_file.as_deref())?;
        Self::new(cluster, admin, evaluator)
    }

    /// Checks actor credentials with `key` from now on (every call of [`needs_credential`]).
    pub fn with_identity(mut self, key: IdentityKey) -> Self {
        self.identity = Some(key);
        self
    }

    /// The identity key shared by the servers of a run: derived from the admin token, if set.
    pub fn shared_identity(&self) -> Option<IdentityKey> {
        self.admin.as_ref().map(|a| IdentityKey::derived_from(a.expose()))
    }

    /// An evaluator token of this process's own when none is configured (the learner's local
    /// evaluator gets it; remote evaluators need a configured one).
    pub fn ensure_evaluator_token(&mut self) {
        if self.cluster.is_some() && self.evaluator.is_none() {
            let hex: String = (0..32).map(|_| format!("{:02x}", rand::random::<u8>())).collect();
            self.evaluator = Some(Token(hex.into()));
        }
    }

    pub fn requires_token(&self) -> bool {
        self.cluster.is_some()
    }

    pub fn checks_identity(&self) -> bool {
        self.identity.is_some()
    }

    /// The cluster token, for this process's own calls (the learner to its replay, its local
    /// actors).
    pub fn cluster_token(&self) -> Option<&Token> {
        self.cluster.as_ref()
    }

    /// The evaluator token, for the learner's local evaluator.
    pub fn evaluator_token(&self) -> Option<&Token> {
        self.evaluator.as_ref()
    }

    /// Which token `presented` is.
    fn presented(&self, presented: &[u8]) -> Option<Presented> {
        let is = |t: &Option<Token>| t.as_ref().is_some_and(|t| t.matches(presented));
        // Each compared, whichever matches (no early exit to time).
        let (admin, evaluator, cluster) = (is(&self.admin), is(&self.evaluator), is(&self.cluster));
        if admin {
            Some(Presented::Admin)
        } else if evaluator {
            Some(Presented::Evaluator)
        } else if cluster {
            Some(Presented::Cluster)
        } else {
            None
        }
    }

    /// Whether a call to `path` with these headers may go on, and who makes it; a refusal is
    /// counted.
    pub fn check(&self, path: &str, headers: &tonic::codegen::http::HeaderMap) -> Result<Caller, Status> {
        let token = self.check_token(path, headers)?;
        let actor = match (&self.identity, needs_credential(path)) {
            (Some(key), true) => {
                let c = headers.get(ACTOR_HEADER).and_then(|v| key.verify(v.as_bytes()));
                if c.is_none() {
                    self.refusals.bad_credential.fetch_add(1, Ordering::Relaxed);
                    return Err(Status::unauthenticated(format!(
                        "{ACTOR_HEADER}: {path} needs the actor credential this run issued at Hello"
                    )));
                }
                c
            }
            _ => None,
        };
        Ok(Caller { token, actor })
    }

    fn check_token(
        &self,
        path: &str,
        headers: &tonic::codegen::http::HeaderMap,
    ) -> Result<Presented, Status> {
        let Some(_) = &self.cluster else { return Ok(Presented::Open) };
        let role = role_of(path);
        if role == Role::Open {
            return Ok(Presented::Open);
        }
        let presented = headers
            .get("authorization")
            .and_then(|v| v.as_bytes().strip_prefix(b"Bearer "))
            .filter(|t| !t.is_empty());
        let Some(presented) = presented else {
            self.refusals.missing_token.fetch_add(1, Ordering::Relaxed);
            return Err(Status::unauthenticated("authorization: a `Bearer <token>` header is required"));
        };
        match (role, self.presented(presented)) {
            (_, None) => {
                self.refusals.wrong_token.fetch_add(1, Ordering::Relaxed);
                Err(Status::unauthenticated("authorization: wrong token"))
            }
            (Role::Admin, Some(p)) if p != Presented::Admin => {
                self.refusals.not_admin.fetch_add(1, Ordering::Relaxed);
                Err(Status::permission_denied(format!(
                    "{path} needs the admin token{}",
                    if self.admin.is_none() { " (none is configured on this server)" } else { "" }
                )))
            }
            (_, Some(p)) => Ok(p),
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

    fn call(&mut self, mut req: tonic::codegen::http::Request<B>) -> Self::Future {
        match self.guard.check(req.uri().path(), req.headers()) {
            Ok(caller) => {
                req.extensions_mut().insert(caller);
                Box::pin(self.inner.call(req))
            }
            Err(status) => Box::pin(std::future::ready(Ok(status.into_http()))),
        }
    }
}

/// The client's side: adds `authorization: Bearer <token>` to every call (nothing without a
/// token) and, once an actor has registered, its credential.
#[derive(Clone, Default)]
pub struct Bearer {
    token: Option<MetadataValue<Ascii>>,
    actor: Option<MetadataValue<Ascii>>,
}

impl Bearer {
    pub fn new(token: Option<&Token>, actor: Option<&str>) -> Self {
        Self { token: token.map(Token::header), actor: actor.and_then(|a| MetadataValue::try_from(a).ok()) }
    }
}

impl tonic::service::Interceptor for Bearer {
    fn call(&mut self, mut req: tonic::Request<()>) -> Result<tonic::Request<()>, Status> {
        if let Some(v) = &self.token {
            req.metadata_mut().insert("authorization", v.clone());
        }
        if let Some(v) = &self.actor {
            req.metadata_mut().insert(ACTOR_HEADER, v.clone());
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
        let g = Guard::new(Some(c), Some(a), None).unwrap();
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
        assert!(Guard::new(Some(same.clone()), Some(same.clone()), None).is_err());
        assert!(Guard::new(Some(t.clone()), None, Some(same.clone())).is_ok());
        assert!(Guard::new(Some(same.clone()), None, Some(same)).is_err());
        assert!(Guard::new(None, Some(t), None).is_err());
    }

    #[test]
    fn actor_calls_need_a_credential_of_this_key_and_evaluators_their_token() {
        let c = Token::new("cluster-token-0123456789", "test").unwrap();
        let e = Token::new("evaluator-token-0123456789", "test").unwrap();
        let key = IdentityKey::from_bytes(&[1; 32]);
        let g = Guard::new(Some(c), None, Some(e)).unwrap().with_identity(key.clone());
        let ins = "/tgpo.v1.Replay/Insert";
        let mut h = headers("Bearer cluster-token-0123456789");
        assert_eq!(g.check(ins, &h).unwrap_err().code(), tonic::Code::Unauthenticated, "no credential");
        let other = IdentityKey::from_bytes(&[2; 32]).issue(5, 3, crate::identity::ActorRole::Train);
        h.insert(ACTOR_HEADER, other.parse().unwrap());
        assert_eq!(g.check(ins, &h).unwrap_err().code(), tonic::Code::Unauthenticated, "another key's");
        h.insert(ACTOR_HEADER, key.issue(5, 3, crate::identity::ActorRole::Train).parse().unwrap());
        let caller = g.check(ins, &h).unwrap();
        assert_eq!((caller.token, caller.actor.map(|a| a.actor_id)), (Presented::Cluster, Some(3)));
        // Status needs no credential; the evaluator token is known as such.
        let ev = g.check("/tgpo.v1.Learner/Status", &headers("Bearer evaluator-token-0123456789")).unwrap();
        assert_eq!(ev, Caller { token: Presented::Evaluator, actor: None });
        assert_eq!(g.refusals.to_pb().bad_credential, 2);
    }
}
