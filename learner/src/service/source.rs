//! Where the learner's batches come from: the replay tables in this process, or a standalone
//! replay server over gRPC.

use std::sync::Arc;
use std::time::Duration;

use candle_core::Device;
use tgpo_proto::pb::{self, replay_client::ReplayClient};
use tgpo_proto::shm::ShmTransition;
use tgpo_replay::{Replay, ReplayError};
use tonic::transport::Channel;

use crate::agent::Phase;
use crate::sac::Batch;

pub enum Source {
    Embedded { replay: Arc<Replay>, rng: rand_chacha::ChaCha8Rng, rows: Vec<ShmTransition> },
    Remote { client: ReplayClient<Channel>, rt: tokio::runtime::Handle },
}

impl Source {
    /// A batch of `n` of a phase, or `None` when the rate limiter holds sampling for `wait`.
    pub fn sample(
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
            Source::Remote { client, rt } => {
                let req = pb::SampleRequest {
                    phase: pb::Phase::from(phase) as i32,
                    batch_size: n as u32,
                    timeout_ms: wait.as_millis().max(1) as u32,
                };
                match rt.block_on(client.sample(req)) {
                    Ok(r) => {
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
                    Err(s) if s.code() == tonic::Code::DeadlineExceeded => Ok(None),
                    Err(s) => Err(anyhow::anyhow!("replay sample: {}", s.message())),
                }
            }
        }
    }
}
