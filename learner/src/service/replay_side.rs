//! The replay side of the learner: the embedded tables (served on the learner's address and
//! over shared memory) or a standalone replay server, and the [`Source`] its batches come from.

use std::sync::Arc;

use rand::SeedableRng;
use tgpo_proto::config::Config;
use tgpo_replay::shm::ShmIngest;
use tgpo_replay::{Replay, ReplayConfig};

use super::source::{ReplayAway, Source};
use super::state::StoredFn;
use crate::service::run_dir::SetPaths;
use std::collections::HashMap;

/// The replay the learner trains from: tables in this process (served on the learner's address
/// and over shared memory) or a standalone server; its batches come from a [`Source`].
pub(crate) struct ReplaySide {
    /// The embedded tables.
    pub(crate) tables: Option<Arc<Replay>>,
    pub(crate) ingest: Option<ShmIngest>,
    /// Where actors send transitions (gRPC), and the shared-memory service ("" for none).
    pub(crate) grpc_url: String,
    pub(crate) shm_service: String,
    /// A standalone replay's availability.
    pub(crate) away: Option<Arc<ReplayAway>>,
    /// Transitions stored per actor (episodes are counted against them).
    pub(crate) stored: StoredFn,
}

/// A standalone replay's per-actor counts, read from its status every second.
fn stored_remotely(
    client: tgpo_proto::pb::replay_client::ReplayClient<tgpo_proto::net::AuthChannel>,
    rt: &tokio::runtime::Runtime,
) -> StoredFn {
    let seen: Arc<std::sync::RwLock<HashMap<u32, u64>>> = Arc::default();
    let into = seen.clone();
    rt.spawn(async move {
        let mut tick = tokio::time::interval(std::time::Duration::from_secs(1));
        loop {
            tick.tick().await;
            let mut c = client.clone();
            if let Ok(r) = tgpo_proto::net::call(c.status(tgpo_proto::pb::StatusRequest {})).await {
                let m = r.actors.iter().map(|a| (a.actor_id, a.transitions)).collect();
                *tgpo_proto::sync::write(&into) = m;
            }
        }
    });
    Arc::new(move |id| tgpo_proto::sync::read(&seen).get(&id).copied().unwrap_or(0))
}

impl ReplaySide {
    pub(crate) fn start(
        cfg: &Config,
        resume: Option<&SetPaths>,
        rt: &tokio::runtime::Runtime,
        learner_url: &str,
        sec: &tgpo_proto::net::ServerSecurity,
        run_id: &str,
    ) -> anyhow::Result<(Self, Source)> {
        let t = &cfg.training;
        if !t.replay_url.is_empty() {
            let away = Arc::new(ReplayAway::default());
            // Connected on first use: a replay that is not up yet (or restarting) is waited
            // for by the training loop, not an error at start.
            // The learner calls its replay with its cluster token, `security.tls_ca` to trust
            // and its own certificate to present (for a replay that asks for one).
            let creds = tgpo_proto::net::ClientCreds::of_server(&cfg.security, &sec.guard)
                .map_err(|e| anyhow::anyhow!("[security] for replay_url: {e}"))?;
            let channel = {
                let _guard = rt.enter();
                let ep = tgpo_proto::net::endpoint(&t.replay_url, &creds)
                    .map_err(|e| anyhow::anyhow!("[training] replay_url: {}", e.message()))?;
                tgpo_proto::net::connect_lazy(ep, &creds)
            };
            let client = tgpo_proto::pb::replay_client::ReplayClient::new(channel)
                .max_decoding_message_size(cfg.replay.max_message_bytes);
            // Actors are told the standalone replay's gRPC address, and its shared-memory
            // service (`replay.shm_service` of the same config) for those on the replay's host
            // or in its IPC namespace (`actor --transport shm`).
            let side = Self {
                tables: None,
                ingest: None,
                grpc_url: t.replay_url.clone(),
                shm_service: cfg.replay.shm_service.clone(),
                away: Some(away.clone()),
                stored: stored_remotely(client.clone(), rt),
            };
            return Ok((side, Source::Remote { client, rt: rt.handle().clone(), away }));
        }
        // The embedded tables are saved with the learner's checkpoint sets, not on their own.
        let rcfg = ReplayConfig { checkpoint: None, ..cfg.replay.clone() };
        let replay = Arc::new(Replay::new(rcfg)?);
        if let Some(set) = resume.filter(|s| s.replay().exists()) {
            tgpo_replay::checkpoint::restore(&replay, &set.replay())?;
        }
        // The embedded tables' shared-memory service is the run's own (actors learn its name at
        // Hello), so that runs can share a host.
        let shm_service = format!("{}/{run_id}", cfg.replay.shm_service);
        let ingest = Some(ShmIngest::spawn(replay.clone(), &shm_service)?);
        let rng = rand_chacha::ChaCha8Rng::seed_from_u64(t.seed ^ 0x7265_706c);
        let source = Source::Embedded { replay: replay.clone(), rng, rows: Vec::new() };
        let stored: StoredFn = {
            let r = replay.clone();
            Arc::new(move |id| r.transitions_of(id))
        };
        let side = Self {
            tables: Some(replay),
            ingest,
            grpc_url: learner_url.to_string(),
            shm_service,
            away: None,
            stored,
        };
        Ok((side, source))
    }
}
