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
        let slot: Slot = Arc::new(Mutex::new(None));
        let s = slot.clone();
        watch(link, have, cancel, move |v, blob| *tgpo_proto::sync::lock(&s) = Some((v, blob)));
        Self(slot)
    }
}

/// Follows the learner's WatchPolicy stream on the link's runtime from weights `have` =
/// (incarnation, version) on, handing each version to `deliver`; it reconnects until `cancel`
/// fires.
pub(crate) fn watch(
    link: &LearnerLink,
    have: (u32, u64),
    cancel: CancellationToken,
    deliver: impl FnMut(u64, Vec<u8>) + Send + 'static,
) {
    let (url, id, creds) = (link.url().to_string(), link.actor_id(), link.creds.clone());
    link.rt.spawn(async move {
        tokio::select! {
            _ = watch_policy(url, creds, id, have, deliver) => {}
            _ = cancel.cancelled() => {}
        }
    });
}

/// Where a training actor takes its weights from (`actor --weights`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WeightsFrom {
    /// The learner's shared memory on its host when transitions go over shared memory, else
    /// the learner's stream.
    Auto,
    /// A WatchPolicy stream of this actor's own from the learner.
    Stream,
    /// The host's shared-memory channel, published by the learner on its own host or by the
    /// host's relay (`actor --relay`) elsewhere: one stream per host, not per actor.
    Host,
}

/// The shared-memory weights channel of this host off the learner's: the learner's service
/// name and this host's id (letters and digits), published by the host's relay.
pub(crate) fn host_channel(link: &LearnerLink) -> String {
    let id: String =
        tgpo_proto::host::host_id().chars().filter(char::is_ascii_alphanumeric).take(64).collect();
    format!("{}/host/{id}", link.hello.weights_shm_service)
}

/// How long a `--weights host` actor waits for the host's channel to hand it the current
/// weights (history 1: at once when a publisher is there) before it takes a stream.
const HOST_CHANNEL_WAIT: Duration = Duration::from_secs(10);

/// The weights channel this actor should read: shared memory when `shm` and it opens (with
/// `wait_for_publisher`, once a publisher has handed it weights within [`HOST_CHANNEL_WAIT`]),
/// else the learner's stream from `have` on.
pub(crate) fn source(
    link: &LearnerLink,
    shm: bool,
    wait_for_publisher: bool,
    have: (u32, u64),
    cancel: CancellationToken,
) -> Box<dyn WeightSource> {
    if shm {
        let service =
            if link.same_host() { link.hello.weights_shm_service.clone() } else { host_channel(link) };
        match WeightsSubscriber::open(&service) {
            Ok(s) if !wait_for_publisher => return Box::new(ShmWeights(s)),
            Ok(s) => {
                if let Some(first) = first_on_channel(&s, link) {
                    return Box::new(Primed(Some(first), ShmWeights(s)));
                }
                warn!(
                    %service,
                    "no weights on this host's shared memory in {HOST_CHANNEL_WAIT:?} (is the host's `actor --relay` running?); using the learner's stream"
                );
            }
            Err(e) => warn!("weights over shared memory unavailable ({e}); using the learner's stream"),
        }
    }
    Box::new(GrpcWeights::start(link, have, cancel))
}

/// The first weights the host's channel gives within [`HOST_CHANNEL_WAIT`].
fn first_on_channel(s: &WeightsSubscriber, link: &LearnerLink) -> Option<(u64, Vec<u8>)> {
    let until = std::time::Instant::now() + HOST_CHANNEL_WAIT;
    while std::time::Instant::now() < until {
        match s.latest() {
            Ok(Some(w)) => return Some(w),
            Ok(None) => {}
            Err(e) => {
                warn!("weights over shared memory: {e}");
                return None;
            }
        }
        if link.wait(Duration::from_millis(50)) {
            return None;
        }
    }
    None
}

/// A source whose first weights were read already.
struct Primed(Option<(u64, Vec<u8>)>, ShmWeights);

impl WeightSource for Primed {
    fn latest(&mut self) -> Option<(u64, Vec<u8>)> {
        let newer = self.1.latest();
        newer.or_else(|| self.0.take())
    }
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
    mut deliver: impl FnMut(u64, Vec<u8>),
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
                    deliver(u.version, u.policy_blob.into());
                }
            }
        }
        tokio::time::sleep(wait).await;
        wait = (wait * 2).min(Duration::from_secs(5));
    }
}
