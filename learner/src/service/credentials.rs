//! The run's identity key (docs/SECURITY.md "Identity"): actor credentials are issued with it
//! at Hello and checked with it by the server's guard on every call made as an actor.

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;

use anyhow::Context;
use tgpo_proto::auth::Guard;
use tgpo_proto::identity::IdentityKey;
use tgpo_proto::run_paths::RunPaths;

/// Bytes of `identity.key`.
const KEY_BYTES: usize = 32;

/// The run's key, and the bytes still to be written to `identity.key` where it is new.
pub(crate) struct RunKey {
    pub(crate) key: IdentityKey,
    fresh: Option<[u8; KEY_BYTES]>,
}

/// The key derived from the admin token when there is one (a standalone replay derives the
/// same), else the run's `identity.key`, read on resume or made new (written by
/// [`RunKey::record`] with the run's first writes), so that actors that outlive a learner keep
/// their credentials.
pub(crate) fn identity_key(guard: &Guard, paths: &RunPaths) -> anyhow::Result<RunKey> {
    if let Some(key) = guard.shared_identity() {
        return Ok(RunKey { key, fresh: None });
    }
    let path = paths.identity_key();
    match std::fs::read(&path) {
        Ok(bytes) if bytes.len() == KEY_BYTES => {
            return Ok(RunKey { key: IdentityKey::from_bytes(&bytes), fresh: None })
        }
        Ok(bytes) => {
            anyhow::bail!("{}: {} bytes, an identity key has {KEY_BYTES}", path.display(), bytes.len())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    }
    let bytes: [u8; KEY_BYTES] = rand::random();
    Ok(RunKey { key: IdentityKey::from_bytes(&bytes), fresh: Some(bytes) })
}

impl RunKey {
    /// Writes a new key to `identity.key`, owner-only (nothing where the key is not new).
    pub(crate) fn record(&self, paths: &RunPaths) -> anyhow::Result<()> {
        let Some(bytes) = self.fresh else { return Ok(()) };
        let path = paths.identity_key();
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&path)
            .with_context(|| format!("creating {}", path.display()))?;
        f.write_all(&bytes).and_then(|()| f.sync_all()).with_context(|| format!("writing {}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn the_run_key_is_made_once_owner_only_and_read_again() {
        let dir = std::env::temp_dir().join(format!("tgpo-idkey-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let paths = RunPaths::new(&dir);
        let a = identity_key(&Guard::open(), &paths).unwrap();
        assert!(!paths.identity_key().exists(), "nothing is written before the run's first writes");
        a.record(&paths).unwrap();
        let a = a.key;
        let mode = std::fs::metadata(paths.identity_key()).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        let b = identity_key(&Guard::open(), &paths).unwrap().key;
        let c = a.issue(1, 2, tgpo_proto::identity::ActorRole::Train);
        assert!(b.verify(c.as_bytes()).is_some(), "a resumed learner checks the old credentials");
        std::fs::write(paths.identity_key(), b"short").unwrap();
        let e = identity_key(&Guard::open(), &paths).err().unwrap().to_string();
        assert!(e.contains("identity.key") && e.contains("32"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
