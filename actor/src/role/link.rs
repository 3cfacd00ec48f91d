//! The actor's connection to the learner: registration (Hello), reports and validations, with
//! reconnection and backoff. Every wait gives way to the process's cancellation.

use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use tgpo_proto::config::Config;
use tgpo_proto::host::{host_id, hostname};
use tgpo_proto::net::{AuthChannel, ClientCreds};
use tgpo_proto::pb::{self, learner_client::LearnerClient};
use tgpo_proto::policy::PolicySet;
use tokio::runtime::Runtime;
use tokio_util::sync::CancellationToken;
use tracing::warn;

/// What an actor is to the learner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Role {
    /// Steps environments with the current policies and streams their transitions.
    Train,
    /// Validates each new policy with mean-action test jumps and reports the scores.
    Evaluate,
    /// Follows the weights and publishes them on its host's shared memory (`--relay`).
    Relay,
}

pub(crate) struct LearnerLink {
    pub(crate) rt: Runtime,
    url: String,
    /// The token and TLS of every call to the learner and the replay.
    pub(crate) creds: ClientCreds,
    client: LearnerClient<AuthChannel>,
    pub(crate) hello: pb::HelloReply,
    /// The run's config, as the learner read it.
    pub(crate) cfg: Config,
    cancel: CancellationToken,
}

async fn connect(url: &str, creds: &ClientCreds) -> Result<LearnerClient<AuthChannel>, tonic::Status> {
    Ok(LearnerClient::new(tgpo_proto::net::connect(url, creds).await?).max_decoding_message_size(1 << 30))
}

impl LearnerLink {
    /// Registers with the learner at `url`, retrying until it answers (or the process is
    /// cancelled); a refusal (INVALID_ARGUMENT, e.g. another layout) is final.
    pub(crate) fn connect(
        url: &str,
        creds: ClientCreds,
        envs: usize,
        role: Role,
        cancel: CancellationToken,
    ) -> anyhow::Result<Self> {
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build()?;
        let req = pb::HelloRequest {
            layout: Some(tgpo_proto::layout()),
            hostname: hostname(),
            host_id: host_id(),
            pid: std::process::id(),
            envs: envs as u32,
            evaluator: role == Role::Evaluate,
            relay: role == Role::Relay,
        };
        let client = retry(&rt, &cancel, "connecting to the learner", || connect(url, &creds))?;
        let hello = retry(&rt, &cancel, "hello", || {
            let (mut c, req) = (client.clone(), req.clone());
            async move { tgpo_proto::net::call(c.hello(req)).await }
        })?;
        let cfg = Config::from_toml(&hello.config_toml, Path::new("<the learner's config>"))?;
        // Every later call is made as this actor (docs/SECURITY.md "Identity").
        let creds = creds.with_actor(&hello.actor_credential);
        let client = retry(&rt, &cancel, "connecting to the learner", || connect(url, &creds))?;
        Ok(Self { rt, url: url.to_string(), creds, client, hello, cfg, cancel })
    }

    pub(crate) fn actor_id(&self) -> u32 {
        self.hello.actor_id
    }

    pub(crate) fn url(&self) -> &str {
        &self.url
    }

    /// The policies the learner handed out at registration.
    pub(crate) fn first_policies(&self) -> anyhow::Result<PolicySet> {
        PolicySet::from_blob(&self.hello.policy_blob).context("the learner's weights")
    }

    /// Whether this actor runs on the learner's host (shared memory can work).
    pub(crate) fn same_host(&self) -> bool {
        self.hello.host_id == host_id()
    }

    /// One report (deadline `REPORT_TIMEOUT`); on failure the connection is made anew for the
    /// next call.
    pub(crate) fn report(&mut self, req: pb::ReportRequest) -> Result<pb::ReportReply, tonic::Status> {
        let deadline = tgpo_proto::net::REPORT_TIMEOUT;
        let r = self.rt.block_on(tgpo_proto::net::call_within(deadline, self.client.report(req)));
        if r.is_err() {
            self.reconnect();
        }
        r
    }

    /// One validation report; on failure the connection is made anew for the next call.
    pub(crate) fn report_validation(
        &mut self,
        req: pb::ValidationReport,
    ) -> Result<pb::ValidationReply, tonic::Status> {
        let r = self.rt.block_on(tgpo_proto::net::call(self.client.report_validation(req)));
        if r.is_err() {
            self.reconnect();
        }
        r
    }

    fn reconnect(&mut self) {
        if let Ok(c) = self.rt.block_on(connect(&self.url, &self.creds)) {
            self.client = c;
        }
    }

    /// Waits `d`, or less if the process is cancelled; true if it was.
    pub(crate) fn wait(&self, d: Duration) -> bool {
        let cancel = self.cancel.clone();
        self.rt.block_on(async move {
            tokio::select! {
                _ = tokio::time::sleep(d) => false,
                _ = cancel.cancelled() => true,
            }
        })
    }
}

/// Calls `f` until it succeeds, backing off 0.1 s → 5 s; an INVALID_ARGUMENT answer is final,
/// and so are refused credentials (UNAUTHENTICATED, PERMISSION_DENIED: retrying cannot help)
/// and the cancellation of the process.
fn retry<T, F, Fut>(rt: &Runtime, cancel: &CancellationToken, what: &str, mut f: F) -> anyhow::Result<T>
where
    F: FnMut() -> Fut,
    Fut: std::future::Future<Output = Result<T, tonic::Status>>,
{
    let mut wait = Duration::from_millis(100);
    loop {
        match rt.block_on(f()) {
            Ok(v) => return Ok(v),
            Err(s) if s.code() == tonic::Code::InvalidArgument => {
                anyhow::bail!("{what}: the learner refused: {}", s.message())
            }
            Err(s) if matches!(s.code(), tonic::Code::Unauthenticated | tonic::Code::PermissionDenied) => {
                anyhow::bail!(
                    "{what}: the learner refused our credentials: {} (set TGPO_TOKEN or --token-file)",
                    s.message()
                )
            }
            Err(s) => {
                warn!("{what}: {} (retrying in {wait:?})", s.message());
                let cancelled = rt.block_on(async {
                    tokio::select! {
                        _ = tokio::time::sleep(wait) => false,
                        _ = cancel.cancelled() => true,
                    }
                });
                if cancelled {
                    anyhow::bail!("{what}: stopped by a signal before the learner answered");
                }
                wait = (wait * 2).min(Duration::from_secs(5));
            }
        }
    }
}
