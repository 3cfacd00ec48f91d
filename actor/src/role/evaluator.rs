//! `actor --learner-addr URL --evaluator`: the evaluation role (Acme's evaluator actor). It
//! follows the learner's weights like any actor and, every `training.validate_every_s`,
//! validates the newest version it has not validated yet: `training.validate_jumps`
//! mean-action test jumps from seeds `training.validate_seed…` (the routine of `actor eval`,
//! never its seeds), each scored by [`Config::jump_score_at`] its own target (drawn per seed from the ranges in a
//! target-conditioned run). It reports the figures and the
//! weights it judged (ReportValidation), with one more test jump's frames for the dashboard's
//! player; the learner keeps the best. When the learner ends the
//! run it validates the newest weights once more, then exits; on SIGINT/SIGTERM it exits.

use std::time::{Duration, Instant};

use tgpo_proto::config::Config;
use tgpo_proto::pb;
use tgpo_proto::policy::PolicySet;
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

use crate::role::link::{LearnerLink, Role};
use crate::role::weights::{self, WeightSource};
use crate::tools::eval::{self, EvalReport, World};

/// The figures of one validation and its mean jump score over all its jumps; the nominal
/// and the drawn-world jumps' figures apart too (docs/METHOD.md §7).
pub(crate) fn validation(cfg: &Config, v: &Validated) -> (f64, pb::ValidationReport) {
    let report = v.all();
    let score = report
        .jumps
        .iter()
        .map(|j| cfg.jump_score_at(j.target, j.displacement_m, j.height_m, j.success))
        .sum::<f64>()
        / report.jumps.len().max(1) as f64;
    let figures = |r: &EvalReport| pb::JumpFigures {
        jumps: r.jumps.len() as u32,
        mean_displacement_m: r.mean_displacement_m,
        mean_height_m: r.mean_height_m,
        success_rate: r.success_rate,
    };
    let v = pb::ValidationReport {
        policy_version: report.policy_version,
        jumps: report.jumps.len() as u32,
        mean_displacement_m: report.mean_displacement_m,
        mean_height_m: report.mean_height_m,
        success_rate: report.success_rate,
        score,
        nominal: Some(figures(&v.nominal)),
        drawn: v.drawn.as_ref().map(figures),
        ..Default::default()
    };
    (score, v)
}

/// One validation's jumps: the nominal ones and, apart, those in drawn worlds.
pub struct Validated {
    pub nominal: EvalReport,
    pub drawn: Option<EvalReport>,
}

impl Validated {
    /// Every jump, the nominal ones first.
    pub fn all(&self) -> EvalReport {
        let drawn = self.drawn.iter().flat_map(|d| d.jumps.iter().cloned());
        EvalReport::of(self.nominal.policy_version, self.nominal.jumps.iter().cloned().chain(drawn).collect())
    }
}

/// One validation's jumps: `validate_jumps` on the nominal model, then
/// `validate_perturbed_jumps` each in a world drawn from `[perturb]` (docs/METHOD.md §7, §9).
pub fn validate(policies: &PolicySet, cfg: &Config) -> anyhow::Result<Validated> {
    let t = &cfg.training;
    let (nominal, _) = eval::evaluate(policies, cfg, t.validate_jumps, t.validate_seed)?;
    if t.validate_perturbed_jumps == 0 {
        return Ok(Validated { nominal, drawn: None });
    }
    let seed = t.validate_seed + t.validate_jumps as u64;
    let (drawn, _) = eval::evaluate_perturbed(
        policies,
        cfg,
        t.validate_perturbed_jumps,
        seed,
        World::Drawn(t.validate_worlds),
    )?;
    Ok(Validated { nominal, drawn: Some(drawn) })
}

/// The seed of the jump sent for the dashboard's player (`actor eval`'s first).
pub(crate) const JUMP_SEED: u64 = 1_000_000;

struct Evaluator {
    link: LearnerLink,
    source: Box<dyn WeightSource>,
    /// The newest weights received: (version, blob).
    newest: Option<(u64, Vec<u8>)>,
    validated: u64,
}

impl Evaluator {
    /// Validates the newest weights unless they were validated already (or are the untrained
    /// version 0); reports the result.
    fn validate_newest(&mut self) -> anyhow::Result<()> {
        if let Some(w) = self.source.latest() {
            self.newest = Some(w);
        }
        let Some((version, blob)) = self.newest.as_ref().filter(|(v, _)| *v > 0 && *v != self.validated)
        else {
            return Ok(());
        };
        self.validated = *version;
        let policies = PolicySet::from_blob(blob)?;
        let validated = validate(&policies, &self.link.cfg)?;
        let (score, mut req) = validation(&self.link.cfg, &validated);
        req.actor_id = self.link.actor_id();
        req.policy_blob = blob.clone();
        let jump = crate::tools::render::jump_json(&policies, &self.link.cfg, JUMP_SEED)?;
        req.jump_json = serde_json::to_vec(&jump)?;
        match self.link.report_validation(req) {
            Ok(r) if r.kept => info!(
                version,
                score,
                height = validated.nominal.mean_height_m,
                displacement = validated.nominal.mean_displacement_m,
                success = validated.nominal.success_rate,
                drawn_success = validated.drawn.as_ref().map(|d| d.success_rate),
                "best policy so far (nominal jumps)"
            ),
            Ok(_) => {}
            Err(s) => warn!(version, "validation report: {}", s.message()),
        }
        Ok(())
    }

    /// [`Evaluator::validate_newest`], its failure logged (the next validation tries again).
    fn validate_logged(&mut self) {
        if let Err(err) = self.validate_newest() {
            warn!("validation: {err:#}");
        }
    }

    /// A heartbeat; the learner's reply (its episode count, whether it ends the run), `None`
    /// when it did not answer.
    fn heartbeat(&mut self) -> Option<pb::ReportReply> {
        let req = pb::ReportRequest {
            actor_id: self.link.actor_id(),
            acting_version: self.validated,
            transport: "eval".into(),
            hostname: tgpo_proto::host::hostname(),
            pid: std::process::id(),
            evaluator: true,
            ..Default::default()
        };
        match self.link.report(req) {
            Ok(r) => Some(r),
            Err(s) => {
                warn!("report: {}", s.message());
                None
            }
        }
    }
}

/// When the evaluator validates: every so many seconds of wall-clock, or each time the run
/// has trained so many more episodes (`training.validate_every_episodes`, docs/METHOD.md §7).
enum Cadence {
    Seconds(Duration),
    Episodes(u64),
}

pub fn run(
    learner_addr: &str,
    creds: tgpo_proto::net::ClientCreds,
    cancel: CancellationToken,
) -> anyhow::Result<()> {
    let link = LearnerLink::connect(learner_addr, creds, 0, Role::Evaluate, cancel.clone())?;
    let t = &link.cfg.training;
    anyhow::ensure!(t.validate_every_s > 0.0, "the run keeps its best policy by training window (training.validate_every_s = 0): no evaluator needed");
    let cadence = match t.validate_every_episodes {
        0 => Cadence::Seconds(Duration::from_secs_f64(t.validate_every_s)),
        n => Cadence::Episodes(n),
    };
    let first = link.first_policies()?;
    let source = weights::source(&link, link.same_host(), false, first.stamp(), cancel.clone());
    info!(
        actor_id = link.actor_id(),
        every_s = t.validate_every_s,
        every_episodes = t.validate_every_episodes,
        "evaluator running"
    );
    let mut e = Evaluator { link, source, newest: None, validated: 0 };
    let heartbeat = Duration::from_millis(500);
    let first_wait = match cadence {
        Cadence::Seconds(every) => every,
        Cadence::Episodes(_) => heartbeat,
    };
    let (mut next_validation, mut next_beat) = (Instant::now() + first_wait, Instant::now());
    let mut next_episodes = 0;
    loop {
        let now = Instant::now();
        if let (Cadence::Seconds(every), true) = (&cadence, now >= next_validation) {
            next_validation = now + *every;
            e.validate_logged();
        }
        if now >= next_beat {
            next_beat = now + heartbeat;
            let reply = e.heartbeat();
            if reply.as_ref().is_some_and(|r| r.stop) {
                // The weights as trained by now: one last validation.
                e.validate_logged();
                info!("the learner ends the run");
                return Ok(());
            }
            if let (Cadence::Episodes(n), Some(r)) = (&cadence, &reply) {
                if r.episodes >= next_episodes {
                    // The next multiple of n past the count: a slow validation skips, never queues.
                    next_episodes = (r.episodes / n + 1) * n;
                    if r.episodes > 0 {
                        e.validate_logged();
                    }
                }
            }
        }
        let wake = match cadence {
            Cadence::Seconds(_) => next_validation.min(next_beat),
            Cadence::Episodes(_) => next_beat,
        };
        if e.link.wait(wake.saturating_duration_since(Instant::now())) {
            info!("signal: stopping");
            return Ok(());
        }
    }
}
