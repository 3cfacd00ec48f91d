//! The files of a run folder, by name: the one place that knows them. The learner writes them
//! (`tgpo_learner::service::run_dir::RunDir`); `actor eval` finds a run's config next to its checkpoints.
//!
//! ```text
//! RUN/config.toml                 the config as run
//! RUN/episodes.csv                every finished episode (actors' reports)
//! RUN/losses.csv                  every 50th update's losses, α, Q, entropies
//! RUN/validation.csv              every validation of the evaluator actor
//! RUN/*.svg                       the training figures, redrawn from the logs
//! RUN/actor-N.log, evaluator.log  local actors' logs
//! RUN/run.json                    the learner's incarnation and the actor ids handed out
//! RUN/learner.lock                held (flock) by the learner using the folder; holds its pid
//! RUN/checkpoints/set-NNNNNN/     one checkpoint set, written as a unit:
//!     agent.safetensors           every network, target, optimizer moment, counter
//!     policy.safetensors          the policies alone (`actor eval --checkpoint`)
//!     replay.ckpt                 the embedded replay's tables
//!     state.json                  the run's counters
//!     manifest.json               written last: each file's size and CRC-32
//! RUN/checkpoints/latest          symbolic link to the newest complete set
//! RUN/checkpoints/best_policy.safetensors, best.json   the best policy so far and its record
//! RUN/checkpoints/best_jump.json  one test jump of the best policy (the dashboard's player)
//! ```

use std::path::{Path, PathBuf};

use crate::config::{Config, ConfigError};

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
    /// Local evaluator `i`'s log (`evaluator.log`, then `evaluator-1.log`, … with a quorum).
    pub fn evaluator_log_n(&self, i: usize) -> PathBuf {
        match i {
            0 => self.root.join("evaluator.log"),
            _ => self.root.join(format!("evaluator-{i}.log")),
        }
    }
    pub fn checkpoints(&self) -> PathBuf {
        self.root.join("checkpoints")
    }
    /// The run's identity key (32 random bytes, owner-only): actor credentials are made and
    /// checked with it when no admin token gives one (docs/SECURITY.md "Identity").
    pub fn identity_key(&self) -> PathBuf {
        self.root.join("identity.key")
    }
    pub fn run_record(&self) -> PathBuf {
        self.root.join("run.json")
    }
    /// The lock file a learner holds for its whole life; a folder holding only it is empty.
    pub fn lock(&self) -> PathBuf {
        self.root.join(LOCK_FILE)
    }
    /// The name of one thing the folder holds besides its lock file (None: nothing, or no
    /// folder).
    pub fn first_entry(&self) -> Option<String> {
        let entries = std::fs::read_dir(&self.root).into_iter().flatten().flatten();
        entries.map(|e| e.file_name().to_string_lossy().into_owned()).find(|n| n != LOCK_FILE)
    }
    /// Checkpoint set number `seq`.
    pub fn set(&self, seq: u64) -> SetPaths {
        SetPaths { dir: self.checkpoints().join(format!("{SET_PREFIX}{seq:06}")) }
    }
    /// The link to the newest complete set, and the set seen through it.
    pub fn latest_link(&self) -> PathBuf {
        self.checkpoints().join("latest")
    }
    pub fn latest(&self) -> SetPaths {
        SetPaths { dir: self.latest_link() }
    }
    /// The sets in `checkpoints/` (complete or not), newest first.
    pub fn sets(&self) -> Vec<(u64, SetPaths)> {
        let mut out: Vec<(u64, SetPaths)> = std::fs::read_dir(self.checkpoints())
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                let seq = name.strip_prefix(SET_PREFIX)?.parse().ok()?;
                Some((seq, SetPaths { dir: e.path() }))
            })
            .collect();
        out.sort_by_key(|s| std::cmp::Reverse(s.0));
        out
    }
    pub fn best_policy(&self) -> PathBuf {
        self.checkpoints().join("best_policy.safetensors")
    }
    pub fn best_record(&self) -> PathBuf {
        self.checkpoints().join("best.json")
    }
    /// The evaluator's test jump of the best policy, as the dashboard player's frames.
    pub fn best_jump(&self) -> PathBuf {
        self.checkpoints().join("best_jump.json")
    }
    /// A validated policy past the bar (`training.keep_passing`), by its version.
    pub fn passing_policy(&self, version: u64) -> PathBuf {
        self.checkpoints().join("passing").join(format!("v{version:08}.safetensors"))
    }

    /// The run a checkpoint file belongs to (`RUN/checkpoints/F` or `RUN/checkpoints/SET/F` →
    /// `RUN`), if it is in one.
    pub fn of_checkpoint(file: &Path) -> Option<Self> {
        let mut dir = file.parent()?;
        if dir.file_name()? != "checkpoints" {
            dir = dir.parent()?;
        }
        if dir.file_name()? != "checkpoints" {
            return None;
        }
        Some(Self::new(dir.parent()?))
    }

    /// The default folder of a new run: `runs/<config name>-s<seed>-<UTC time>`.
    pub fn default_for(config: &Path, seed: u64) -> PathBuf {
        let name = config.file_stem().map_or("run".into(), |s| s.to_string_lossy().into_owned());
        PathBuf::from("runs").join(format!("{name}-s{seed}-{}", utc_stamp(std::time::SystemTime::now())))
    }
}

const SET_PREFIX: &str = "set-";
const LOCK_FILE: &str = "learner.lock";

/// The files of one checkpoint set (`RUN/checkpoints/set-NNNNNN/`, or `latest/`).
#[derive(Debug, Clone, PartialEq)]
pub struct SetPaths {
    pub dir: PathBuf,
}

impl SetPaths {
    pub fn agent(&self) -> PathBuf {
        self.dir.join("agent.safetensors")
    }
    pub fn policy(&self) -> PathBuf {
        self.dir.join("policy.safetensors")
    }
    pub fn replay(&self) -> PathBuf {
        self.dir.join("replay.ckpt")
    }
    pub fn state(&self) -> PathBuf {
        self.dir.join("state.json")
    }
    /// Written last; a set without it is torn.
    pub fn manifest(&self) -> PathBuf {
        self.dir.join("manifest.json")
    }
    /// The folder's name (`set-000012`).
    pub fn name(&self) -> String {
        self.dir.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned())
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

/// The config that goes with a checkpoint: `config` when given, else the run's `config.toml`
/// (`RUN/checkpoints/…/policy.safetensors` → `RUN/config.toml`), else the defaults.
pub fn config_for(checkpoint: &Path, config: Option<&Path>) -> Result<Config, ConfigError> {
    if let Some(p) = config {
        return Config::load(p);
    }
    match RunPaths::of_checkpoint(checkpoint).map(|r| r.config()).filter(|p| p.exists()) {
        Some(p) => Config::load(&p),
        None => Ok(Config::default()),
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
    fn a_checkpoint_file_names_its_run() {
        let p = RunPaths::of_checkpoint(Path::new("runs/a/checkpoints/best_policy.safetensors")).unwrap();
        assert_eq!(p.config(), Path::new("runs/a/config.toml"));
        let p = RunPaths::of_checkpoint(Path::new("runs/b/checkpoints/latest/policy.safetensors")).unwrap();
        assert_eq!(p.config(), Path::new("runs/b/config.toml"));
        assert_eq!(p.set(12).name(), "set-000012");
        assert!(RunPaths::of_checkpoint(Path::new("assets/policies/default.safetensors")).is_none());
    }
}
