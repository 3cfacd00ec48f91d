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
