//! TLS (rustls, through tonic) from PEM files: a server's identity and optional client CA
//! (mutual TLS), a client's trusted CA and optional certificate. Every error names the file.

use std::path::Path;
use std::time::Duration;

use tonic::transport::{Certificate, ClientTlsConfig, Identity, ServerTlsConfig};

use crate::config::SecurityConfig;

/// How long a TLS handshake may take before the connection is dropped.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Client-side environment variables (actors, health checks): the CA to trust for `https://`
/// URLs, and a certificate and key for servers that ask for one (mutual TLS).
pub const CA_ENV: &str = "TGPO_TLS_CA";
pub const CERT_ENV: &str = "TGPO_TLS_CERT";
pub const KEY_ENV: &str = "TGPO_TLS_KEY";
/// The name the server's certificate must carry, when it is not the URL's host.
pub const DOMAIN_ENV: &str = "TGPO_TLS_DOMAIN";

fn pem(path: &Path, what: &str) -> Result<Vec<u8>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{what} {}: {e}", path.display()))?;
    if !bytes.windows(11).any(|w| w == b"-----BEGIN ") {
        return Err(format!("{what} {}: not a PEM file (no -----BEGIN line)", path.display()));
    }
    Ok(bytes)
}

/// The server's TLS, if `[security]` names a certificate.
pub fn server_config(sec: &SecurityConfig) -> Result<Option<ServerTlsConfig>, String> {
    let (Some(cert), Some(key)) = (&sec.tls_cert, &sec.tls_key) else { return Ok(None) };
    let identity = Identity::from_pem(pem(cert, "security.tls_cert")?, pem(key, "security.tls_key")?);
    let mut tls = ServerTlsConfig::new().identity(identity).timeout(HANDSHAKE_TIMEOUT);
    if let Some(ca) = &sec.tls_client_ca {
        tls = tls.client_ca_root(Certificate::from_pem(pem(ca, "security.tls_client_ca")?));
    }
    Ok(Some(tls))
}

/// A client's TLS from files: `ca` to trust, `cert` and `key` to present (both or neither),
/// `domain` to expect instead of the URL's host.
pub fn client_config(
    ca: Option<&Path>,
    cert: Option<&Path>,
    key: Option<&Path>,
    domain: Option<&str>,
) -> Result<Option<ClientTlsConfig>, String> {
    let Some(ca) = ca else {
        if cert.is_some() || key.is_some() {
            return Err("a client certificate needs the CA to trust too (TGPO_TLS_CA)".into());
        }
        return Ok(None);
    };
    let mut tls = ClientTlsConfig::new()
        .ca_certificate(Certificate::from_pem(pem(ca, "CA")?))
        .timeout(HANDSHAKE_TIMEOUT);
    match (cert, key) {
        (Some(c), Some(k)) => {
            tls = tls.identity(Identity::from_pem(pem(c, "client certificate")?, pem(k, "client key")?));
        }
        (None, None) => {}
        _ => return Err("a client certificate and its key go together".into()),
    }
    if let Some(d) = domain {
        tls = tls.domain_name(d);
    }
    Ok(Some(tls))
}
