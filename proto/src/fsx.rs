//! Durable file writes, defined once: every checkpoint, record and blob a tgpo process keeps
//! goes through [`write_atomic`], so a reader sees the old file or the new one, never a part.
//! [`ExclusiveLock`] keeps a second process off a folder or file another one writes.

use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` by way of a temporary file in the same folder, fsynced, renamed
/// over `path`, and the folder fsynced.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |f| f.write_all(bytes))
}

/// [`write_atomic`] for a file written piece by piece: `write` fills the temporary file (a
/// failure leaves `path` as it was and removes the temporary).
pub fn write_atomic_with<T>(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<T>,
) -> std::io::Result<T> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp.{}", std::process::id()));
    let out = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        let out = write(&mut f)?;
        f.sync_all()?;
        Ok(out)
    })();
    if out.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return out;
    }
    std::fs::rename(&tmp, path)?;
    // The rename is durable once the folder is.
    std::fs::File::open(dir)?.sync_all()?;
    out
}

/// An exclusive lock on a lock file (`flock`, released when the process ends, however it
/// ends), held as long as the value lives. The file records the holder's pid.
#[derive(Debug)]
pub struct ExclusiveLock {
    _file: std::fs::File,
}

impl ExclusiveLock {
    /// Takes the lock on `file` (created if absent) for `what` (e.g. "run folder runs/a"), or
    /// refuses in one line: `holder` (e.g. "another learner") holds it, with its pid if recorded.
    pub fn take(file: &Path, what: &str, holder: &str) -> Result<Self, String> {
        let open = std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(false).open(file);
        let mut f = open.map_err(|e| format!("{what}: opening its lock file {}: {e}", file.display()))?;
        match f.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let pid = std::fs::read_to_string(file).ok().and_then(|t| t.trim().parse::<u32>().ok());
                let by = pid.map_or(String::new(), |p| format!(" (pid {p})"));
                return Err(format!("{what} is in use: {holder}{by} holds its lock {}", file.display()));
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(format!("{what}: locking {}: {e}", file.display()))
            }
        }
        // Best effort: the pid only names the holder in the message above.
        let _ = f.set_len(0).and_then(|_| writeln!(f, "{}", std::process::id())).and_then(|_| f.flush());
        Ok(Self { _file: f })
    }

    /// The lock file of a single file (a standalone replay's checkpoint): `PATH.lock`.
    pub fn beside(path: &Path) -> PathBuf {
        let mut name = path.as_os_str().to_os_string();
        name.push(".lock");
        PathBuf::from(name)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_second_lock_on_a_file_is_refused_naming_the_holder_until_the_first_is_dropped() {
        let dir = std::env::temp_dir().join(format!("tgpo-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("x.lock");
        let first = super::ExclusiveLock::take(&p, "run folder d", "another learner").unwrap();
        let e = super::ExclusiveLock::take(&p, "run folder d", "another learner").unwrap_err();
        assert!(
            e.contains("run folder d is in use: another learner")
                && e.contains(&format!("pid {}", std::process::id())),
            "{e}"
        );
        drop(first);
        super::ExclusiveLock::take(&p, "run folder d", "another learner").expect("free again");
        assert_eq!(super::ExclusiveLock::beside(&dir.join("r.ckpt")), dir.join("r.ckpt.lock"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn write_atomic_replaces_the_whole_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("tgpo-fsx-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.json");
        super::write_atomic(&p, b"first, longer").unwrap();
        super::write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
