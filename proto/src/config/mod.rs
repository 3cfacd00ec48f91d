//! The one config schema every tgpo process reads: a TOML file with the tables `[sim]`,
//! `[actuator]`, `[task]`, `[reward]`, `[perturb]` (the environment), `[sac]`, `[icm]` (the learner),
//! `[replay]`, `[training]` (the service) and `[security]` (tokens, TLS, bounds). The learner hands the file to actors, so it is
//! part of the contract.
//!
//! Every field's doc gives unit, range, default and the paper's symbol; fields marked
//! **[reading]** fix a choice the paper leaves open or reads otherwise, and docs/METHOD.md
//! (the section named) says why, with the measurement. [`Config::default`] is the default
//! reading (`assets/configs/default.toml`), [`Config::paper`] the literal one (`paper.toml`).
//! Unknown tables and keys, wrong types and out-of-range values are errors naming the file,
//! the key and the reason ([`ConfigError`]).

mod env;
mod learner;
mod perturb;
mod replay;
mod reward;
mod security;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use env::*;
pub use learner::*;
pub use perturb::*;
pub use replay::*;
pub use reward::*;
pub use security::*;

/// A whole tgpo config file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub sim: SimConfig,
    pub actuator: ActuatorConfig,
    pub task: TaskConfig,
    pub reward: RewardConfig,
    pub perturb: PerturbConfig,
    pub sac: SacConfig,
    pub icm: IcmConfig,
    pub replay: ReplayConfig,
    pub training: TrainingConfig,
    pub security: SecurityConfig,
}

/// A config that cannot be used: the file, the key (when one is to blame) and why.
#[derive(Debug, Error)]
#[error("{}: {}{reason}", file.display(), key.as_deref().map(|k| format!("`{k}`: ")).unwrap_or_default())]
pub struct ConfigError {
    pub file: PathBuf,
    pub key: Option<String>,
    pub reason: String,
}

/// A value that fails its check: the dotted key and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Invalid {
    pub key: String,
    pub reason: String,
}

impl Invalid {
    pub fn new(key: &str, reason: impl Into<String>) -> Self {
        Self { key: key.into(), reason: reason.into() }
    }
}

/// The one range check: `value` finite and within `lo..=hi`, else an [`Invalid`] naming `key`
/// and the allowed range.
pub fn in_range(key: &str, value: impl Into<f64>, lo: f64, hi: f64) -> Result<(), Invalid> {
    let v = value.into();
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(Invalid::new(key, format!("{v} is out of range (allowed: {lo}..={hi})")))
    }
}

/// `0` (off) or within `lo..=hi`.
pub fn off_or_in_range(key: &str, value: f64, lo: f64, hi: f64) -> Result<(), Invalid> {
    if value == 0.0 {
        return Ok(());
    }
    in_range(key, value, lo, hi)
        .map_err(|_| Invalid::new(key, format!("{value} is out of range (allowed: 0 = off, or {lo}..={hi})")))
}

impl Config {
    /// The literal reading of the paper (docs/METHOD.md §6A: "the paper reading"), at the
    /// paper's network sizes and rates (§7).
    pub fn paper() -> Self {
        Self {
            sim: SimConfig::default(),
            actuator: ActuatorConfig::default(),
            task: TaskConfig::paper(),
            reward: RewardConfig::paper(),
            // One world, as the paper trains (docs/METHOD.md §9).
            perturb: PerturbConfig { train: false, ..PerturbConfig::default() },
            sac: SacConfig::paper(),
            icm: IcmConfig::paper(),
            replay: ReplayConfig::default(),
            training: TrainingConfig { validate_perturbed_jumps: 0, ..TrainingConfig::default() },
            security: SecurityConfig::default(),
        }
    }

    /// Reads and checks a TOML file. A file without a key (empty, or only comments) is the
    /// defaults, with a warning: it may be the wrong file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_path_buf(),
            key: None,
            reason: format!("cannot be read: {e}"),
        })?;
        if no_keys(&text) {
            tracing::warn!(
                "{}: no keys (empty or only comments): every value is the default",
                path.display()
            );
        }
        Self::from_toml(&text, path)
    }

    /// Parses and checks TOML text; `file` names the source in errors.
    pub fn from_toml(text: &str, file: &Path) -> Result<Self, ConfigError> {
        let cfg: Self = toml::from_str(text).map_err(|e| ConfigError {
            file: file.to_path_buf(),
            key: None,
            reason: e.to_string().trim_end().to_string(),
        })?;
        cfg.validate().map_err(|Invalid { key, reason }| ConfigError {
            file: file.to_path_buf(),
            key: Some(key),
            reason,
        })?;
        Ok(cfg)
    }

    /// The config as a TOML file that [`Config::from_toml`] reads back as the same config: the
    /// run's `config.toml` and what actors are handed, overrides included.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Checks every value (ranges, and combinations that cannot work).
    pub fn validate(&self) -> Result<(), Invalid> {
        env::validate(self)?;
        reward::validate(self)?;
        perturb::validate(self)?;
        learner::validate(&self.sac, &self.icm, &self.training)?;
        let truncating = [
            ("task.take_off_deadline", self.task.take_off_deadline),
            ("task.landing_deadline", self.task.landing_deadline),
        ];
        if let Some((key, _)) = truncating.iter().find(|(_, d)| *d == env::PhaseDeadline::Truncate) {
            if self.sac.n_step > 1 {
                return Err(Invalid::new(
                    "sac.n_step",
                    format!("n-step returns need terminal phase ends, and {key} is \"truncate\""),
                ));
            }
        }
        self.replay.validate()?;
        self.security.validate()
    }

    /// One test jump's score, the judge of the best policy (docs/METHOD.md §7): 0 unless it
    /// `landed` (and stood), else max(0, 1 − D(p) / D(0)) with D the distance of eq. (11)
    /// ([`RewardConfig::target_distance`]): 1 is a landed jump on the target, 0 no jump.
    pub fn jump_score(&self, x: f32, z: f32, landed: bool) -> f64 {
        self.jump_score_at(self.task.target(), x, z, landed)
    }

    /// [`Self::jump_score`] of a jump aimed at `p_d` (the episode's own target).
    pub fn jump_score_at(&self, p_d: [f32; 2], x: f32, z: f32, landed: bool) -> f64 {
        if !landed {
            return 0.0;
        }
        let r = &self.reward;
        (1.0 - r.target_distance([x, z], p_d) / r.target_distance([0.0, 0.0], p_d)).max(0.0) as f64
    }

    /// The URDF path: as given if it exists, else relative to the workspace root.
    pub fn urdf_path(&self) -> PathBuf {
        resolve_asset(&self.sim.urdf)
    }
}

/// Whether TOML text sets nothing: only blank lines and comments.
fn no_keys(text: &str) -> bool {
    text.lines().map(str::trim).all(|l| l.is_empty() || l.starts_with('#'))
}

/// Resolves a relative asset path: the working directory first, then the workspace root (so
/// tests and binaries run from any crate directory find `assets/`).
pub fn resolve_asset(path: &Path) -> PathBuf {
    if path.is_absolute() || path.exists() {
        return path.to_path_buf();
    }
    let candidate = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path);
    if candidate.exists() {
        candidate
    } else {
        path.to_path_buf()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_of_comments_sets_no_keys() {
        assert!(no_keys("") && no_keys("\n  # all defaults\n\n"));
        assert!(!no_keys("# a comment\n[sac]\n") && !no_keys("a = 1 # x"));
    }

    #[test]
    fn the_jump_score_is_zero_without_landing_and_one_on_the_target() {
        let c = Config::default();
        assert_eq!(c.jump_score(0.4, 0.4, false), 0.0);
        assert!((c.jump_score(0.4, 0.4, true) - 1.0).abs() < 1e-6);
        assert_eq!(c.jump_score(0.0, 0.0, true), 0.0);
        // (0.2, 0.3) with ς_x = ς_z = 1.5: D = 1.5·0.2 + 1.5·0.1 = 0.45 of D(0) = 1.2.
        assert!((c.jump_score(0.2, 0.3, true) - 0.625).abs() < 1e-6);
        assert_eq!(c.jump_score(2.0, 0.4, true), 0.0);
        // As written, 0.05 m past scores as 0.05 m short; with `overshoot_weight` below 1, higher.
        assert!((c.jump_score(0.45, 0.45, true) - c.jump_score(0.35, 0.35, true)).abs() < 1e-6);
        let mut aim = Config::default();
        aim.reward.overshoot_weight = 0.5;
        assert!(aim.jump_score(0.45, 0.45, true) > aim.jump_score(0.35, 0.35, true));
        assert!((aim.jump_score(0.35, 0.35, true) - c.jump_score(0.35, 0.35, true)).abs() < 1e-6);
    }
}
