//! The local actor processes (`--local-actors N`): training actors and, with the validation
//! judge, one evaluator, started as child processes of the learner, each logging to the run
//! folder, restarted with backoff when one dies and stopped with the run.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use tgpo_proto::config::Config;
use tgpo_proto::transport::Transport;
use tracing::{info, warn};

use super::RunOptions;
use crate::service::run_dir::RunPaths;

/// One local actor process: how to start it, the process, and its restarts.
pub(crate) struct LocalActor {
    args: Vec<String>,
    log: PathBuf,
    child: Child,
    restarts: u32,
    /// When a dead one may be started again (backoff 1 s, 2 s, … 60 s).
    restart_at: Option<Instant>,
}

/// The local actor processes: `n` training actors and, with the validation judge, one
/// evaluator, each logging to the run folder. One that dies is started again with backoff
/// (as RLlib restarts failed env runners); a restarted actor registers anew and gets the
/// current weights.
pub(crate) struct LocalActors {
    exe: PathBuf,
    url: String,
    /// Their credentials, in their environment: the cluster token, and the CA (and, for
    /// mutual TLS, the learner's own certificate) when the learner speaks TLS.
    env: Vec<(&'static str, std::ffi::OsString)>,
    /// The evaluator's besides: the evaluator token.
    evaluator_env: Vec<(&'static str, std::ffi::OsString)>,
    actors: Vec<LocalActor>,
}

impl LocalActors {
    fn start_one(&self, args: &[String], log: &Path) -> anyhow::Result<Child> {
        let stderr = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .with_context(|| log.display().to_string())?;
        let mut cmd = Command::new(&self.exe);
        // No secret of the learner's own environment reaches an actor (the admin token, most
        // of all); each gets only what its role needs, below.
        for k in tgpo_proto::auth::SECRET_ENVS {
            cmd.env_remove(k);
        }
        let evaluator = args.iter().any(|a| a == "--evaluator");
        cmd.args(["--learner-addr", &self.url, "--exit-with-parent"])
            .args(args)
            .envs(self.env.iter().map(|(k, v)| (k, v)))
            .envs(self.evaluator_env.iter().filter(|_| evaluator).map(|(k, v)| (k, v)))
            // Who the parent is, for `--exit-with-parent` (this learner may die before the
            // actor looks).
            .env(tgpo_proto::host::PARENT_PID_ENV, std::process::id().to_string())
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .with_context(|| {
                format!(
                    "starting local actor {} (build it: cargo build --release -p tgpo-actor)",
                    self.exe.display()
                )
            })
    }

    pub(crate) fn spawn(
        o: &RunOptions,
        url: &str,
        cfg: &Config,
        paths: &RunPaths,
        sec: &tgpo_proto::net::ServerSecurity,
    ) -> anyhow::Result<Self> {
        let mut env = Vec::new();
        if let Some(t) = sec.guard.cluster_token() {
            env.push((tgpo_proto::auth::TOKEN_ENV, t.expose().into()));
        }
        let s = &cfg.security;
        if sec.tls.is_some() && o.local_actors > 0 {
            let ca = s.tls_ca.clone().context(
                "local actors of a learner with TLS need security.tls_ca (the CA that signed security.tls_cert)",
            )?;
            env.push((tgpo_proto::tls::CA_ENV, ca.into()));
            if s.tls_client_ca.is_some() {
                env.push((tgpo_proto::tls::CERT_ENV, s.tls_cert.clone().unwrap_or_default().into()));
                env.push((tgpo_proto::tls::KEY_ENV, s.tls_key.clone().unwrap_or_default().into()));
            }
        }
        let evaluator_env =
            sec.guard.evaluator_token().map(|t| (tgpo_proto::auth::EVALUATOR_TOKEN_ENV, t.expose().into()));
        let mut me = Self {
            exe: std::env::current_exe()?.with_file_name("actor"),
            url: url.to_string(),
            env,
            evaluator_env: evaluator_env.into_iter().collect(),
            actors: Vec::new(),
        };
        // A standalone replay serves no shared memory: local actors reach it over gRPC.
        let transport = if !cfg.training.replay_url.is_empty() && o.actor_transport == Transport::Shm {
            info!("a standalone replay (training.replay_url): local actors send over gRPC");
            Transport::Grpc
        } else {
            o.actor_transport
        };
        let mut wanted: Vec<(Vec<String>, PathBuf)> = (0..o.local_actors)
            .map(|i| {
                let args = vec![
                    "--envs".to_string(),
                    cfg.training.envs_per_actor.to_string(),
                    "--transport".into(),
                    transport.to_string(),
                ];
                (args, paths.actor_log(i))
            })
            .collect();
        if o.local_actors > 0 && cfg.training.validate_every_s > 0.0 {
            // As many evaluators as must agree on a score (`training.validation_quorum`).
            for i in 0..cfg.training.validation_quorum {
                wanted.push((vec!["--evaluator".into()], paths.evaluator_log_n(i)));
            }
        }
        for (args, log) in wanted {
            let child = me.start_one(&args, &log)?;
            me.actors.push(LocalActor { args, log, child, restarts: 0, restart_at: None });
        }
        Ok(me)
    }

    /// Starts again the ones that died, once their backoff has passed; returns how many.
    pub(crate) fn restart_dead(&mut self, stopping: bool) -> u32 {
        let mut restarted = 0;
        for i in 0..self.actors.len() {
            let a = &mut self.actors[i];
            if stopping || !matches!(a.child.try_wait(), Ok(Some(_))) {
                continue;
            }
            let now = Instant::now();
            match a.restart_at {
                None => {
                    let wait = Duration::from_secs(1 << a.restarts.min(6)).min(Duration::from_secs(60));
                    warn!(log = %a.log.display(), "local actor exited; starting it again in {wait:?}");
                    a.restart_at = Some(now + wait);
                }
                Some(t) if now >= t => {
                    let (args, log) = (a.args.clone(), a.log.clone());
                    match self.start_one(&args, &log) {
                        Ok(child) => {
                            let a = &mut self.actors[i];
                            (a.child, a.restarts, a.restart_at) = (child, a.restarts + 1, None);
                            restarted += 1;
                        }
                        Err(e) => {
                            warn!("restarting a local actor: {e:#}");
                            self.actors[i].restart_at = Some(now + Duration::from_secs(60));
                        }
                    }
                }
                Some(_) => {}
            }
        }
        restarted
    }

    /// Waits for every one to exit until `deadline`, then kills the rest.
    pub(crate) fn wait_or_kill(&mut self, deadline: Instant) -> anyhow::Result<()> {
        for a in &mut self.actors {
            let c = &mut a.child;
            while Instant::now() < deadline && c.try_wait()?.is_none() {
                std::thread::sleep(Duration::from_millis(20));
            }
            if c.try_wait()?.is_none() {
                let _ = c.kill();
            }
            let _ = c.wait();
        }
        Ok(())
    }
}
