//! Where the learner's batches come from: the replay tables in this process, or a standalone
//! replay server over gRPC.

use std::sync::Arc;
use std::time::Duration;

use candle_core::Device;
use tgpo_proto::pb::{self, replay_client::ReplayClient};
use tgpo_proto::shm::ShmTransition;
use tgpo_replay::{Replay, ReplayError};

use crate::algo::agent::Phase;
use crate::algo::sac::Batch;

pub(crate) enum Source {
    Embedded {
        replay: Arc<Replay>,
        rng: rand_chacha::ChaCha8Rng,
        rows: Vec<ShmTransition>,
    },
    Remote {
        client: ReplayClient<tgpo_proto::net::AuthChannel>,
        rt: tokio::runtime::Handle,
        away: Arc<ReplayAway>,
    },
}

/// Whether a standalone replay answers: set while it is away (restarting, unreachable), so that
/// status and metrics can say so; the training loop waits for it instead of ending the run.
#[derive(Debug, Default)]
pub(crate) struct ReplayAway {
    away: std::sync::atomic::AtomicBool,
    /// Times it went away.
    pub(crate) outages: std::sync::atomic::AtomicU64,
}

impl ReplayAway {
    pub(crate) fn is_away(&self) -> bool {
        self.away.load(std::sync::atomic::Ordering::Relaxed)
    }

    fn set(&self, away: bool, why: &str) {
        use std::sync::atomic::Ordering::Relaxed;
        let was = self.away.swap(away, Relaxed);
        if away && !was {
            self.outages.fetch_add(1, Relaxed);
            tracing::warn!("replay unavailable ({why}); training waits for it");
        } else if !away && was {
            tracing::info!("replay back; training goes on");
        }
    }
}

/// Sample errors that mean "the replay is not there right now" (restarting, unreachable), as
/// opposed to a refusal of the request itself. A connection the replay drops mid-call (its
/// shutdown resets the streams still open) comes back as Internal with tonic's "h2 protocol
/// error" text; an Internal of the replay's own is a refusal and ends the run.
fn replay_is_away(s: &tonic::Status) -> bool {
    use tonic::Code::*;
    match s.code() {
        Unavailable | Unknown | Cancelled | Aborted => true,
        Internal => s.message().starts_with("h2 protocol error"),
        _ => false,
    }
}

/// How long the training loop waits before it asks an unavailable replay again.
const REPLAY_RETRY: Duration = Duration::from_millis(200);

impl Source {
    /// A batch of `n` of a phase, or `None` when the rate limiter holds sampling for `wait`.
    pub(crate) fn sample(
        &mut self,
        phase: Phase,
        n: usize,
        wait: Duration,
        dev: &Device,
    ) -> anyhow::Result<Option<Batch>> {
        match self {
            Source::Embedded { replay, rng, rows } => {
                let table = replay.table(pb::Phase::from(phase)).expect("both phases have tables");
                match table.sample(n, Some(wait), rng, rows) {
                    Ok(()) => {}
                    Err(ReplayError::SampleTimeout { .. }) => return Ok(None),
                    Err(e) => return Err(e.into()),
                }
                let col = |f: &dyn Fn(&ShmTransition) -> &[f32]| {
                    rows.iter().flat_map(|r| f(r).to_vec()).collect::<Vec<f32>>()
                };
                let reward: Vec<f32> = rows.iter().map(|r| r.reward).collect();
                let terminal: Vec<bool> = rows.iter().map(|r| r.terminal != 0).collect();
                Ok(Some(Batch::from_slices(
                    &col(&|r| &r.obs),
                    &col(&|r| &r.action),
                    &reward,
                    &col(&|r| &r.next_obs),
                    &terminal,
                    dev,
                )?))
            }
            Source::Remote { client, rt, away } => {
                let req = pb::SampleRequest {
                    phase: pb::Phase::from(phase) as i32,
                    batch_size: n as u32,
                    timeout_ms: wait.as_millis().max(1) as u32,
                };
                // A replay that neither answers nor drops the connection is away too.
                let deadline = wait + tgpo_proto::net::CALL_TIMEOUT;
                let answer = rt
                    .block_on(async { tokio::time::timeout(deadline, client.sample(req)).await })
                    .unwrap_or_else(|_| {
                        Err(tonic::Status::unavailable(format!("no answer to a sample within {deadline:?}")))
                    });
                match answer {
                    Ok(r) => {
                        away.set(false, "");
                        let r = r.into_inner();
                        Ok(Some(Batch::from_slices(
                            &r.obs,
                            &r.action,
                            &r.reward,
                            &r.next_obs,
                            &r.terminal,
                            dev,
                        )?))
                    }
                    Err(s) if s.code() == tonic::Code::DeadlineExceeded => {
                        away.set(false, "");
                        Ok(None)
                    }
                    Err(s) if replay_is_away(&s) => {
                        away.set(true, s.message());
                        // The channel reconnects on the next call; this wait bounds the retries.
                        std::thread::sleep(REPLAY_RETRY);
                        Ok(None)
                    }
                    Err(s) => Err(anyhow::anyhow!("replay sample: {}", s.message())),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::replay_is_away;
    use tonic::{Code, Status};

    #[test]
    fn a_dropped_connection_is_away_and_a_refusal_is_not() {
        assert!(replay_is_away(&Status::unavailable("tcp connect error")));
        assert!(replay_is_away(&Status::new(Code::Internal, "h2 protocol error: stream no longer needed")));
        assert!(!replay_is_away(&Status::internal("rate limiter: broken")));
        assert!(!replay_is_away(&Status::invalid_argument("phase: unknown value 7")));
        assert!(!replay_is_away(&Status::resource_exhausted("max_pending_samples")));
    }
}
