//! `replay publish`: a load generator that sends synthetic transitions to a replay server over
//! either transport, optionally with invalid ones mixed in. For smoke tests of a deployment and
//! for the cross-process tests.

use serde::Serialize;
use tgpo_proto::shm::ShmTransition;

use crate::bench::synthetic_rows;
use tgpo_proto::writer::GrpcWriter;
use tgpo_proto::writer::ShmWriter;

#[derive(Debug, Clone)]
pub struct PublishOptions {
    pub actor_id: u32,
    pub batches: usize,
    pub batch: usize,
    /// Every `bad_every`-th row is made invalid (0: none), cycling through a NaN observation, an
    /// unknown phase and an infinite reward (faults both transports can carry).
    pub bad_every: usize,
}

/// What was sent, and what the server answered it stored and refused.
#[derive(Debug, Default, Clone, Serialize)]
pub struct PublishReport {
    pub sent: u64,
    pub bad_sent: u64,
    pub accepted: u64,
    pub refused: u64,
}

/// Batch `b` of the run: rows keyed by (actor_id, episode_id = b, step = row index).
pub fn batch_rows(o: &PublishOptions, b: usize) -> (Vec<ShmTransition>, u64) {
    let mut rows = synthetic_rows(o.batch, o.actor_id);
    let mut bad = 0;
    for (i, r) in rows.iter_mut().enumerate() {
        let k = b * o.batch + i;
        r.episode_id = b as u64;
        r.step = i as u32;
        if o.bad_every > 0 && k % o.bad_every == o.bad_every - 1 {
            match (k / o.bad_every) % 3 {
                0 => r.obs[5] = f32::NAN,
                1 => r.phase = 7,
                _ => r.reward = f32::INFINITY,
            }
            bad += 1;
        }
    }
    (rows, bad)
}

pub fn publish_shm(service: &str, o: &PublishOptions) -> anyhow::Result<PublishReport> {
    let mut w = ShmWriter::connect(service, o.actor_id)?;
    let mut rep = PublishReport::default();
    for b in 0..o.batches {
        let (rows, bad) = batch_rows(o, b);
        w.send(&rows)?;
        rep.sent += rows.len() as u64;
        rep.bad_sent += bad;
    }
    let acked = w.flush()?;
    rep.accepted = acked.accepted;
    rep.refused = acked.refused;
    Ok(rep)
}

pub async fn publish_grpc(
    url: &str,
    creds: &tgpo_proto::net::ClientCreds,
    o: &PublishOptions,
) -> anyhow::Result<PublishReport> {
    let mut w = GrpcWriter::connect(url, creds, 64 << 20).await?;
    let mut rep = PublishReport::default();
    for b in 0..o.batches {
        let (rows, bad) = batch_rows(o, b);
        w.send(&rows).await?;
        let ack = w.ack().await?;
        anyhow::ensure!(ack.seq == b as u64, "ack {} for batch {b}", ack.seq);
        rep.sent += rows.len() as u64;
        rep.bad_sent += bad;
        rep.accepted += ack.accepted as u64;
        rep.refused += ack.refused as u64;
    }
    Ok(rep)
}
