//! The training loop (docs/METHOD.md §7): batches of both phases as the rate limiter allows, one combined
//! update (both SACs and the ICM), weights to actors every `weights_every` updates, and
//! checkpoints on schedule.

use std::sync::Arc;
use std::time::{Duration, Instant};

use tgpo_proto::weights::WeightsPublisher;
use tracing::warn;

use super::source::Source;
use super::state::LastUpdate;
use super::state::Shared;
use crate::algo::agent::{Agent, Phase, UpdateMetrics};
use crate::algo::checkpoint;
use crate::algo::sac::Batch;
use crate::error::LearnerError;
use crate::service::run_dir::RunDir;

/// How long one sample call may wait for the rate limiter before the loop tries the other
/// phase (waiting on one table while the other needs samples to admit inserts could stall both).
const SAMPLE_WAIT: Duration = Duration::from_millis(5);

/// Skipped (non-finite) batches in a row after which the learner reports it cannot train.
const NONFINITE_RUN_LIMIT: u64 = 100;

pub(crate) struct Trainer {
    pub(crate) agent: Agent,
    pub(crate) source: Source,
    pub(crate) shared: Arc<Shared>,
    pub(crate) weights: Option<WeightsPublisher>,
    pub(crate) run_dir: Arc<RunDir>,
    pub(crate) max_updates: u64,
    pub(crate) checkpoint_every: Option<Duration>,
}

impl Trainer {
    /// Publishes the current policies (version = updates so far).
    pub(crate) fn publish(&mut self) -> anyhow::Result<()> {
        let version = self.agent.updates;
        let blob = checkpoint::policy_blob(
            &self.agent,
            version,
            self.shared.run.incarnation,
            &self.shared.run.run_id,
        )?;
        if let Some(w) = &self.weights {
            if let Err(e) = w.publish(version, &blob) {
                warn!("weights over shared memory: {e}");
            }
        }
        self.shared.policy.publish(version, blob);
        Ok(())
    }

    /// Trains until the run is cancelled (reaching `max_updates` cancels it).
    /// Checkpoints on schedule; the caller checkpoints at the end.
    /// `checkpoint` writes one set and names it.
    pub(crate) fn run(
        &mut self,
        checkpoint: &dyn Fn(&mut Agent) -> anyhow::Result<String>,
    ) -> anyhow::Result<()> {
        let mut last_ckpt = Instant::now();
        let mut nonfinite_run = 0u64;
        while !self.shared.stopping() {
            if self.max_updates > 0 && self.agent.updates >= self.max_updates {
                self.shared.cancel.cancel();
                break;
            }
            let Some((tf, fl)) = self.batches()? else { continue };
            let Some(m) = self.update(tf.as_ref(), fl.as_ref(), &mut nonfinite_run)? else { continue };
            let last = self.record(&m, tf.is_some(), fl.is_some());
            if self.agent.updates.is_multiple_of(self.shared.run.weights_every) {
                self.publish()?;
            }
            if self.agent.updates.is_multiple_of(50) {
                self.run_dir.log_update(
                    last.row(self.agent.updates, self.shared.run.started.elapsed().as_secs_f64()),
                );
            }
            if self.checkpoint_every.is_some_and(|e| last_ckpt.elapsed() >= e) {
                self.scheduled_checkpoint(checkpoint);
                last_ckpt = Instant::now();
            }
        }
        Ok(())
    }

    /// Whatever the limiter allows now; only when neither phase may be sampled, wait (on each
    /// in turn). Waiting on a held phase while the other had a batch ready halved the update
    /// rate: an episode's rows go in one table after the other, so the take-off table is often
    /// held while flight-landing rows queue. None: neither came.
    fn batches(&mut self) -> anyhow::Result<Option<(Option<Batch>, Option<Batch>)>> {
        let (batch, dev) = (self.agent.cfg.sac.batch_size, self.agent.dev.clone());
        let mut tf = self.source.sample(Phase::TakeOff, batch, Duration::ZERO, &dev)?;
        let mut fl = self.source.sample(Phase::FlightLanding, batch, Duration::ZERO, &dev)?;
        if tf.is_none() && fl.is_none() {
            tf = self.source.sample(Phase::TakeOff, batch, SAMPLE_WAIT, &dev)?;
            if tf.is_none() {
                fl = self.source.sample(Phase::FlightLanding, batch, SAMPLE_WAIT, &dev)?;
            }
        }
        Ok((tf.is_some() || fl.is_some()).then_some((tf, fl)))
    }

    /// One combined update. A batch whose loss or gradients are not finite is skipped and
    /// counted (None); the weights are untouched by it (crate::algo::adam). Many in a row:
    /// training cannot go on (health says so) until good batches come again.
    fn update(
        &mut self,
        tf: Option<&Batch>,
        fl: Option<&Batch>,
        nonfinite_run: &mut u64,
    ) -> anyhow::Result<Option<UpdateMetrics>> {
        match self.agent.update_phases(tf, fl) {
            Ok(m) => {
                if *nonfinite_run > 0 {
                    *nonfinite_run = 0;
                    self.shared.training.set_cannot_train(None);
                }
                Ok(Some(m))
            }
            Err(LearnerError::NonFinite(what)) => {
                let n = self.shared.counters.nonfinite_batch();
                *nonfinite_run += 1;
                if n.is_power_of_two() {
                    warn!(skipped = n, "a batch was skipped: {what} not finite");
                }
                if *nonfinite_run == NONFINITE_RUN_LIMIT {
                    self.shared.training.set_cannot_train(Some(format!(
                        "{NONFINITE_RUN_LIMIT} batches in a row had a non-finite loss or gradient"
                    )));
                }
                Ok(None)
            }
            Err(e) => Err(e.into()),
        }
    }

    /// The update's figures for status and `losses.csv`; a phase without a batch this time
    /// keeps its last figures (not zeros).
    fn record(&mut self, m: &UpdateMetrics, had_tf: bool, had_fl: bool) -> LastUpdate {
        self.shared.counters.set_updates(self.agent.updates);
        let mut last = self.shared.training.last_update();
        for (phase, had, sac) in
            [(Phase::TakeOff, had_tf, &m.take_off), (Phase::FlightLanding, had_fl, &m.flight_landing)]
        {
            let u = &mut last.phases[phase.index()];
            if had {
                (u.alpha, u.critic_loss, u.q, u.entropy, u.actor_loss) =
                    (sac.alpha, sac.critic_loss, sac.q_mean, sac.entropy, sac.actor_loss);
            }
            u.updates = self.agent.sac(phase).updates;
        }
        if had_tf {
            (last.curiosity_reward, last.icm_loss_o) = (m.icm.r_c, m.icm.loss_o);
        }
        self.shared.training.set_last_update(last);
        last
    }

    /// A failed checkpoint (disk full, folder gone) does not end the run: status and metrics
    /// show it, and the next interval tries again.
    fn scheduled_checkpoint(&mut self, checkpoint: &dyn Fn(&mut Agent) -> anyhow::Result<String>) {
        match checkpoint(&mut self.agent) {
            Ok(set) => self.shared.training.checkpoint_ok(set),
            Err(e) => {
                warn!("checkpoint failed (training goes on; retried in {:?}): {e:#}", self.checkpoint_every);
                self.shared.training.checkpoint_failed(&e);
            }
        }
    }
}
