//! The run's best policy so far, kept as `checkpoints/best_policy.safetensors` with `best.json`.
//! Off-policy learning can lose a good policy again (README: Results); this keeps it.
//!
//! Two judges ([training] `validate_every_s`):
//! - **validation** (default): every few seconds the newest policy makes `validate_jumps`
//!   mean-action jumps from seeds `validate_seed…` (the `actor eval` function, never its
//!   seeds); each line goes to `validation.csv`, and the best mean score is kept.
//! - **training window** (`validate_every_s = 0`): the last [`RECENT`] training episodes (all
//!   from trained policies) score higher than any window before.
//!
//! A jump's score is 0 unless it landed (validation: landed and stood, `success`), else
//! `max(0, 1 − D(p_i) / D(0))` with D the distance of eq. (11), ς_x |x − x_d| + ς_z |z − z_d|:
//! 1 is a landed jump on the target, 0 no jump.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tgpo_actor::config::EnvConfig;
use tgpo_actor::policy::PolicySet;
use tgpo_proto::pb;
use tracing::{info, warn};

use super::state::{Shared, RECENT};
use crate::config::TrainingConfig;

pub const BEST_POLICY_FILE: &str = "best_policy.safetensors";
pub const VALIDATION_LOG: &str = "validation.csv";
const VALIDATION_HEADER: &str =
    "seconds,episodes,updates,policy_version,mean_displacement_m,mean_height_m,success_rate,score";

/// What a validation measured (the `actor eval` figures of its jumps).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    pub jumps: usize,
    pub mean_displacement_m: f32,
    pub mean_height_m: f32,
    pub success_rate: f32,
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct BestRecord {
    pub score: f64,
    pub policy_version: u64,
    pub episodes: u64,
    pub seconds: f64,
    /// Present when a validation chose it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<Validation>,
}

/// How the best policy is judged.
#[derive(Debug, Clone)]
pub enum Judge {
    TrainingWindow,
    Validation { every: Duration, jumps: usize, seed: u64, env: Box<EnvConfig> },
}

pub struct Best {
    dir: PathBuf,
    target: [f32; 2],
    sigma: [f32; 2],
    pub judge: Judge,
    pub record: Option<BestRecord>,
    /// The policy version validated last (the validation judge skips a version seen).
    last_validated: u64,
}

impl Best {
    /// Reads `best.json` of a resumed run, if any.
    pub fn open(checkpoints: &Path, env: &EnvConfig, training: &TrainingConfig) -> Self {
        let record = std::fs::read_to_string(checkpoints.join("best.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        let judge = if training.validate_every_s > 0.0 {
            Judge::Validation {
                every: Duration::from_secs_f64(training.validate_every_s),
                jumps: training.validate_jumps,
                seed: training.validate_seed,
                env: Box::new(env.clone()),
            }
        } else {
            Judge::TrainingWindow
        };
        Self {
            dir: checkpoints.to_path_buf(),
            target: [env.task.x_d, env.task.z_d],
            sigma: [env.reward.sigma_x, env.reward.sigma_z],
            judge,
            record,
            last_validated: 0,
        }
    }

    /// One jump's score: 0 unless `landed`, else max(0, 1 − D(p) / D(0)).
    pub fn jump_score(&self, x: f32, z: f32, landed: bool) -> f64 {
        if !landed {
            return 0.0;
        }
        let d = |x: f32, z: f32| {
            self.sigma[0] * (x - self.target[0]).abs() + self.sigma[1] * (z - self.target[1]).abs()
        };
        (1.0 - d(x, z) / d(0.0, 0.0)).max(0.0) as f64
    }

    fn episode_score(&self, e: &pb::EpisodeReport) -> f64 {
        self.jump_score(e.x_i, e.z_i, e.touched_down)
    }

    /// Training-window judge: saves the newest weights when the last window beats the best;
    /// returns the new score.
    pub fn offer(&mut self, shared: &Shared) -> anyhow::Result<Option<f64>> {
        let (score, full) = {
            let recent = shared.recent.lock().unwrap_or_else(|e| e.into_inner());
            let full = recent.len() >= RECENT && recent.iter().all(|e| e.policy_version > 0);
            (recent.iter().map(|e| self.episode_score(e)).sum::<f64>() / recent.len().max(1) as f64, full)
        };
        if !full {
            return Ok(None);
        }
        let (version, blob) = {
            let p = shared.policy.borrow();
            (p.0, p.1.clone())
        };
        self.keep_if_best(shared, score, version, &blob, None)
    }

    /// Validation judge: the newest policy's test jumps; `None` if it was validated already
    /// (or is the untrained version 0). Returns the figures, the score and whether it was kept.
    pub fn validate(&mut self, shared: &Shared) -> anyhow::Result<Option<(Validation, f64, bool)>> {
        let Judge::Validation { jumps, seed, env, .. } = &self.judge else {
            return Ok(None);
        };
        let (version, blob) = {
            let p = shared.policy.borrow();
            if p.0 == 0 || p.0 == self.last_validated {
                return Ok(None);
            }
            (p.0, p.1.clone())
        };
        self.last_validated = version;
        let policies = PolicySet::from_blob(&blob)?;
        let (report, _) = tgpo_actor::eval::evaluate(&policies, env, *jumps, *seed)?;
        let score = report
            .jumps
            .iter()
            .map(|j| self.jump_score(j.displacement_m, j.height_m, j.success))
            .sum::<f64>()
            / report.jumps.len().max(1) as f64;
        let v = Validation {
            jumps: report.jumps.len(),
            mean_displacement_m: report.mean_displacement_m,
            mean_height_m: report.mean_height_m,
            success_rate: report.success_rate,
        };
        self.log_validation(shared, version, &v, score)?;
        let kept = self.keep_if_best(shared, score, version, &blob, Some(v))?.is_some();
        Ok(Some((v, score, kept)))
    }

    fn log_validation(
        &self,
        shared: &Shared,
        version: u64,
        v: &Validation,
        score: f64,
    ) -> anyhow::Result<()> {
        let path = self.dir.parent().unwrap_or(&self.dir).join(VALIDATION_LOG);
        let mut f = super::run_dir::open_append(&path, VALIDATION_HEADER)?;
        writeln!(
            f,
            "{:.1},{},{},{version},{},{},{},{score}",
            shared.started.elapsed().as_secs_f64(),
            shared.episodes.load(Ordering::Relaxed),
            shared.updates.load(Ordering::Relaxed),
            v.mean_displacement_m,
            v.mean_height_m,
            v.success_rate
        )?;
        f.flush()?;
        Ok(())
    }

    fn keep_if_best(
        &mut self,
        shared: &Shared,
        score: f64,
        version: u64,
        blob: &[u8],
        validation: Option<Validation>,
    ) -> anyhow::Result<Option<f64>> {
        if self.record.is_some_and(|r| score <= r.score) || score <= 0.0 {
            return Ok(None);
        }
        let record = BestRecord {
            score,
            policy_version: version,
            episodes: shared.episodes.load(Ordering::Relaxed),
            seconds: shared.started.elapsed().as_secs_f64(),
            validation,
        };
        let tmp = self.dir.join(format!("{BEST_POLICY_FILE}.tmp"));
        std::fs::write(&tmp, blob)?;
        std::fs::rename(&tmp, self.dir.join(BEST_POLICY_FILE))?;
        std::fs::write(self.dir.join("best.json"), serde_json::to_string_pretty(&record)?)?;
        self.record = Some(record);
        Ok(Some(score))
    }
}

/// The validation judge's thread: validates the newest policy every `every`, and once more
/// when the run is told to stop (the weights published by then).
pub fn validate_loop(shared: &Shared, mut best: Best) {
    let Judge::Validation { every, .. } = best.judge else {
        return;
    };
    let mut next = Instant::now() + every;
    loop {
        let stopping = shared.stopping();
        if stopping || Instant::now() >= next {
            next = Instant::now() + every;
            match best.validate(shared) {
                Ok(Some((v, score, true))) => info!(
                    score,
                    height = v.mean_height_m,
                    displacement = v.mean_displacement_m,
                    success = v.success_rate,
                    "best policy so far (checkpoints/{BEST_POLICY_FILE})"
                ),
                Ok(_) => {}
                Err(e) => warn!("validation: {e:#}"),
            }
        }
        if stopping {
            return;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_jump_score_is_zero_without_landing_and_one_on_the_target() {
        let b = Best::open(Path::new("/nonexistent"), &EnvConfig::default(), &TrainingConfig::default());
        assert_eq!(b.jump_score(0.4, 0.4, false), 0.0);
        assert!((b.jump_score(0.4, 0.4, true) - 1.0).abs() < 1e-6);
        assert_eq!(b.jump_score(0.0, 0.0, true), 0.0);
        // (0.2, 0.3): D = 1.5·0.2 + 0.1 = 0.4 of D(0) = 1.0.
        assert!((b.jump_score(0.2, 0.3, true) - 0.6).abs() < 1e-6);
        assert_eq!(b.jump_score(2.0, 0.4, true), 0.0);
    }
}
