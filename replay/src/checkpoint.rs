//! Tables to disk and back. The file is written atomically (`tgpo_proto::fsx`: a temporary
//! file, synced, renamed over `PATH`), so a crash leaves the old checkpoint or the new one,
//! never half of one. A file that
//! is truncated, corrupt (CRC-32 over everything) or of another layout is an error naming the
//! file and what is wrong; nothing is restored from it.
//!
//! Format (little-endian): `TGPOREPL`, format u32, layout version u32, obs_dim u32, act_dim
//! u32, row bytes u32, table count u32; per table: name length u32, name, rows u64, inserted,
//! sampled, evicted, inserts_blocked, samples_blocked (u64 each), then the rows oldest first as
//! raw 256-byte records; last, the CRC-32 of all bytes before it.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use tgpo_proto::shm::ShmTransition;
use tgpo_proto::{ACT_DIM, LAYOUT_VERSION, OBS_DIM};

use crate::error::{ReplayError, Result};
use crate::replay::Replay;
use crate::table::TableCounts;
use tgpo_proto::sync::lock;

const MAGIC: &[u8; 8] = b"TGPOREPL";
const FORMAT: u32 = 1;
const ROW: usize = std::mem::size_of::<ShmTransition>();

/// What a save wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckpointInfo {
    pub path: PathBuf,
    pub bytes: u64,
    /// CRC-32 of the file: equal table contents and counters give equal digests.
    pub digest: u32,
    /// CRC-32 of every byte of the file, the digest included (what a manifest lists).
    pub file_crc32: u32,
    pub seconds: f64,
}

/// One table as read from a file.
#[derive(Debug, Clone, PartialEq)]
pub struct TableSnapshot {
    pub name: String,
    pub rows: Vec<ShmTransition>,
    pub counts: TableCounts,
}

fn cerr(path: &Path, message: impl Into<String>) -> ReplayError {
    ReplayError::Checkpoint { path: path.to_path_buf(), message: message.into() }
}

/// A writer that hashes what passes through.
struct Crc<W: Write> {
    inner: W,
    hasher: crc32fast::Hasher,
    bytes: u64,
}

impl<W: Write> Write for Crc<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes both tables of `replay` to `path` atomically.
pub fn save(replay: &Replay, path: &Path) -> Result<CheckpointInfo> {
    let _one_at_a_time = lock(&replay.save_lock);
    let t0 = Instant::now();
    let io = |e: std::io::Error| cerr(path, e.to_string());
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let (bytes, digest, file_crc32) = tgpo_proto::fsx::write_atomic_with(path, |file| {
        let mut w = Crc {
            inner: std::io::BufWriter::with_capacity(1 << 20, file),
            hasher: Default::default(),
            bytes: 0,
        };
        w.write_all(MAGIC)?;
        for v in
            [FORMAT, LAYOUT_VERSION, OBS_DIM as u32, ACT_DIM as u32, ROW as u32, replay.tables().len() as u32]
        {
            w.write_all(&v.to_le_bytes())?;
        }
        for table in replay.tables() {
            // Copied out under the table's read lock; the disk write happens without it.
            let (rows, c) = table.snapshot();
            let name = table.name().as_bytes();
            w.write_all(&(name.len() as u32).to_le_bytes())?;
            w.write_all(name)?;
            for v in
                [rows.len() as u64, c.inserted, c.sampled, c.evicted, c.inserts_blocked, c.samples_blocked]
            {
                w.write_all(&v.to_le_bytes())?;
            }
            w.write_all(bytemuck::cast_slice(&rows))?;
        }
        let digest = w.hasher.clone().finalize();
        let mut whole = w.hasher;
        whole.update(&digest.to_le_bytes());
        let mut buf = w.inner;
        buf.write_all(&digest.to_le_bytes())?;
        buf.flush()?;
        Ok((w.bytes + 4, digest, whole.finalize()))
    })
    .map_err(io)?;
    let seconds = t0.elapsed().as_secs_f64();
    Ok(CheckpointInfo { path: path.to_path_buf(), bytes, digest, file_crc32, seconds })
}

/// Reads a checkpoint: both tables, or an error naming what is wrong with the file.
pub fn load(path: &Path) -> Result<(Vec<TableSnapshot>, u32)> {
    let data = std::fs::read(path).map_err(|e| cerr(path, e.to_string()))?;
    load_bytes(&data, path)
}

/// [`load`] of a checkpoint's bytes (`path` names it in errors). Any bytes give tables or an
/// error, never a panic (the `replay_checkpoint` fuzz target).
pub fn load_bytes(data: &[u8], path: &Path) -> Result<(Vec<TableSnapshot>, u32)> {
    if data.len() < MAGIC.len() + 4 || &data[..MAGIC.len()] != MAGIC {
        return Err(cerr(path, "not a tgpo replay checkpoint (bad magic)"));
    }
    let (body, trailer) = data.split_at(data.len() - 4);
    let stored = u32::from_le_bytes(trailer.try_into().expect("4 bytes"));
    let digest = crc32fast::hash(body);
    if stored != digest {
        return Err(cerr(
            path,
            format!("checksum mismatch (file says {stored:08x}, contents give {digest:08x}): corrupt or truncated"),
        ));
    }
    let mut r = Reader { data: body, at: MAGIC.len(), path };
    let header = [
        ("format", r.u32()?, FORMAT),
        ("layout version", r.u32()?, LAYOUT_VERSION),
        ("obs_dim", r.u32()?, OBS_DIM as u32),
        ("act_dim", r.u32()?, ACT_DIM as u32),
        ("row bytes", r.u32()?, ROW as u32),
    ];
    for (what, got, want) in header {
        if got != want {
            return Err(cerr(path, format!("{what} is {got}, this build has {want}")));
        }
    }
    let n_tables = r.u32()?;
    let mut tables = Vec::new();
    for _ in 0..n_tables {
        let len = r.u32()? as usize;
        let name =
            String::from_utf8(r.take(len)?.to_vec()).map_err(|_| cerr(path, "table name is not UTF-8"))?;
        let [rows, inserted, sampled, evicted, inserts_blocked, samples_blocked] =
            [r.u64()?, r.u64()?, r.u64()?, r.u64()?, r.u64()?, r.u64()?];
        let raw =
            r.take((rows as usize).checked_mul(ROW).ok_or_else(|| cerr(path, "row count overflows"))?)?;
        let rows: Vec<ShmTransition> = bytemuck::pod_collect_to_vec(raw);
        // A CRC catches accidents, not an edited file: the rows and counters must make sense.
        if rows.len() as u64 > inserted {
            return Err(cerr(
                path,
                format!("table `{name}` holds {} rows but counts {inserted} inserted", rows.len()),
            ));
        }
        if let Some((i, e)) = rows.iter().enumerate().find_map(|(i, r)| r.check().err().map(|e| (i, e))) {
            return Err(cerr(path, format!("table `{name}` row {i}: {e}")));
        }
        let counts = TableCounts {
            size: rows.len(),
            inserted,
            sampled,
            evicted,
            inserts_blocked,
            samples_blocked,
            diff: 0.0,
        };
        tables.push(TableSnapshot { name, rows, counts });
    }
    if r.at != body.len() {
        return Err(cerr(path, format!("{} bytes after the last table", body.len() - r.at)));
    }
    Ok((tables, digest))
}

/// Loads `path` into `replay`'s tables (matched by name; a table missing from the file or
/// unknown to this build is an error, and then nothing is restored).
pub fn restore(replay: &Replay, path: &Path) -> Result<u32> {
    let (snaps, digest) = load(path)?;
    for t in replay.tables() {
        if !snaps.iter().any(|s| s.name == t.name()) {
            return Err(cerr(path, format!("has no table `{}`", t.name())));
        }
    }
    for s in &snaps {
        if !replay.tables().iter().any(|t| t.name() == s.name) {
            return Err(cerr(path, format!("has a table `{}` this build does not know", s.name)));
        }
    }
    for s in snaps {
        let t = replay.tables().iter().find(|t| t.name() == s.name).expect("checked above");
        t.restore(&s.rows, &s.counts);
    }
    Ok(digest)
}

struct Reader<'a> {
    data: &'a [u8],
    at: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self.at.checked_add(n).filter(|e| *e <= self.data.len());
        let end =
            end.ok_or_else(|| cerr(self.path, format!("truncated at byte {} (wanted {n} more)", self.at)))?;
        let s = &self.data[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
}
