//! Where an actor's policy weights come from: a [`WeightSource`] (the iceoryx2 channel on the
//! learner's host, the learner's WatchPolicy stream elsewhere), read between episodes.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use tgpo_proto::pb;
use tgpo_proto::policy::PolicySet;
use tgpo_proto::weights::WeightsSubscriber;
use tokio_util::sync::CancellationToken;
use tracing::warn;

use crate::role::link::LearnerLink;

/// The newest weights published since the last call: (version, blob).
pub trait WeightSource {
    fn latest(&mut self) -> Option<(u64, Vec<u8>)>;
}

/// Weights over shared memory (the learner's host).
pub(crate) struct ShmWeights(WeightsSubscriber);

impl WeightSource for ShmWeights {
    fn latest(&mut self) -> Option<(u64, Vec<u8>)> {
        self.0.latest().unwrap_or_else(|e| {
            warn!("weights over shared memory: {e}");
            None
        })
    }
}

/// The newest weights a background stream has received: (version, blob).
type Slot = Arc<Mutex<Option<(u64, Vec<u8>)>>>;

/// The newest weights a background WatchPolicy stream has received.
pub(crate) struct GrpcWeights(Slot);

impl WeightSource for GrpcWeights {
    fn latest(&mut self) -> Option<(u64, Vec<u8>)> {
        tgpo_proto::sync::lock(&self.0).take()
    }
}

impl GrpcWeights {
    /// Starts the stream on the link's runtime, from weights `have` = (incarnation, version)
    /// on; it reconnects until `cancel` fires.
    pub(crate) fn start(link: &LearnerLink, have: (u32, u64), cancel: CancellationToken) -> Self {
        let slot = Arc::new(Mutex::new(None));
        let (url, id, s) = (link.url().to_string(), link.actor_id(), slot.clone());
        let creds = link.creds.clone();
        link.rt.spawn(async move {
            tokio::select! {
                _ = watch_policy(url, creds, id, have, s) => {}
                _ = cancel.cancelled() => {}
            }
        });
        Self(slot)
    }
}

/// The weights channel this actor should read: shared memory when `shm` and it opens, else
/// the learner's stream.
pub(crate) fn source(
    link: &LearnerLink,
    shm: bool,
    have: (u32, u64),
    cancel: CancellationToken,
) -> Box<dyn WeightSource> {
    if shm {
        match WeightsSubscriber::open(&link.hello.weights_shm_service) {
            Ok(s) => return Box::new(ShmWeights(s)),
            Err(e) => warn!("weights over shared memory unavailable ({e}); using the learner's stream"),
        }
    }
    Box::new(GrpcWeights::start(link, have, cancel))
}

/// The policies an actor acts with, switched to newer weights between episodes.
pub struct Policies {
    pub(crate) current: PolicySet,
    source: Box<dyn WeightSource>,
    /// The learner's run (HelloReply.run_id): weights of any other run are refused.
    run_id: String,
    /// Weights refused for another run's id (the first is logged).
    pub foreign: u64,
}

impl Policies {
    pub fn new(current: PolicySet, source: Box<dyn WeightSource>, run_id: &str) -> Self {
        Self { current, source, run_id: run_id.to_string(), foreign: 0 }
    }

    /// Takes the newest weights if they are this run's (on shared memory any process of the
    /// host may publish: docs/SECURITY.md), newer by (incarnation, version) — a resumed
    /// learner's are, whatever their version — and well-formed; anything else is refused
    /// (logged) and the current policies stay.
    pub fn refresh(&mut self) {
        if let Some((v, blob)) = self.source.latest() {
            match PolicySet::from_blob(&blob) {
                Ok(p) if p.run_id != self.run_id => {
                    self.foreign += 1;
                    if self.foreign.is_power_of_two() {
                        warn!(run_id = %p.run_id, version = v, refused = self.foreign, "refused weights of another run");
                    }
                }
                Ok(p) if p.stamp() > self.current.stamp() => {
                    if p.incarnation != self.current.incarnation {
                        tracing::info!(
                            incarnation = p.incarnation,
                            version = p.version,
                            "weights of a restarted learner"
                        );
                    }
                    self.current = p
                }
                Ok(_) => {}
                Err(e) => warn!("refused weights version {v}: {e}"),
            }
        }
    }

    pub fn version(&self) -> u64 {
        self.current.version
    }
}

async fn watch_policy(
    url: String,
    creds: tgpo_proto::net::ClientCreds,
    actor_id: u32,
    mut have: (u32, u64),
    slot: Slot,
) {
    let mut wait = Duration::from_millis(100);
    loop {
        if let Ok(ch) = tgpo_proto::net::connect(&url, &creds).await {
            let mut c = pb::learner_client::LearnerClient::new(ch).max_decoding_message_size(1 << 30);
            if let Ok(resp) = c
                .watch_policy(pb::WatchPolicyRequest {
                    actor_id,
                    have_version: have.1,
                    have_incarnation: have.0,
                })
                .await
            {
                let mut stream = resp.into_inner();
                wait = Duration::from_millis(100);
                while let Ok(Some(u)) = stream.message().await {
                    have = (u.incarnation, u.version);
                    *tgpo_proto::sync::lock(&slot) = Some((u.version, u.policy_blob.into()));
                }
            }
        }
        tokio::time::sleep(wait).await;
        wait = (wait * 2).min(Duration::from_secs(5));
    }
}
