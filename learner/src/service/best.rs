//! The run's best policy so far, judged by its training episodes: whenever the last
//! [`RECENT`] episodes (all from trained policies) score higher than any window before, the
//! newest weights are written to `checkpoints/best_policy.safetensors` with `best.json`.
//!
//! An episode's jump score is 0 unless it touched down, else `max(0, 1 − D(p_i) / D(0))` with
//! D the distance of eq. (11), ς_x |x − x_d| + ς_z |z − z_d|: 1 is a landed jump on the target,
//! 0 no jump. Off-policy learning can lose a good policy again (README: Results); this keeps
//! it. The evaluation seeds of `actor eval` are never used here.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tgpo_actor::config::EnvConfig;
use tgpo_proto::pb;

use super::state::{Shared, RECENT};

pub const BEST_POLICY_FILE: &str = "best_policy.safetensors";

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct BestRecord {
    pub score: f64,
    pub policy_version: u64,
    pub episodes: u64,
    pub seconds: f64,
}

pub struct Best {
    dir: PathBuf,
    target: [f32; 2],
    sigma: [f32; 2],
    pub record: Option<BestRecord>,
}

impl Best {
    /// Reads `best.json` of a resumed run, if any.
    pub fn open(checkpoints: &Path, env: &EnvConfig) -> Self {
        let record = std::fs::read_to_string(checkpoints.join("best.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
        Self {
            dir: checkpoints.to_path_buf(),
            target: [env.task.x_d, env.task.z_d],
            sigma: [env.reward.sigma_x, env.reward.sigma_z],
            record,
        }
    }

    pub fn jump_score(&self, e: &pb::EpisodeReport) -> f64 {
        if !e.touched_down {
            return 0.0;
        }
        let d = |x: f32, z: f32| {
            self.sigma[0] * (x - self.target[0]).abs() + self.sigma[1] * (z - self.target[1]).abs()
        };
        (1.0 - d(e.x_i, e.z_i) / d(0.0, 0.0)).max(0.0) as f64
    }

    /// Saves the newest weights when the last window beats the best; returns the new score.
    pub fn offer(&mut self, shared: &Shared) -> anyhow::Result<Option<f64>> {
        let (score, full) = {
            let recent = shared.recent.lock().unwrap_or_else(|e| e.into_inner());
            let full = recent.len() >= RECENT && recent.iter().all(|e| e.policy_version > 0);
            (recent.iter().map(|e| self.jump_score(e)).sum::<f64>() / recent.len().max(1) as f64, full)
        };
        if !full || self.record.is_some_and(|r| score <= r.score) || score <= 0.0 {
            return Ok(None);
        }
        let (version, blob) = {
            let p = shared.policy.borrow();
            (p.0, p.1.clone())
        };
        let record = BestRecord {
            score,
            policy_version: version,
            episodes: shared.episodes.load(std::sync::atomic::Ordering::Relaxed),
            seconds: shared.started.elapsed().as_secs_f64(),
        };
        let tmp = self.dir.join(format!("{BEST_POLICY_FILE}.tmp"));
        std::fs::write(&tmp, blob)?;
        std::fs::rename(&tmp, self.dir.join(BEST_POLICY_FILE))?;
        std::fs::write(self.dir.join("best.json"), serde_json::to_string_pretty(&record)?)?;
        self.record = Some(record);
        Ok(Some(score))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_jump_score_is_zero_without_landing_and_one_on_the_target() {
        let b = Best::open(Path::new("/nonexistent"), &EnvConfig::default());
        let e = |x: f32, z: f32, touched_down: bool| pb::EpisodeReport {
            x_i: x,
            z_i: z,
            touched_down,
            ..Default::default()
        };
        assert_eq!(b.jump_score(&e(0.4, 0.4, false)), 0.0);
        assert!((b.jump_score(&e(0.4, 0.4, true)) - 1.0).abs() < 1e-6);
        assert_eq!(b.jump_score(&e(0.0, 0.0, true)), 0.0);
        // (0.2, 0.3): D = 1.5·0.2 + 0.1 = 0.4 of D(0) = 1.0.
        assert!((b.jump_score(&e(0.2, 0.3, true)) - 0.6).abs() < 1e-6);
        assert_eq!(b.jump_score(&e(2.0, 0.4, true)), 0.0);
    }
}
