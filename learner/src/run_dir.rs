//! The run folder: the one place that knows every file of a run, creates the folder, appends
//! the logs and writes the rest atomically (`tgpo_proto::fsx::write_atomic`).
//!
//! ```text
//! RUN/config.toml                 the config as run
//! RUN/episodes.csv                every finished episode (actors' reports)
//! RUN/losses.csv                  every 50th update's losses, α, Q, entropies
//! RUN/validation.csv              every validation of the evaluator actor
//! RUN/*.svg                       the training figures (crate::plots), redrawn from the logs
//! RUN/actor-N.log, evaluator.log  local actors' logs
//! RUN/checkpoints/agent.safetensors    every network, target, optimizer moment, counter
//! RUN/checkpoints/policy.safetensors   the policies alone (`actor eval --checkpoint`)
//! RUN/checkpoints/replay.ckpt          the embedded replay's tables
//! RUN/checkpoints/state.json           the run's counters
//! RUN/checkpoints/best_policy.safetensors, best.json   the best policy so far and its record
//! ```
//!
//! A new run refuses a folder that holds anything; `--resume` reopens one.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::Context;
use tgpo_proto::fsx::write_atomic;

/// The paths of a run folder's files (nothing opened).
#[derive(Debug, Clone, PartialEq)]
pub struct RunPaths {
    pub root: PathBuf,
}

impl RunPaths {
    pub fn new(root: &Path) -> Self {
        Self { root: root.to_path_buf() }
    }
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    pub fn episodes(&self) -> PathBuf {
        self.root.join("episodes.csv")
    }
    pub fn losses(&self) -> PathBuf {
        self.root.join("losses.csv")
    }
    pub fn validation(&self) -> PathBuf {
        self.root.join("validation.csv")
    }
    /// A training figure, e.g. `curves.svg`.
    pub fn figure(&self, name: &str) -> PathBuf {
        self.root.join(name)
    }
    pub fn actor_log(&self, i: usize) -> PathBuf {
        self.root.join(format!("actor-{i}.log"))
    }
    pub fn evaluator_log(&self) -> PathBuf {
        self.root.join("evaluator.log")
    }
    pub fn checkpoints(&self) -> PathBuf {
        self.root.join("checkpoints")
    }
    pub fn agent(&self) -> PathBuf {
        self.checkpoints().join("agent.safetensors")
    }
    pub fn policy(&self) -> PathBuf {
        self.checkpoints().join("policy.safetensors")
    }
    pub fn replay(&self) -> PathBuf {
        self.checkpoints().join("replay.ckpt")
    }
    pub fn state(&self) -> PathBuf {
        self.checkpoints().join("state.json")
    }
    pub fn best_policy(&self) -> PathBuf {
        self.checkpoints().join("best_policy.safetensors")
    }
    pub fn best_record(&self) -> PathBuf {
        self.checkpoints().join("best.json")
    }

    /// The default folder of a new run: `runs/<config name>-s<seed>-<UTC time>`.
    pub fn default_for(config: &Path, seed: u64) -> PathBuf {
        let name = config.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("runs").join(format!("{name}-s{seed}-{}", utc_stamp(std::time::SystemTime::now())))
    }
}

/// `YYYYMMDDTHHMMSSZ` of a time (UTC, proleptic Gregorian).
pub fn utc_stamp(t: std::time::SystemTime) -> String {
    let s = t.duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs()) as i64;
    let (days, rem) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    // Howard Hinnant's days-to-civil.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + (m <= 2) as i64;
    format!("{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

pub const EPISODE_HEADER: &str = "episode,actor,env,actor_episode,policy_version,steps,x_i,z_i,lifted_off,touched_down,lift_off_pitch,touch_down_pitch,lambda,take_off_factor,return_take_off,return_flight_landing";
pub const VALIDATION_HEADER: &str =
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
pub struct RunDir {
    pub paths: RunPaths,
    episodes: Mutex<BufWriter<File>>,
    losses: Mutex<BufWriter<File>>,
    validation: Mutex<BufWriter<File>>,
}

impl RunDir {
    /// Creates the folder of a new run (refusing one that holds anything) or, with `resume`,
    /// reopens one that has a checkpoint; writes the config as run.
    pub fn open(root: &Path, config_text: &str, losses_header: &str, resume: bool) -> anyhow::Result<Self> {
        let paths = RunPaths::new(root);
        if resume {
            anyhow::ensure!(
                paths.agent().exists(),
                "--resume: {} has no checkpoint ({} is missing)",
                root.display(),
                paths.agent().display()
            );
        } else if let Some(first) = std::fs::read_dir(root).ok().and_then(|mut d| d.next()) {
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
            episodes: Mutex::new(open_append(&paths.episodes(), EPISODE_HEADER)?),
            losses: Mutex::new(open_append(&paths.losses(), losses_header)?),
            validation: Mutex::new(open_append(&paths.validation(), VALIDATION_HEADER)?),
            paths,
        })
    }

    /// Appends one line (its fields, comma-separated, already formatted) to a log.
    fn append(log: &Mutex<BufWriter<File>>, lines: impl IntoIterator<Item = String>) {
        let mut w = log.lock().unwrap_or_else(|e| e.into_inner());
        for l in lines {
            let _ = writeln!(w, "{l}");
        }
        let _ = w.flush();
    }

    pub fn log_episodes(&self, lines: impl IntoIterator<Item = String>) {
        Self::append(&self.episodes, lines)
    }

    pub fn log_update(&self, line: String) {
        Self::append(&self.losses, [line])
    }

    pub fn log_validation(&self, line: String) {
        Self::append(&self.validation, [line])
    }

    /// Writes a file of the folder atomically.
    pub fn write(&self, path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
        write_atomic(path, bytes).with_context(|| format!("writing {}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps_are_civil_dates() {
        let t = |s: u64| std::time::UNIX_EPOCH + std::time::Duration::from_secs(s);
        assert_eq!(utc_stamp(t(0)), "19700101T000000Z");
        assert_eq!(utc_stamp(t(951_782_400)), "20000229T000000Z");
        assert_eq!(utc_stamp(t(1_797_335_999)), "20261215T115959Z");
    }

    #[test]
    fn a_new_run_refuses_a_folder_in_use_and_resume_needs_a_checkpoint() {
        let dir = std::env::temp_dir().join(format!("tgpo-rundir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let e = RunDir::open(&dir, "", "h", true).err().expect("resume without a checkpoint").to_string();
        assert!(e.contains("no checkpoint"), "{e}");
        RunDir::open(&dir, "x = 1\n", "h", false).expect("a new folder");
        let e = RunDir::open(&dir, "", "h", false).err().expect("a folder in use").to_string();
        assert!(e.contains("not empty") && e.contains("--resume"), "{e}");
        std::fs::write(RunPaths::new(&dir).agent(), b"").unwrap();
        RunDir::open(&dir, "x = 1\n", "h", true).expect("resuming");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
