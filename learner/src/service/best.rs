//! The run's best policy so far, kept as `checkpoints/best_policy.safetensors` with `best.json`.
//! Off-policy learning can lose a good policy again (docs/METHOD.md §7); this keeps it.
//!
//! Two judges ([training] `validate_every_s`):
//! - **validation** (default): the evaluator actor's reports (`ReportValidation`): the newest
//!   policy's mean-action test jumps every few seconds; each goes to `validation.csv`, and the
//!   best is kept: under `judge = "bar_first"` one that passes `[training.bar]` beats one that
//!   does not, then the higher mean score wins; under `"target_first"` (default), past the
//!   bar, the one least short of the target (x_d, z_d) wins, then the score; under `"score"` the
//!   score alone. With `keep_passing` every validation past the bar is kept
//!   too (`checkpoints/passing/`), for judging afterwards.
//! - **training window** (`validate_every_s = 0`): the last `RECENT` training episodes (all
//!   from trained policies) score higher than any window before.
//!
//! Scores are `Config::jump_score`: 0 unless the jump landed, 1 on the target.

use std::sync::Arc;

use serde::{Deserialize, Serialize};
use tgpo_proto::config::{target_distance, Bar, BarReads, Config, Judge};
use tgpo_proto::pb;

use super::state::{Shared, RECENT};
use crate::service::run_dir::RunDir;

/// What a set of validation jumps measured (the `actor eval` figures of its jumps).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Figures {
    pub(crate) jumps: usize,
    pub(crate) mean_displacement_m: f32,
    pub(crate) mean_height_m: f32,
    pub(crate) success_rate: f32,
}

impl From<&pb::JumpFigures> for Figures {
    fn from(f: &pb::JumpFigures) -> Self {
        Self {
            jumps: f.jumps as usize,
            mean_displacement_m: f.mean_displacement_m,
            mean_height_m: f.mean_height_m,
            success_rate: f.success_rate,
        }
    }
}

/// What a validation measured: every jump together, and the nominal and the drawn-world jumps
/// apart (absent in a record from before they were reported apart).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Validation {
    #[serde(flatten)]
    pub(crate) all: Figures,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) nominal: Option<Figures>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) drawn: Option<Figures>,
}

impl Validation {
    pub(crate) fn of(v: &pb::ValidationReport) -> Self {
        let all = (&v.all()).into();
        Self { all, nominal: v.nominal.as_ref().map(Into::into), drawn: v.drawn.as_ref().map(Into::into) }
    }

    /// The figures the bar's distance and height read under `reads`, and whether the jumps it
    /// reads only for standing stand as often as the bar asks (docs/METHOD.md §7).
    fn read(&self, reads: BarReads, bar: &Bar) -> (Figures, bool) {
        match (reads, self.nominal) {
            (BarReads::Nominal, Some(n)) => {
                (n, self.drawn.is_none_or(|d| bar.stands_drawn(d.success_rate as f64)))
            }
            _ => (self.all, true),
        }
    }
}

#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct BestRecord {
    pub(crate) score: f64,
    pub policy_version: u64,
    pub(crate) episodes: u64,
    pub(crate) seconds: f64,
    /// The run's env steps when it was validated (0 in a record from before they were kept).
    #[serde(default)]
    pub(crate) env_steps: u64,
    /// Present when a validation chose it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) validation: Option<Validation>,
    /// Whether the validation passed the bar (ranked first under `judge = "bar_first"`).
    #[serde(default)]
    pub(crate) passes_bar: bool,
    /// How far a validation past the bar is short of the target, in eq. (11)'s weighted metres:
    /// σ_x·max(0, x_d − x̄) + σ_z·max(0, z_d − z̄), 0 when it reaches (x_d, z_d); the less,
    /// the higher under `judge = "target_first"`. None under the bar (or in a record from before).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) target_shortfall: Option<f64>,
    /// The evaluator whose report was kept, and how many agreed on its score (the quorum):
    /// who to audit (`actor eval` on the kept policy scores it again).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) evaluator: Option<u32>,
    #[serde(default)]
    pub(crate) agreed_by: u32,
}

impl BestRecord {
    /// A validation's record, held to the config's bar and target (eq. (11)'s x_d, z_d).
    pub(crate) fn of_validation(
        cfg: &Config,
        score: f64,
        policy_version: u64,
        episodes: u64,
        seconds: f64,
        v: Validation,
    ) -> Self {
        let bar = &cfg.training.bar;
        let (f, others_stand) = v.read(cfg.training.bar_reads, bar);
        let (x, z, s) = (f.mean_displacement_m as f64, f.mean_height_m as f64, f.success_rate as f64);
        let passes_bar = others_stand && bar.passes(x, z, s);
        let (t, r) = (&cfg.task, &cfg.reward);
        let p = [f.mean_displacement_m, f.mean_height_m];
        let shortfall = target_distance(p, [t.x_d, t.z_d], [r.sigma_x, r.sigma_z], 0.0) as f64;
        Self {
            score,
            policy_version,
            episodes,
            seconds,
            env_steps: 0,
            validation: Some(v),
            passes_bar,
            target_shortfall: passes_bar.then_some(shortfall),
            evaluator: None,
            agreed_by: 0,
        }
    }

    /// Whether this record replaces `best` as the kept policy under `judge`: a landed score that
    /// ranks strictly higher (the first of equals stays).
    pub(crate) fn outranks(&self, best: Option<&BestRecord>, judge: Judge) -> bool {
        self.score.is_finite() && self.score > 0.0 && best.is_none_or(|b| self.rank(judge) > b.rank(judge))
    }

    /// The judge's order: (passes the bar, the target's shortfall negated, score); each judge
    /// looks at the parts it names.
    fn rank(&self, judge: Judge) -> (bool, f64, f64) {
        match judge {
            Judge::Score => (false, 0.0, self.score),
            Judge::BarFirst => (self.passes_bar, 0.0, self.score),
            Judge::TargetFirst => {
                (self.passes_bar, -self.target_shortfall.unwrap_or(f64::INFINITY), self.score)
            }
        }
    }
}

/// The target an episode was aimed at.
fn target(e: &pb::EpisodeReport) -> [f32; 2] {
    [e.x_d, e.z_d]
}

pub(crate) struct Best {
    run: Arc<RunDir>,
    cfg: Config,
    pub(crate) record: Option<BestRecord>,
    quorum: Quorum,
}

/// Validations wait for `training.validation_quorum` evaluators to agree: each recent
/// version's claims, (evaluator, score).
#[derive(Debug, Default)]
struct Quorum {
    needed: usize,
    claims: std::collections::BTreeMap<u64, Vec<(u32, f64)>>,
}

impl Quorum {
    /// The score `needed` evaluators agree on for `version` with this claim (the lowest of
    /// theirs) and how many agree; None while fewer do. An evaluator's later claim replaces its
    /// earlier one.
    fn claim(&mut self, version: u64, evaluator: u32, score: f64) -> Option<(f64, u32)> {
        if self.needed <= 1 {
            return Some((score, 1));
        }
        let claims = self.claims.entry(version).or_default();
        claims.retain(|(id, _)| *id != evaluator);
        claims.push((evaluator, score));
        let agreeing: Vec<f64> =
            claims.iter().map(|(_, s)| *s).filter(|s| (s - score).abs() <= QUORUM_TOLERANCE).collect();
        while self.claims.len() > CLAIMED_VERSIONS {
            self.claims.pop_first();
        }
        let lowest = agreeing.iter().copied().fold(f64::INFINITY, f64::min);
        (agreeing.len() >= self.needed).then_some((lowest, agreeing.len() as u32))
    }
}

/// Two honest evaluators replay the same seeds with the mean action: their scores agree.
const QUORUM_TOLERANCE: f64 = 1e-3;
/// Versions whose claims are remembered while waiting for agreement.
const CLAIMED_VERSIONS: usize = 64;

impl Best {
    /// The judge of a run; a resumed run's `best.json`, if any, is the score to beat.
    pub(crate) fn open(run: Arc<RunDir>, cfg: &Config) -> Self {
        let record =
            std::fs::read_to_string(run.paths.best_record()).ok().and_then(|t| serde_json::from_str(&t).ok());
        let quorum = Quorum { needed: cfg.training.validation_quorum, ..Default::default() };
        Self { run, cfg: cfg.clone(), record, quorum }
    }

    /// Training-window judge: keeps the newest weights when the last window beats the best;
    /// returns the new score. A failed write is counted in the status.
    pub(crate) fn offer_window(&mut self, shared: &Shared) -> anyhow::Result<Option<f64>> {
        let r = self.window(shared);
        counted(shared, r)
    }

    fn window(&mut self, shared: &Shared) -> anyhow::Result<Option<f64>> {
        let (score, full) = shared.episodes.with_recent(|recent| {
            let full = recent.len() >= RECENT && recent.iter().all(|e| e.policy_version > 0);
            let sum: f64 =
                recent.iter().map(|e| self.cfg.jump_score_at(target(e), e.x_i, e.z_i, e.touched_down)).sum();
            (sum / recent.len().max(1) as f64, full)
        });
        if !full {
            return Ok(None);
        }
        let (version, blob) = {
            let p = shared.policy.newest();
            (p.0, p.1.clone())
        };
        let record = self.record_now(shared, score, version, None);
        self.keep_if_best(record, &blob)
    }

    /// Validation judge: logs an evaluator's report and keeps its weights if they score best.
    /// The caller has checked that the weights are what this learner published. A failed
    /// write is counted in the status.
    pub(crate) fn on_validation(
        &mut self,
        shared: &Shared,
        v: &pb::ValidationReport,
    ) -> anyhow::Result<bool> {
        let r = self.validation(shared, v);
        counted(shared, r)
    }

    fn validation(&mut self, shared: &Shared, v: &pb::ValidationReport) -> anyhow::Result<bool> {
        let figures = Validation::of(v);
        self.run.log_validation(validation_row(shared, v.policy_version, v.score, &figures));
        let Some((score, agreed_by)) = self.quorum.claim(v.policy_version, v.actor_id, v.score) else {
            return Ok(false);
        };
        let mut record = self.record_now(shared, score, v.policy_version, Some(figures));
        (record.evaluator, record.agreed_by) = (Some(v.actor_id), agreed_by);
        if self.cfg.training.keep_passing && record.passes_bar {
            let path = self.run.paths.passing_policy(v.policy_version);
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            self.run.write(&path, &v.policy_blob)?;
        }
        let kept = self.keep_if_best(record, &v.policy_blob)?.is_some();
        if kept {
            // The dashboard's player shows the best policy's jump from here.
            let path = self.run.paths.best_jump();
            match v.jump_json.is_empty() {
                true => drop(std::fs::remove_file(path)),
                false => self.run.write(&path, &v.jump_json)?,
            }
        }
        Ok(kept)
    }

    fn record_now(
        &self,
        shared: &Shared,
        score: f64,
        version: u64,
        validation: Option<Validation>,
    ) -> BestRecord {
        let (episodes, seconds) = (shared.counters.episodes(), shared.run.started.elapsed().as_secs_f64());
        let mut r = match validation {
            Some(v) => BestRecord::of_validation(&self.cfg, score, version, episodes, seconds, v),
            None => BestRecord { score, policy_version: version, episodes, seconds, ..BestRecord::default() },
        };
        r.env_steps = shared.counters.env_steps();
        r
    }

    /// Keeps `blob` as the best policy when `record` outranks the best so far; returns its score.
    fn keep_if_best(&mut self, record: BestRecord, blob: &[u8]) -> anyhow::Result<Option<f64>> {
        if !record.outranks(self.record.as_ref(), self.cfg.training.judge) {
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

/// `r`, a failure counted in the status's best-policy write failures (logged once per
/// distinct error).
fn counted<T>(shared: &Shared, r: anyhow::Result<T>) -> anyhow::Result<T> {
    if let Err(e) = &r {
        shared.training.best_writes.failed("keeping the best policy", &format_args!("{e:#}"));
    }
    r
}

/// One `validation.csv` row ([`VALIDATION_HEADER`]); a kind of jumps the validation did not
/// make reads NaN.
fn validation_row(shared: &Shared, version: u64, score: f64, v: &Validation) -> String {
    let part = |f: Option<Figures>| {
        let f = f.map_or([f32::NAN; 3], |f| [f.mean_displacement_m, f.mean_height_m, f.success_rate]);
        format!("{},{},{}", f[0], f[1], f[2])
    };
    format!(
        "{:.1},{},{},{},{version},{},{},{},{score},{},{}",
        shared.run.started.elapsed().as_secs_f64(),
        shared.counters.episodes(),
        shared.counters.env_steps(),
        shared.counters.updates(),
        v.all.mean_displacement_m,
        v.all.mean_height_m,
        v.all.success_rate,
        part(v.nominal),
        part(v.drawn),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(score: f64, passes_bar: bool) -> BestRecord {
        BestRecord { score, passes_bar, ..BestRecord::default() }
    }

    fn validated(x: f32, z: f32, success: f32, score: f64) -> BestRecord {
        let all = figures(x, z, success);
        BestRecord::of_validation(
            &Config::default(),
            score,
            1,
            1,
            1.0,
            Validation { all, ..Default::default() },
        )
    }

    fn figures(x: f32, z: f32, success: f32) -> Figures {
        Figures { jumps: 10, mean_displacement_m: x, mean_height_m: z, success_rate: success }
    }

    #[test]
    fn the_bar_reads_the_nominal_jumps_and_standing_in_the_drawn_worlds() {
        let (nominal, drawn) = (figures(0.42, 0.40, 1.0), figures(0.20, 0.25, 0.9));
        let all = figures(0.31, 0.325, 0.95);
        let v = Validation { all, nominal: Some(nominal), drawn: Some(drawn) };
        let mut cfg = Config::default();
        let record = |cfg: &Config, v| BestRecord::of_validation(cfg, 0.5, 1, 1, 1.0, v);
        // The mean over both kinds is under the bar's height; the nominal jumps pass it, and
        // the drawn ones stand in 9 of 10 (training.bar.drawn_success = 0.9).
        let r = record(&cfg, v);
        assert!(r.passes_bar);
        assert_eq!(r.target_shortfall, Some(0.0), "the nominal jumps reach the target");
        // A landing that does not hold in the drawn worlds fails the bar however high.
        let falls = Validation { drawn: Some(figures(0.4, 0.4, 0.8)), ..v };
        assert!(!record(&cfg, falls).passes_bar);
        // The drawn worlds' own share: asked to stand in all of them, 9 of 10 is one too few.
        cfg.training.bar.drawn_success = 1.0;
        assert!(!record(&cfg, v).passes_bar);
        cfg.training.bar.drawn_success = 0.9;
        // Without drawn jumps, the nominal ones alone; a record without the split, all of them.
        assert!(record(&cfg, Validation { drawn: None, ..v }).passes_bar);
        assert!(!record(&cfg, Validation { all, nominal: None, drawn: None }).passes_bar);
        cfg.training.bar_reads = BarReads::All;
        assert!(!record(&cfg, v).passes_bar, "one mean over every jump");
    }

    #[test]
    fn a_best_record_keeps_the_figures_of_each_kind_and_reads_an_older_one() {
        let v = Validation {
            all: figures(0.3, 0.3, 0.9),
            nominal: Some(figures(0.4, 0.4, 1.0)),
            drawn: Some(figures(0.2, 0.2, 0.8)),
        };
        let r = BestRecord { validation: Some(v), ..BestRecord::default() };
        let text = serde_json::to_string(&r).unwrap();
        assert!(text.contains(r#""mean_height_m":0.3,"success_rate":0.9,"nominal""#), "{text}");
        let back: BestRecord = serde_json::from_str(&text).unwrap();
        assert_eq!(back.validation, Some(v));
        let old = r#"{"score":0.5,"policy_version":3,"episodes":10,"seconds":1.0,"validation":{"jumps":20,"mean_displacement_m":0.3,"mean_height_m":0.3,"success_rate":0.9}}"#;
        let back: BestRecord = serde_json::from_str(old).unwrap();
        assert_eq!(back.validation.map(|v| (v.all.jumps, v.nominal)), Some((20, None)));
    }

    #[test]
    fn target_first_ranks_a_validation_at_the_target_above_a_closer_one_short_of_it() {
        let at_target = validated(0.45, 0.41, 1.0, 0.8);
        let closer = validated(0.40, 0.39, 1.0, 0.95);
        assert_eq!(at_target.target_shortfall, Some(0.0));
        let sigma_z = Config::default().reward.sigma_z as f64;
        assert!((closer.target_shortfall.unwrap() - 0.01 * sigma_z).abs() < 1e-6);
        assert!(at_target.rank(Judge::TargetFirst) > closer.rank(Judge::TargetFirst));
        assert!(at_target.rank(Judge::BarFirst) < closer.rank(Judge::BarFirst));
        // Short of the target, the smaller weighted shortfall wins: 1 mm of x_i against 10 mm
        // of z_i (σ_x = σ_z = 1.5).
        let nearly = validated(0.399, 0.42, 1.0, 0.9);
        assert!(nearly.rank(Judge::TargetFirst) > closer.rank(Judge::TargetFirst));
        // The bar still comes first, and at the target the score decides.
        let under_bar = validated(0.40, 0.34, 1.0, 0.99);
        assert_eq!(under_bar.target_shortfall, None);
        assert!(closer.rank(Judge::TargetFirst) > under_bar.rank(Judge::TargetFirst));
        assert!(
            validated(0.41, 0.40, 1.0, 0.9).rank(Judge::TargetFirst) > at_target.rank(Judge::TargetFirst)
        );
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
    fn a_failed_write_of_the_best_policy_is_counted_in_the_status() {
        use crate::service::run_dir::{ActorIds, RunLock};
        use crate::service::state::{RunIdentity, SharedParts};
        let dir = std::env::temp_dir().join(format!("tgpo-best-fail-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let run = Arc::new(RunDir::open(RunLock::take(&dir).unwrap(), "", "h").unwrap());
        let ids = ActorIds::read(&run.paths, false, false).unwrap();
        let identity = RunIdentity {
            config_text: String::new(),
            host_id: String::new(),
            replay_grpc_url: String::new(),
            replay_shm_service: String::new(),
            weights_shm_service: String::new(),
            seed: 0,
            weights_every: 1,
            run_dir: String::new(),
            incarnation: 1,
            run_id: ids.run_id(),
            identity: tgpo_proto::identity::IdentityKey::from_bytes(&[1; 32]),
            ids,
            started: std::time::Instant::now(),
        };
        let parts = SharedParts {
            counters: Default::default(),
            blob: Vec::new(),
            limits: Default::default(),
            replay_away: None,
            auth: Default::default(),
            stored: Arc::new(|_| u64::MAX),
            log_writes: run.failures.clone(),
            listen: Default::default(),
            cancel: Default::default(),
        };
        let shared = Shared::new(identity, parts);
        let mut best = Best::open(run.clone(), &Config::default());
        // The checkpoints folder gone (a disk or a volume lost): the best policy cannot be kept.
        std::fs::remove_dir_all(run.paths.checkpoints()).unwrap();
        let v = pb::ValidationReport { policy_version: 3, score: 0.5, jumps: 10, ..Default::default() };
        assert!(best.on_validation(&shared, &v).is_err());
        assert!(best.on_validation(&shared, &v).is_err());
        let status = crate::service::grpc::status(&shared, None);
        assert_eq!(status.best_write_failures, 2);
        assert!(
            status.last_best_write_error.contains("best_policy.safetensors"),
            "{}",
            status.last_best_write_error
        );
        assert_eq!(status.log_write_failures, 0, "validation.csv was written");
        drop((best, run));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_best_record_without_the_field_reads_as_under_the_bar() {
        let r: BestRecord =
            serde_json::from_str(r#"{"score":0.5,"policy_version":3,"episodes":10,"seconds":1.0}"#).unwrap();
        assert!(!r.passes_bar);
    }

    #[test]
    fn with_a_quorum_one_evaluators_claim_keeps_nothing() {
        let mut q = Quorum { needed: 2, ..Default::default() };
        assert_eq!(q.claim(7, 1, 1.0), None, "one claim alone");
        assert_eq!(q.claim(7, 1, 1.0), None, "the same evaluator again");
        assert_eq!(q.claim(7, 2, 0.4), None, "a second evaluator that disagrees");
        assert_eq!(q.claim(7, 3, 0.4004), Some((0.4, 2)), "two agree: the lower of their scores");
        assert_eq!(Quorum { needed: 1, ..Default::default() }.claim(7, 1, 0.3), Some((0.3, 1)));
    }
}
