//! The run folder as the learner writes it: creates the folder, appends the logs and writes
//! the rest atomically (`tgpo_proto::fsx::write_atomic`).
//!
//! The file names are `tgpo_proto::run_paths::RunPaths` (shared with `actor eval`).
//!
//! A new run refuses a folder that holds anything; `--resume` reopens one.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::Mutex;

use anyhow::Context;
use tgpo_proto::fsx::write_atomic;
use tgpo_proto::pb::EpisodeReport;
pub use tgpo_proto::run_paths::RunPaths;
pub(crate) use tgpo_proto::run_paths::SetPaths;
use tgpo_proto::sync::lock;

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
pub(crate) const VALIDATION_HEADER: &str =
    "seconds,episodes,updates,policy_version,mean_displacement_m,mean_height_m,success_rate,score";

/// Opens a CSV log for appending; a new file gets `header` first.
fn open_append(path: &Path, header: &str) -> std::io::Result<BufWriter<File>> {
    let new = !path.exists();
    let mut w = BufWriter::new(std::fs::OpenOptions::new().create(true).append(true).open(path)?);
    if new {
        writeln!(w, "{header}")?;
        w.flush()?;
    }
    Ok(w)
}

/// An open run folder: its paths and its logs.
pub(crate) struct RunDir {
    pub(crate) paths: RunPaths,
    episodes: Mutex<BufWriter<File>>,
    losses: Mutex<BufWriter<File>>,
    validation: Mutex<BufWriter<File>>,
}

impl RunDir {
    /// Creates the folder of a new run (refusing one that holds anything, unless `reuse`) or,
    /// with `resume`, reopens one that has a complete checkpoint set; writes the config as run.
    pub(crate) fn open(
        root: &Path,
        config_text: &str,
        losses_header: &str,
        resume: bool,
        reuse: bool,
    ) -> anyhow::Result<Self> {
        let paths = RunPaths::new(root);
        if resume {
            anyhow::ensure!(
                crate::service::checkpoint_set::newest_complete(&paths).is_some(),
                "--resume: {} has no complete checkpoint set (none in {})",
                root.display(),
                paths.checkpoints().display()
            );
        } else if let Some(first) = std::fs::read_dir(root).ok().and_then(|mut d| d.next()).filter(|_| !reuse)
        {
            let first = first.map(|e| e.file_name().to_string_lossy().into_owned()).unwrap_or_default();
            anyhow::bail!(
                "run folder {} is not empty (it holds {first}, …): continue that run with --resume, \
                 or give another --run-dir",
                root.display()
            );
        }
        std::fs::create_dir_all(paths.checkpoints())
            .with_context(|| format!("creating {}", paths.checkpoints().display()))?;
        write_atomic(&paths.config(), config_text.as_bytes())?;
        Ok(Self {
            episodes: Mutex::new(open_append(&paths.episodes(), &episode_header())?),
            losses: Mutex::new(open_append(&paths.losses(), losses_header)?),
            validation: Mutex::new(open_append(&paths.validation(), VALIDATION_HEADER)?),
            paths,
        })
    }

    /// Appends one line (its fields, comma-separated, already formatted) to a log.
    fn append(log: &Mutex<BufWriter<File>>, lines: impl IntoIterator<Item = String>) {
        let mut w = lock(log);
        for l in lines {
            let _ = writeln!(w, "{l}");
        }
        let _ = w.flush();
    }

    pub(crate) fn log_episodes(&self, lines: impl IntoIterator<Item = String>) {
        Self::append(&self.episodes, lines)
    }

    pub(crate) fn log_update(&self, line: String) {
        Self::append(&self.losses, [line])
    }

    pub(crate) fn log_validation(&self, line: String) {
        Self::append(&self.validation, [line])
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
    /// Starts the run's next incarnation: reads `run.json` (absent: a new run), counts one
    /// more start and records it.
    pub(crate) fn start(paths: &RunPaths) -> anyhow::Result<Self> {
        let path = paths.run_record();
        let mut rec: RunRecord = match std::fs::read_to_string(&path) {
            Ok(t) => serde_json::from_str(&t).with_context(|| format!("reading {}", path.display()))?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => RunRecord::default(),
            Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
        };
        rec.incarnation += 1;
        if rec.run_id == 0 {
            rec.run_id = rand::random::<u64>() | 1;
        }
        let next = rec.actor_ids_below;
        write_atomic(&path, serde_json::to_string_pretty(&rec)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Self { path, state: Mutex::new((next, rec)) })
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

    #[test]
    fn a_new_run_refuses_a_folder_in_use_and_resume_needs_a_checkpoint() {
        let dir = std::env::temp_dir().join(format!("tgpo-rundir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let e =
            RunDir::open(&dir, "", "h", true, false).err().expect("resume without a checkpoint").to_string();
        assert!(e.contains("no complete checkpoint"), "{e}");
        RunDir::open(&dir, "x = 1\n", "h", false, false).expect("a new folder");
        let e = RunDir::open(&dir, "", "h", false, false).err().expect("a folder in use").to_string();
        assert!(e.contains("not empty") && e.contains("--resume"), "{e}");
        RunDir::open(&dir, "x = 1\n", "h", false, true).expect("reusing a folder without a set");
        let paths = RunPaths::new(&dir);
        let mut set = crate::service::checkpoint_set::SetWriter::begin(&paths).unwrap();
        set.write(&set.paths.agent(), b"").unwrap();
        set.commit(&paths, 0, 3).unwrap();
        RunDir::open(&dir, "x = 1\n", "h", true, false).expect("resuming");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn no_actor_id_is_handed_out_twice_over_restarts() {
        let dir = std::env::temp_dir().join(format!("tgpo-ids-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let paths = RunPaths::new(&dir);
        let first = ActorIds::start(&paths).unwrap();
        assert_eq!(first.incarnation(), 1);
        let a: Vec<u32> = (0..70).map(|_| first.next().unwrap()).collect();
        // A crash: nothing of `first` is saved but what `next` recorded.
        let second = ActorIds::start(&paths).unwrap();
        assert_eq!(second.incarnation(), 2);
        assert_eq!(second.run_id(), first.run_id(), "one id over the run's starts");
        let b = second.next().unwrap();
        assert!(a.iter().all(|&x| x < b), "{b} after {a:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
