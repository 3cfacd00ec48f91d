//! `actor --learner-addr URL --relay`: the weights relay of a host (docs/CLUSTERS.md, "Weights
//! at fleet scale"). It follows the learner's WatchPolicy stream, one stream for the host, and
//! publishes each version on the host's shared memory (the learner's weights service name with
//! the host's id), where the host's actors started with `--weights host` read it as actors on
//! the learner's own host read the learner's. The blob is the learner's, unchanged: the actors
//! check its run id and (incarnation, version) as they check the learner's. It sends no
//! transitions; it reports as role "relay" with the version it last published, and exits when
//! the learner ends the run or on SIGINT/SIGTERM.

use std::sync::mpsc;
use std::time::{Duration, Instant};

use tgpo_proto::pb;
use tgpo_proto::weights::WeightsPublisher;
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

use crate::role::link::{LearnerLink, Role};
use crate::role::weights;

pub fn run(
    learner_addr: &str,
    creds: tgpo_proto::net::ClientCreds,
    cancel: CancellationToken,
) -> anyhow::Result<()> {
    let mut link = LearnerLink::connect(learner_addr, creds, 0, Role::Relay, cancel.clone())?;
    anyhow::ensure!(
        !link.same_host(),
        "this is the learner's host: its actors read the learner's own shared-memory weights; a relay is for other hosts"
    );
    let first = link.first_policies()?;
    let service = weights::host_channel(&link);
    let publisher =
        WeightsPublisher::open(&service, link.hello.policy_blob.len()).map_err(anyhow::Error::msg)?;
    publisher.publish(first.version, &link.hello.policy_blob).map_err(anyhow::Error::msg)?;
    let (tx, rx) = mpsc::channel();
    weights::watch(&link, first.stamp(), cancel.clone(), move |v, blob| {
        let _ = tx.send((v, blob));
    });
    info!(actor_id = link.actor_id(), %service, version = first.version, "relay publishing the weights on this host");
    let heartbeat = Duration::from_millis(500);
    let (mut published, mut count, mut next_beat) = (first.version, 0u64, Instant::now());
    let tick = Duration::from_millis(100);
    loop {
        if let Err(e) = publisher.connect_new_subscribers() {
            warn!("shared memory: {e}");
        }
        match rx.recv_timeout(tick.min(next_beat.saturating_duration_since(Instant::now()))) {
            Ok((version, blob)) => match publisher.publish(version, &blob) {
                Ok(()) => (published, count) = (version, count + 1),
                Err(e) => warn!(version, "publishing on shared memory: {e}"),
            },
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                info!("stopping");
                return Ok(());
            }
        }
        if Instant::now() >= next_beat {
            next_beat = Instant::now() + heartbeat;
            if cancel.is_cancelled() {
                info!(published = count, "signal: stopping");
                return Ok(());
            }
            let req = pb::ReportRequest {
                actor_id: link.actor_id(),
                acting_version: published,
                transport: "relay".into(),
                hostname: tgpo_proto::host::hostname(),
                pid: std::process::id(),
                relay: true,
                ..Default::default()
            };
            match link.report(req) {
                Ok(r) if r.stop => {
                    info!(published = count, "the learner ends the run");
                    return Ok(());
                }
                Ok(_) => {}
                Err(s) => warn!("report: {}", s.message()),
            }
        }
    }
}
