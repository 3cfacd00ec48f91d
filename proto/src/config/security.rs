//! The `[security]` table: who may call the learner's and the replay's services, over what, and
//! how much a peer may hold (docs/SECURITY.md). It names files, never secrets: the config is
//! handed to actors as it is.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{in_range, Invalid};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SecurityConfig {
    /// File holding the cluster token (actors, learner ↔ replay); the environment variable
    /// `TGPO_TOKEN` instead, not both. None: no token (allowed on loopback addresses only,
    /// or with `--insecure`).
    pub token_file: Option<PathBuf>,
    /// File holding the admin token (Checkpoint, Stop); `TGPO_ADMIN_TOKEN` instead. None: no
    /// admin calls while a cluster token is set.
    pub admin_token_file: Option<PathBuf>,
    /// File holding the evaluator token (`TGPO_EVALUATOR_TOKEN` instead): only a caller with it
    /// (or the admin token) registers as an evaluator and reports validation scores. None: the
    /// learner makes one for its local evaluator; remote evaluators are refused.
    pub evaluator_token_file: Option<PathBuf>,
    /// The server's certificate chain and private key (PEM): TLS on the gRPC port. Both or
    /// neither. The learner presents them to a standalone replay as its client certificate.
    pub tls_cert: Option<PathBuf>,
    pub tls_key: Option<PathBuf>,
    /// CA certificate (PEM) that client certificates must chain to: mutual TLS. Needs
    /// `tls_cert`.
    pub tls_client_ca: Option<PathBuf>,
    /// CA certificate (PEM) the learner trusts for an `https://` replay_url.
    pub tls_ca: Option<PathBuf>,
    /// Open connections a server keeps, in all and from one IP address; beyond them a new
    /// connection is closed at once. 1..=65,536; defaults 1,024 and 128.
    pub max_connections: usize,
    pub max_connections_per_ip: usize,
    /// Concurrent calls on one connection (HTTP/2 streams). 1..=1,024; default 64.
    pub max_streams_per_connection: usize,
    /// The longest any unary call may run, seconds (a Sample's `timeout_ms` is capped to
    /// it, a client's deadline too). 1..=3,600; default 60.
    pub max_wait_s: f64,
    /// Sample calls that may wait at once; beyond it RESOURCE_EXHAUSTED. 1..=4,096; default 64.
    pub max_pending_samples: usize,
    /// Actors the learner tracks; beyond it the longest silent is dropped. 16..=1,000,000;
    /// default 4,096.
    pub max_actors: usize,
    /// Reports one actor may send per second on average (bursts of 4 s worth); beyond it
    /// RESOURCE_EXHAUSTED and the report is not counted. 0.1..=1,000; default 10.
    pub reports_per_s: f64,
    /// Registrations (Hello) one IP address may make per second on average (bursts of
    /// `max(64, 4 s worth)`); beyond it RESOURCE_EXHAUSTED. Each registration is a new actor
    /// id with its own report budget. 0.01..=1,000; default 1.
    pub hellos_per_s: f64,
    /// Seconds a new connection has to finish its TLS handshake and send its first request
    /// (HTTP/2 preface and headers, or an HTTP/1 request's headers) on every listener; beyond
    /// it the connection is closed and counted. 0.5..=60; default 5.
    pub handshake_timeout_s: f64,
    /// Seconds an HTTP connection (dashboard, metrics, `actor view`) may stay without a byte
    /// either way before it is closed (gRPC has HTTP/2 pings instead). 1..=3,600; default 30.
    pub idle_timeout_s: f64,
    /// Bytes of Sample replies being built at once; a Sample whose reply does not fit waits
    /// (within its timeout) and is then refused RESOURCE_EXHAUSTED. 1 MiB..=64 GiB; default
    /// 256 MiB.
    pub max_reply_bytes_in_flight: usize,
    /// WatchPolicy streams the learner serves at once, in all and to one IP address; beyond
    /// them RESOURCE_EXHAUSTED (counted). 1..=65,536; defaults 1,024 and 64.
    pub max_watch_streams: usize,
    pub max_watch_streams_per_ip: usize,
}

impl Default for SecurityConfig {
    fn default() -> Self {
        Self {
            token_file: None,
            admin_token_file: None,
            evaluator_token_file: None,
            tls_cert: None,
            tls_key: None,
            tls_client_ca: None,
            tls_ca: None,
            max_connections: 1024,
            max_connections_per_ip: 128,
            max_streams_per_connection: 64,
            max_wait_s: 60.0,
            max_pending_samples: 64,
            max_actors: 4096,
            reports_per_s: 10.0,
            hellos_per_s: 1.0,
            handshake_timeout_s: 5.0,
            idle_timeout_s: 30.0,
            max_reply_bytes_in_flight: 256 << 20,
            max_watch_streams: 1024,
            max_watch_streams_per_ip: 64,
        }
    }
}

impl SecurityConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        in_range("security.max_connections", self.max_connections as f64, 1.0, 65536.0)?;
        in_range("security.max_connections_per_ip", self.max_connections_per_ip as f64, 1.0, 65536.0)?;
        in_range("security.max_streams_per_connection", self.max_streams_per_connection as f64, 1.0, 1024.0)?;
        in_range("security.max_wait_s", self.max_wait_s, 1.0, 3600.0)?;
        in_range("security.max_pending_samples", self.max_pending_samples as f64, 1.0, 4096.0)?;
        in_range("security.max_actors", self.max_actors as f64, 16.0, 1e6)?;
        in_range("security.reports_per_s", self.reports_per_s, 0.1, 1000.0)?;
        in_range("security.hellos_per_s", self.hellos_per_s, 0.01, 1000.0)?;
        in_range("security.handshake_timeout_s", self.handshake_timeout_s, 0.5, 60.0)?;
        in_range("security.idle_timeout_s", self.idle_timeout_s, 1.0, 3600.0)?;
        in_range(
            "security.max_reply_bytes_in_flight",
            self.max_reply_bytes_in_flight as f64,
            1048576.0,
            68719476736.0,
        )?;
        in_range("security.max_watch_streams", self.max_watch_streams as f64, 1.0, 65536.0)?;
        in_range("security.max_watch_streams_per_ip", self.max_watch_streams_per_ip as f64, 1.0, 65536.0)?;
        if self.tls_cert.is_some() != self.tls_key.is_some() {
            return Err(Invalid::new(
                "security.tls_key",
                "tls_cert and tls_key go together: set both or neither",
            ));
        }
        if self.tls_client_ca.is_some() && self.tls_cert.is_none() {
            return Err(Invalid::new(
                "security.tls_client_ca",
                "mutual TLS needs the server's tls_cert and tls_key",
            ));
        }
        Ok(())
    }
}
