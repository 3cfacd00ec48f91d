//! The run folder as the learner writes it: creates the folder, appends the logs and writes
//! the rest atomically (`tgpo_proto::fsx::write_atomic`).
//!
//! The file names are `tgpo_proto::run_paths::RunPaths` (shared with `actor eval`).
//!
//! A learner holds the folder's lock ([`RunLock`]) for its whole life. A new run refuses a
//! folder that holds anything; `--resume` reopens one. Nothing is written before the start
//! has been checked and set up ([`RunDir::open`]).

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::Context;
use tgpo_proto::fsx::{write_atomic, ExclusiveLock};
use tgpo_proto::pb::EpisodeReport;
pub use tgpo_proto::run_paths::RunPaths;
pub(crate) use tgpo_proto::run_paths::SetPaths;
use tgpo_proto::sync::lock;

use crate::service::state::WriteFailures;

/// The columns of `episodes.csv` after `episode` (its number in the run) and `actor`: each
/// a name and how an actor's episode report writes it, one definition for header and rows.
type EpisodeColumn = (&'static str, fn(&EpisodeReport) -> String);
const EPISODE_COLUMNS: &[EpisodeColumn] = &[
    ("env", |e| e.env_id.to_string()),
    ("actor_episode", |e| e.episode_id.to_string()),
    ("policy_version", |e| e.policy_version.to_string()),
    ("steps", |e| e.steps.to_string()),
    ("x_i", |e| e.x_i.to_string()),
    ("z_i", |e| e.z_i.to_string()),
    ("lifted_off", |e| (e.lifted_off as u8).to_string()),
    ("touched_down", |e| (e.touched_down as u8).to_string()),
    ("lift_off_pitch", |e| e.lift_off_pitch.to_string()),
    ("touch_down_pitch", |e| e.touch_down_pitch.to_string()),
    ("lambda", |e| e.lambda.to_string()),
    ("take_off_factor", |e| e.take_off_factor.to_string()),
    ("return_take_off", |e| e.return_take_off.to_string()),
    ("return_flight_landing", |e| e.return_flight_landing.to_string()),
    ("x_d", |e| e.x_d.to_string()),
    ("z_d", |e| e.z_d.to_string()),
];

/// `episodes.csv`'s header.
pub(crate) fn episode_header() -> String {
    let names: Vec<&str> = EPISODE_COLUMNS.iter().map(|(n, _)| *n).collect();
    format!("episode,actor,{}", names.join(","))
}

/// One `episodes.csv` row: the run's `n`th episode, from `actor`.
pub(crate) fn episode_row(n: u64, actor: u32, e: &EpisodeReport) -> String {
    let values: Vec<String> = EPISODE_COLUMNS.iter().map(|(_, f)| f(e)).collect();
    format!("{n},{actor},{}", values.join(","))
}
/// `validation.csv`: when (time, episodes, env steps, updates), each validation's figures over
/// all its jumps, then the nominal jumps' and the drawn-world jumps' apart (NaN where it made
/// none of that kind; docs/METHOD.md §7).
pub(crate) const VALIDATION_HEADER: &str = "seconds,episodes,env_steps,updates,policy_version,mean_displacement_m,mean_height_m,success_rate,score,nominal_displacement_m,nominal_height_m,nominal_success_rate,drawn_displacement_m,drawn_height_m,drawn_success_rate";
/// The header of a `validation.csv` written before the kinds were apart (until 2026-12-24),
/// still read by `learner ablate --judge`.
pub(crate) const VALIDATION_HEADER_BEFORE_SPLIT: &str =
    "seconds,episodes,updates,policy_version,mean_displacement_m,mean_height_m,success_rate,score";

/// One CSV log, appended one whole line per write. A line cut short (a failed write, a
/// killed run) is cut off before the next line is written, so the file stays parseable.
struct CsvLog {
    path: PathBuf,
    file: File,
    /// The file may end mid-line.
    torn: bool,
}

impl CsvLog {
    /// Opens a log for appending, cutting a torn last line; a new (or empty) file gets `header`.
    /// One written under another header (an older version's columns) is kept aside as
    /// `NAME.N` (the first N free) and a new one begun, so no line lands under the wrong columns.
    fn open(path: &Path, header: &str) -> std::io::Result<Self> {
        set_aside_if_header_differs(path, header)?;
        let file = std::fs::OpenOptions::new().read(true).append(true).create(true).open(path)?;
        let mut log = Self { path: path.to_path_buf(), file, torn: true };
        log.repair()?;
        if log.file.metadata()?.len() == 0 {
            log.append(header)?;
        }
        Ok(log)
    }

    /// Truncates a torn file back to its last '\n'.
    fn repair(&mut self) -> std::io::Result<()> {
        if self.torn {
            self.file.set_len(whole_lines_len(&self.file)?)?;
            self.torn = false;
        }
        Ok(())
    }

    fn append(&mut self, line: &str) -> std::io::Result<()> {
        self.repair()?;
        let r = self.file.write_all(format!("{line}\n").as_bytes());
        self.torn = r.is_err();
        r
    }
}

fn set_aside_if_header_differs(path: &Path, header: &str) -> std::io::Result<()> {
    use std::io::BufRead;
    let Ok(f) = File::open(path) else { return Ok(()) };
    let mut first = String::new();
    std::io::BufReader::new(f).read_line(&mut first)?;
    // A header cut short is no header: the repair cuts it and writes this one.
    match first.strip_suffix('\n') {
        Some(whole) if whole != header => {}
        _ => return Ok(()),
    }
    let aside = (1..)
        .map(|n| PathBuf::from(format!("{}.{n}", path.display())))
        .find(|p| !p.exists())
        .expect("a free name");
    std::fs::rename(path, &aside)?;
    tracing::warn!(
        "{}: written under other columns; kept as {} and begun again",
        path.display(),
        aside.display()
    );
    Ok(())
}

/// The length of `f` up to and with its last '\n' (0: none).
fn whole_lines_len(f: &File) -> std::io::Result<u64> {
    use std::os::unix::fs::FileExt;
    let mut end = f.metadata()?.len();
    let mut buf = vec![0u8; 4096];
    while end > 0 {
        let start = end.saturating_sub(buf.len() as u64);
        let chunk = &mut buf[..(end - start) as usize];
        f.read_exact_at(chunk, start)?;
        if let Some(i) = chunk.iter().rposition(|&b| b == b'\n') {
            return Ok(start + i as u64 + 1);
        }
        end = start;
    }
    Ok(0)
}

/// A learner's hold on its run folder ([`RunPaths::lock`]), taken before anything is written
/// there and kept for the process's life. A start that fails before its first write removes
/// a folder it created.
pub(crate) struct RunLock {
    pub(crate) paths: RunPaths,
    created: bool,
    written: bool,
    _lock: ExclusiveLock,
}

impl RunLock {
    pub(crate) fn take(root: &Path) -> anyhow::Result<Self> {
        let paths = RunPaths::new(root);
        let created = !root.exists();
        std::fs::create_dir_all(root).with_context(|| format!("creating run folder {}", root.display()))?;
        let what = format!("run folder {}", root.display());
        match ExclusiveLock::take(&paths.lock(), &what, "another learner") {
            Ok(lock) => Ok(Self { paths, created, written: false, _lock: lock }),
            Err(e) => {
                if created {
                    let _ = std::fs::remove_dir(root);
                }
                Err(anyhow::anyhow!(e))
            }
        }
    }

    /// Whether this start may use the folder (nothing written): `--resume` needs its newest
    /// complete set `resume_from`; a new run, a folder with nothing in it unless `reuse`.
    pub(crate) fn check(
        &self,
        resume: bool,
        resume_from: Option<&SetPaths>,
        reuse: bool,
    ) -> anyhow::Result<()> {
        let root = self.paths.root.display();
        if resume {
            anyhow::ensure!(
                resume_from.is_some(),
                "--resume: {root} has no complete checkpoint set (none in {})",
                self.paths.checkpoints().display()
            );
        } else if let Some(first) = self.paths.first_entry().filter(|_| !reuse) {
            anyhow::bail!(
                "run folder {root} is not empty (it holds {first}, …): continue that run with --resume, \
                 or give another --run-dir"
            );
        }
        Ok(())
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        if self.created && !self.written {
            let _ = std::fs::remove_file(self.paths.lock());
            let _ = std::fs::remove_dir(&self.paths.root);
        }
    }
}

/// An open run folder: its lock, its paths and its logs.
pub(crate) struct RunDir {
    pub(crate) paths: RunPaths,
    episodes: Mutex<CsvLog>,
    losses: Mutex<CsvLog>,
    validation: Mutex<CsvLog>,
    /// Log lines that could not be written (the run goes on), shared with the status.
    pub(crate) failures: Arc<WriteFailures>,
    _lock: RunLock,
}

impl RunDir {
    /// The first writes of a start, once everything has been checked and set up: the folder's
    /// `checkpoints/`, the config as run and the logs (torn last lines cut).
    pub(crate) fn open(mut lock: RunLock, config_text: &str, losses_header: &str) -> anyhow::Result<Self> {
        let paths = lock.paths.clone();
        lock.written = true;
        std::fs::create_dir_all(paths.checkpoints())
            .with_context(|| format!("creating {}", paths.checkpoints().display()))?;
        write_atomic(&paths.config(), config_text.as_bytes())
            .with_context(|| format!("writing {}", paths.config().display()))?;
        let log = |p: PathBuf, header: &str| {
            CsvLog::open(&p, header).map(Mutex::new).with_context(|| format!("opening {}", p.display()))
        };
        Ok(Self {
            episodes: log(paths.episodes(), &episode_header())?,
            losses: log(paths.losses(), losses_header)?,
            validation: log(paths.validation(), VALIDATION_HEADER)?,
            failures: Arc::default(),
            paths,
            _lock: lock,
        })
    }

    /// Appends lines (fields comma-separated, already formatted) to a log, each whole or not
    /// at all; a line that cannot be written is counted and dropped.
    fn append(&self, log: &Mutex<CsvLog>, lines: impl IntoIterator<Item = String>) {
        let mut w = lock(log);
        for l in lines {
            if let Err(e) = w.append(&l) {
                self.failures.failed(&w.path.display().to_string(), &e);
            }
        }
    }

    pub(crate) fn log_episodes(&self, lines: impl IntoIterator<Item = String>) {
        self.append(&self.episodes, lines)
    }

    pub(crate) fn log_update(&self, line: String) {
        self.append(&self.losses, [line])
    }

    pub(crate) fn log_validation(&self, line: String) {
        self.append(&self.validation, [line])
    }

    /// Writes a file of the folder atomically.
    pub(crate) fn write(&self, path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
        write_atomic(path, bytes).with_context(|| format!("writing {}", path.display()))
    }
}

/// `RUN/run.json`: which start of the run this is, and the actor ids that may have been
/// handed out. Written (durably) before any id is handed out, so that neither a resumed
/// learner's weights nor its ids can be mistaken for an earlier start's.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct RunRecord {
    /// 1 for a new run, one more at each `--resume`: part of every weights version
    /// (`tgpo_proto::policy::PolicySet::incarnation`).
    pub(crate) incarnation: u32,
    /// Every actor id handed out so far is below this.
    pub(crate) actor_ids_below: u32,
    /// The run's random id, the same over its starts (absent in older folders: made at the
    /// next start): in every weights blob's metadata, so actors take only this run's weights.
    #[serde(default)]
    pub(crate) run_id: u64,
}

/// Actor ids are reserved in blocks of this many, one durable write a block.
const ID_BLOCK: u32 = 64;

/// Hands out actor ids, never one twice over the run's starts: each block is recorded in
/// `run.json` before its first id is given.
pub(crate) struct ActorIds {
    path: std::path::PathBuf,
    state: Mutex<(u32, RunRecord)>,
}

impl ActorIds {
    /// The run's next incarnation, from `run.json` (nothing written: [`ActorIds::record`]).
    /// Absent, it is a new run; on `--resume` that is refused unless `new_run_id` (the run's
    /// id and the actor ids handed out are lost: a new id, ids from 0).
    pub(crate) fn read(paths: &RunPaths, resume: bool, new_run_id: bool) -> anyhow::Result<Self> {
        let path = paths.run_record();
        let mut rec: RunRecord = match std::fs::read_to_string(&path) {
            Ok(t) => serde_json::from_str(&t).with_context(|| format!("reading {}", path.display()))?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                anyhow::ensure!(
                    !resume || new_run_id,
                    "--resume: {} is missing (the run's id and the actor ids it handed out): \
                     add --new-run-id to continue under a new run id",
                    path.display()
                );
                RunRecord::default()
            }
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        rec.incarnation += 1;
        if rec.run_id == 0 {
            rec.run_id = rand::random::<u64>() | 1;
        }
        Ok(Self { path, state: Mutex::new((rec.actor_ids_below, rec)) })
    }

    /// Records this start in `run.json` (durably), before any id is handed out.
    pub(crate) fn record(&self) -> anyhow::Result<()> {
        let rec = lock(&self.state).1;
        write_atomic(&self.path, serde_json::to_string_pretty(&rec)?.as_bytes())
            .with_context(|| format!("writing {}", self.path.display()))
    }

    pub(crate) fn incarnation(&self) -> u32 {
        lock(&self.state).1.incarnation
    }

    /// The run's id, as hex (HelloReply.run_id, the blobs' `run_id`).
    pub(crate) fn run_id(&self) -> String {
        format!("{:016x}", lock(&self.state).1.run_id)
    }

    /// The next id; an error if its block could not be recorded (nothing is handed out).
    pub(crate) fn next(&self) -> std::io::Result<u32> {
        let mut s = lock(&self.state);
        let id = s.0;
        if id >= s.1.actor_ids_below {
            let rec = RunRecord {
                actor_ids_below: id
                    .checked_add(ID_BLOCK)
                    .ok_or_else(|| std::io::Error::other("actor ids used up"))?,
                ..s.1
            };
            write_atomic(&self.path, serde_json::to_string_pretty(&rec)?.as_bytes())?;
            s.1 = rec;
        }
        s.0 += 1;
        Ok(id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("tgpo-rundir-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    /// A start: the lock, the check, the first writes.
    fn open(dir: &Path, resume: bool, reuse: bool) -> anyhow::Result<RunDir> {
        let l = RunLock::take(dir)?;
        let from = crate::service::checkpoint_set::newest_complete(&l.paths);
        l.check(resume, from.as_ref(), reuse)?;
        RunDir::open(l, "x = 1\n", "h")
    }

    #[test]
    fn a_new_run_refuses_a_folder_in_use_and_resume_needs_a_checkpoint() {
        let dir = temp("use");
        let e = open(&dir, true, false).err().expect("resume without a checkpoint").to_string();
        assert!(e.contains("no complete checkpoint"), "{e}");
        drop(open(&dir, false, false).expect("a new folder"));
        let e = open(&dir, false, false).err().expect("a folder in use").to_string();
        assert!(e.contains("not empty") && e.contains("--resume"), "{e}");
        drop(open(&dir, false, true).expect("reusing a folder without a set"));
        let paths = RunPaths::new(&dir);
        let mut set = crate::service::checkpoint_set::SetWriter::begin(&paths).unwrap();
        set.write(&set.paths.agent(), b"").unwrap();
        set.commit(&paths, 0, 3).unwrap();
        drop(open(&dir, true, false).expect("resuming"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_second_learner_is_refused_while_the_first_holds_the_folder() {
        let dir = temp("lock");
        let first = open(&dir, false, false).unwrap();
        for (resume, reuse) in [(false, false), (true, false), (false, true)] {
            let e = open(&dir, resume, reuse).err().expect("the folder is held").to_string();
            let folder = format!("run folder {} is in use: another learner", dir.display());
            assert!(e.contains(&folder) && e.contains(&format!("pid {}", std::process::id())), "{e}");
        }
        drop(first);
        drop(open(&dir, false, true).expect("free once the first has gone"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_start_that_fails_before_its_first_write_leaves_the_folder_as_it_was() {
        let dir = temp("failed");
        drop(RunLock::take(&dir).unwrap());
        assert!(!dir.exists(), "a folder this start made is removed");
        std::fs::create_dir_all(&dir).unwrap();
        drop(RunLock::take(&dir).unwrap());
        let l = RunLock::take(&dir).unwrap();
        l.check(false, None, false).expect("a folder holding only its lock file is empty");
        drop(l);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_torn_last_line_is_cut_before_the_next_is_appended() {
        let dir = temp("torn");
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("e.csv");
        std::fs::write(&p, "a,b\n1,2\n3,").unwrap(); // a run killed (or a disk full) mid-line
        let mut log = CsvLog::open(&p, "a,b").unwrap();
        log.append("5,6").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n1,2\n5,6\n");
        // A failed write leaves a part of its line: cut before the next one.
        std::fs::OpenOptions::new().append(true).open(&p).unwrap().write_all(b"7").unwrap();
        log.torn = true;
        log.append("8,9").unwrap();
        assert_eq!(crate::tools::plots::Log::read(&p).unwrap().col("a").unwrap(), &[1.0, 5.0, 8.0]);
        // A file with only a torn header gets its header again.
        std::fs::write(&p, "a,").unwrap();
        CsvLog::open(&p, "a,b").unwrap().append("1,2").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b\n1,2\n");
        // One written under other columns (an older version's) is kept aside, whole.
        CsvLog::open(&p, "a,b,c").unwrap().append("1,2,3").unwrap();
        CsvLog::open(&p, "a,b,c").unwrap().append("4,5,6").unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("e.csv.1")).unwrap(), "a,b\n1,2\n");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a,b,c\n1,2,3\n4,5,6\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_log_line_that_cannot_be_written_is_counted_with_its_error() {
        let dir = temp("fail");
        let run = open(&dir, false, false).unwrap();
        let path = run.paths.episodes();
        // A handle that cannot write stands in for a full disk.
        *lock(&run.episodes) = CsvLog { path: path.clone(), file: File::open(&path).unwrap(), torn: false };
        run.log_episodes(["1".to_string(), "2".to_string()]);
        assert_eq!(run.failures.count(), 2, "each lost line counted");
        assert!(run.failures.last_error().contains("episodes.csv"), "{}", run.failures.last_error());
        drop(run);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn no_actor_id_is_handed_out_twice_over_restarts() {
        let dir = temp("ids");
        std::fs::create_dir_all(&dir).unwrap();
        let paths = RunPaths::new(&dir);
        let e = ActorIds::read(&paths, true, false).err().expect("--resume without run.json").to_string();
        assert!(e.contains("run.json is missing") && e.contains("--new-run-id"), "{e}");
        assert!(!paths.run_record().exists(), "nothing written");
        let first = ActorIds::read(&paths, false, false).unwrap();
        first.record().unwrap();
        assert_eq!(first.incarnation(), 1);
        let a: Vec<u32> = (0..70).map(|_| first.next().unwrap()).collect();
        // A crash: nothing of `first` is saved but what `next` recorded.
        let second = ActorIds::read(&paths, true, false).unwrap();
        second.record().unwrap();
        assert_eq!(second.incarnation(), 2);
        assert_eq!(second.run_id(), first.run_id(), "one id over the run's starts");
        let b = second.next().unwrap();
        assert!(a.iter().all(|&x| x < b), "{b} after {a:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
