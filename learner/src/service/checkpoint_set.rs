//! Checkpoint sets: the agent, its policies, the embedded replay's tables and the run's
//! counters, written as one unit so that a crash at any moment leaves a set that `--resume`
//! can read (docs/DESIGN.md, "Faults").
//!
//! A set is a new folder `checkpoints/set-NNNNNN/`. Each file is written and fsynced
//! (`tgpo_proto::fsx::write_atomic`), then `manifest.json` with every file's size and CRC-32,
//! then the link `checkpoints/latest` is switched to the folder with one rename. A set without
//! a manifest, or whose files do not match it, is torn: resuming skips it with a warning and
//! takes the newest complete one. The newest `training.checkpoints_kept` complete sets are
//! kept; older and torn ones are removed after each commit.

use std::io;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tgpo_proto::fsx::write_atomic;
use tgpo_proto::run_paths::{RunPaths, SetPaths};
use tracing::warn;

/// One file of a set as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct FileEntry {
    pub(crate) name: String,
    pub(crate) bytes: u64,
    pub(crate) crc32: u32,
}

/// `manifest.json`: what a complete set holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub(crate) seq: u64,
    pub updates: u64,
    pub(crate) written_unix_ms: u64,
    pub(crate) files: Vec<FileEntry>,
}

/// A set being written: nothing reads it until [`SetWriter::commit`]. One dropped before its
/// commit (a failed write) removes its folder.
pub(crate) struct SetWriter {
    pub(crate) paths: SetPaths,
    seq: u64,
    files: Vec<FileEntry>,
    committed: bool,
}

fn name_of(path: &Path) -> String {
    path.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned())
}

impl SetWriter {
    /// Starts set number (newest in the folder, torn ones included) + 1.
    pub(crate) fn begin(run: &RunPaths) -> io::Result<Self> {
        let seq = run.sets().first().map_or(1, |(s, _)| s + 1);
        let paths = run.set(seq);
        std::fs::create_dir_all(&paths.dir)?;
        Ok(Self { paths, seq, files: Vec::new(), committed: false })
    }

    /// Writes one file of the set (durably).
    pub(crate) fn write(&mut self, path: &Path, bytes: &[u8]) -> io::Result<()> {
        write_atomic(path, bytes)?;
        self.files.push(FileEntry {
            name: name_of(path),
            bytes: bytes.len() as u64,
            crc32: crc32fast::hash(bytes),
        });
        Ok(())
    }

    /// Records a file that another writer put into the set (durably): its size and the
    /// CRC-32 of all its bytes, as that writer computed them.
    pub(crate) fn record(&mut self, path: &Path, bytes: u64, crc32: u32) {
        self.files.push(FileEntry { name: name_of(path), bytes, crc32 });
    }

    /// Writes the manifest, switches `latest` to this set and removes all but the newest
    /// `keep` complete sets.
    pub(crate) fn commit(mut self, run: &RunPaths, updates: u64, keep: usize) -> io::Result<SetPaths> {
        let files = std::mem::take(&mut self.files);
        let m = Manifest { seq: self.seq, updates, written_unix_ms: unix_ms(), files };
        write_atomic(&self.paths.manifest(), serde_json::to_string_pretty(&m)?.as_bytes())?;
        // Complete from here: kept even if the link or the pruning fails.
        self.committed = true;
        switch_latest(run, &self.paths)?;
        prune(run, keep);
        Ok(self.paths.clone())
    }
}

impl Drop for SetWriter {
    fn drop(&mut self) {
        if !self.committed {
            if let Err(e) = std::fs::remove_dir_all(&self.paths.dir) {
                warn!("removing the failed checkpoint set {}: {e}", self.paths.dir.display());
            }
        }
    }
}

fn unix_ms() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64)
}

/// Points `checkpoints/latest` at `set` with one rename of a new link over the old one.
fn switch_latest(run: &RunPaths, set: &SetPaths) -> io::Result<()> {
    let link = run.latest_link();
    let tmp: PathBuf = run.checkpoints().join(format!(".latest.tmp.{}", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(set.name(), &tmp)?;
    std::fs::rename(&tmp, &link)?;
    std::fs::File::open(run.checkpoints())?.sync_all()
}

/// Removes every set but the newest `keep` complete ones (torn ones too).
fn prune(run: &RunPaths, keep: usize) {
    let mut complete = 0;
    for (_, set) in run.sets() {
        let keep_this = complete < keep && verify(&set).is_ok();
        if keep_this {
            complete += 1;
        } else if let Err(e) = std::fs::remove_dir_all(&set.dir) {
            warn!("removing old checkpoint set {}: {e}", set.dir.display());
        }
    }
}

/// The set's manifest if every file it lists is there with its size and CRC-32.
pub fn verify(set: &SetPaths) -> Result<Manifest, String> {
    let path = set.manifest();
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let m: Manifest = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    for f in &m.files {
        let p = set.dir.join(&f.name);
        let bytes = std::fs::read(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        if bytes.len() as u64 != f.bytes || crc32fast::hash(&bytes) != f.crc32 {
            return Err(format!(
                "{}: {} bytes, CRC-32 {:08x}; the manifest says {} bytes, {:08x}",
                p.display(),
                bytes.len(),
                crc32fast::hash(&bytes),
                f.bytes,
                f.crc32
            ));
        }
    }
    Ok(m)
}

/// The newest complete set of a run, skipping torn ones with a warning; for a run folder of
/// an older layout (the files directly in `checkpoints/`), that folder.
pub fn newest_complete(run: &RunPaths) -> Option<SetPaths> {
    for (_, set) in run.sets() {
        match verify(&set) {
            Ok(_) => return Some(set),
            Err(e) => warn!("checkpoint set {} is torn, skipped: {e}", set.name()),
        }
    }
    let legacy = SetPaths { dir: run.checkpoints() };
    legacy.agent().exists().then_some(legacy)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run_dir(name: &str) -> RunPaths {
        let dir = std::env::temp_dir().join(format!("tgpo-sets-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("checkpoints")).unwrap();
        RunPaths::new(&dir)
    }

    fn write_set(run: &RunPaths, content: &[u8], keep: usize) -> SetPaths {
        let mut w = SetWriter::begin(run).unwrap();
        let (a, s) = (w.paths.agent(), w.paths.state());
        w.write(&a, content).unwrap();
        w.write(&s, b"{}").unwrap();
        // A file another writer made (the replay's tables).
        let tables = [content, b"tables"].concat();
        std::fs::write(w.paths.replay(), &tables).unwrap();
        w.record(&w.paths.replay(), tables.len() as u64, crc32fast::hash(&tables));
        w.commit(run, 7, keep).unwrap()
    }

    #[test]
    fn the_newest_complete_set_is_resumed_and_a_torn_one_skipped() {
        let run = run_dir("torn");
        assert!(newest_complete(&run).is_none());
        let first = write_set(&run, b"first", 3);
        assert_eq!(std::fs::read(run.latest().agent()).unwrap(), b"first");
        let second = write_set(&run, b"second", 3);
        assert_eq!(newest_complete(&run), Some(second.clone()));
        assert_eq!(std::fs::read(run.latest().agent()).unwrap(), b"second");
        // A crash while writing the third set: files but no manifest.
        let torn = SetWriter::begin(&run).unwrap();
        std::fs::write(torn.paths.agent(), b"half").unwrap();
        std::mem::forget(torn); // a crash runs no drop
        assert_eq!(newest_complete(&run), Some(second.clone()));
        // A file changed after its manifest (a disk that lost a write).
        std::fs::write(second.agent(), b"sec0nd").unwrap();
        assert_eq!(newest_complete(&run), Some(first));
        let _ = std::fs::remove_dir_all(&run.root);
    }

    #[test]
    fn a_set_that_fails_before_its_commit_leaves_no_folder() {
        let run = run_dir("failed");
        let first = write_set(&run, b"first", 3);
        let mut w = SetWriter::begin(&run).unwrap();
        let a = w.paths.agent();
        w.write(&a, b"x").unwrap();
        assert!(w.write(&w.paths.dir.join("no/such/dir"), b"y").is_err(), "a write fails");
        drop(w);
        assert_eq!(run.sets().into_iter().map(|(_, s)| s).collect::<Vec<_>>(), vec![first]);
        let _ = std::fs::remove_dir_all(&run.root);
    }

    #[test]
    fn only_the_newest_sets_are_kept() {
        let run = run_dir("keep");
        for i in 0..5u8 {
            write_set(&run, &[i], 2);
        }
        let seqs: Vec<u64> = run.sets().iter().map(|(s, _)| *s).collect();
        assert_eq!(seqs, vec![5, 4]);
        assert_eq!(std::fs::read(run.latest().agent()).unwrap(), [4u8]);
        let _ = std::fs::remove_dir_all(&run.root);
    }
}
