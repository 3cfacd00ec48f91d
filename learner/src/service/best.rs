//! The run's best policy so far, kept as `checkpoints/best_policy.safetensors` with `best.json`.
//! Off-policy learning can lose a good policy again (docs/METHOD.md §7); this keeps it.
//!
//! Two judges ([training] `validate_every_s`):
//! - **validation** (default): the evaluator actor's reports (`ReportValidation`): the newest
//!   policy's mean-action test jumps every few seconds; each goes to `validation.csv`, and the
//!   best is kept: under `judge = "bar_first"` (default) one that passes `[training.bar]` beats
//!   one that does not, then the higher mean score wins; under `"score"` the score alone.
//! - **training window** (`validate_every_s = 0`): the last [`RECENT`] training episodes (all
//!   from trained policies) score higher than any window before.
//!
//! Scores are `Config::jump_score`: 0 unless the jump landed, 1 on the target.

use std::sync::atomic::Ordering;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tgpo_proto::config::{Config, Judge};
use tgpo_proto::pb;

use super::state::{Shared, RECENT};
use crate::run_dir::RunDir;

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
    /// Whether the validation passed the bar (ranked first under `judge = "bar_first"`).
    #[serde(default)]
    pub passes_bar: bool,
}

impl BestRecord {
    /// The judge's order: (passes the bar, score) under `bar_first`, else the score.
    fn rank(&self, judge: Judge) -> (bool, f64) {
        (judge == Judge::BarFirst && self.passes_bar, self.score)
    }
}

pub struct Best {
    run: Arc<RunDir>,
    cfg: Config,
    pub record: Option<BestRecord>,
}

impl Best {
    /// The judge of a run; a resumed run's `best.json`, if any, is the score to beat.
    pub fn open(run: Arc<RunDir>, cfg: &Config) -> Self {
        let record =
            std::fs::read_to_string(run.paths.best_record()).ok().and_then(|t| serde_json::from_str(&t).ok());
        Self { run, cfg: cfg.clone(), record }
    }

    /// Training-window judge: keeps the newest weights when the last window beats the best;
    /// returns the new score.
    pub fn offer_window(&mut self, shared: &Shared) -> anyhow::Result<Option<f64>> {
        let (score, full) = {
            let recent = shared.recent.lock().unwrap_or_else(|e| e.into_inner());
            let full = recent.len() >= RECENT && recent.iter().all(|e| e.policy_version > 0);
            let sum: f64 = recent.iter().map(|e| self.cfg.jump_score(e.x_i, e.z_i, e.touched_down)).sum();
            (sum / recent.len().max(1) as f64, full)
        };
        if !full {
            return Ok(None);
        }
        let (version, blob) = {
            let p = shared.policy.borrow();
            (p.0, p.1.clone())
        };
        let record = self.record_now(shared, score, version, None);
        self.keep_if_best(record, &blob)
    }

    /// Validation judge: logs an evaluator's report and keeps its weights if they score best.
    /// The caller has checked that the weights are what this learner published.
    pub fn on_validation(&mut self, shared: &Shared, v: &pb::ValidationReport) -> anyhow::Result<bool> {
        self.run.log_validation(format!(
            "{:.1},{},{},{},{},{},{},{}",
            shared.started.elapsed().as_secs_f64(),
            shared.episodes.load(Ordering::Relaxed),
            shared.updates.load(Ordering::Relaxed),
            v.policy_version,
            v.mean_displacement_m,
            v.mean_height_m,
            v.success_rate,
            v.score
        ));
        let figures = Validation {
            jumps: v.jumps as usize,
            mean_displacement_m: v.mean_displacement_m,
            mean_height_m: v.mean_height_m,
            success_rate: v.success_rate,
        };
        let record = self.record_now(shared, v.score, v.policy_version, Some(figures));
        Ok(self.keep_if_best(record, &v.policy_blob)?.is_some())
    }

    fn record_now(
        &self,
        shared: &Shared,
        score: f64,
        version: u64,
        validation: Option<Validation>,
    ) -> BestRecord {
        let bar = &self.cfg.training.bar;
        let passes_bar = validation.is_some_and(|v| {
            bar.passes(v.mean_displacement_m as f64, v.mean_height_m as f64, v.success_rate as f64)
        });
        BestRecord {
            score,
            policy_version: version,
            episodes: shared.episodes.load(Ordering::Relaxed),
            seconds: shared.started.elapsed().as_secs_f64(),
            validation,
            passes_bar,
        }
    }

    /// Keeps `blob` as the best policy when `record` outranks the best so far; returns its score.
    fn keep_if_best(&mut self, record: BestRecord, blob: &[u8]) -> anyhow::Result<Option<f64>> {
        let judge = self.cfg.training.judge;
        if !record.score.is_finite()
            || record.score <= 0.0
            || self.record.is_some_and(|r| record.rank(judge) <= r.rank(judge))
        {
            return Ok(None);
        }
        let score = record.score;
        let paths = &self.run.paths;
        self.run.write(&paths.best_policy(), blob)?;
        self.run.write(&paths.best_record(), serde_json::to_string_pretty(&record)?.as_bytes())?;
        self.record = Some(record);
        Ok(Some(score))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(score: f64, passes_bar: bool) -> BestRecord {
        BestRecord { score, passes_bar, ..BestRecord::default() }
    }

    #[test]
    fn bar_first_ranks_a_passing_validation_above_a_higher_score() {
        let (passing, closer) = (record(0.6, true), record(0.8, false));
        assert!(passing.rank(Judge::BarFirst) > closer.rank(Judge::BarFirst));
        assert!(passing.rank(Judge::Score) < closer.rank(Judge::Score));
        // Among validations that pass, the score decides.
        assert!(record(0.7, true).rank(Judge::BarFirst) > passing.rank(Judge::BarFirst));
    }

    #[test]
    fn a_best_record_without_the_field_reads_as_under_the_bar() {
        let r: BestRecord =
            serde_json::from_str(r#"{"score":0.5,"policy_version":3,"episodes":10,"seconds":1.0}"#).unwrap();
        assert!(!r.passes_bar);
    }
}
