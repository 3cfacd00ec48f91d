//! The training service: `learner --config FILE [--local-actors N] [--run-dir DIR] [--resume]`.
//! Wires the replay (embedded, or a standalone server), the training loop, the gRPC services,
//! metrics, local actor processes (training actors and one evaluator), progress and the run
//! folder. One `CancellationToken` ends the run: SIGINT/SIGTERM, a limit reached, or an error.

pub mod best;
pub(crate) mod figures;
pub mod grpc;
pub mod metrics;
pub mod progress;
pub mod source;
pub mod state;
pub mod text;
pub mod train;
pub mod web;

pub use text::status_text;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use rand::SeedableRng;
use tgpo_proto::config::Config;
use tgpo_proto::weights::WeightsPublisher;
use tgpo_replay::grpc::ReplayGrpc;
use tgpo_replay::shm::ShmIngest;
use tgpo_replay::{Replay, ReplayConfig};
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

use crate::agent::Agent;
use crate::checkpoint;
use crate::checkpoint_set::{self, SetWriter};
use crate::run_dir::{ActorIds, RunDir, RunPaths, SetPaths};
use best::Best;
use source::{ReplayAway, Source};
use state::{LastUpdate, RunCounters, Shared};
use train::Trainer;

#[derive(Debug, Clone)]
pub struct RunOptions {
    pub config: PathBuf,
    pub local_actors: usize,
    /// `None`: a new folder named after the config, the seed and the time.
    pub run_dir: Option<PathBuf>,
    pub resume: bool,
    /// A new run may use a folder that holds files but no complete checkpoint set (a start
    /// killed before its first checkpoint; its logs are appended to).
    pub reuse_folder: bool,
    /// Overrides of `[training]`.
    pub max_updates: Option<u64>,
    pub max_episodes: Option<u64>,
    pub seed: Option<u64>,
    pub metrics_addr: Option<String>,
    pub web_addr: Option<String>,
    pub addr: Option<String>,
    /// `--transport` of the local actors.
    pub actor_transport: String,
    /// Serve a non-loopback address without a token (`--insecure`).
    pub insecure: bool,
}

/// The config file as read (sent to actors as it is) and as checked, with the command line's
/// overrides applied.
pub struct RunConfig {
    pub text: String,
    pub cfg: Config,
}

impl RunConfig {
    pub fn load(o: &RunOptions) -> anyhow::Result<Self> {
        let path = &o.config;
        let mut text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        if let Some(seed) = o.seed {
            // The run's config.toml (and what actors are handed) says the seed it ran with.
            text = crate::ablate::variant_config(&text, &[("training", "seed", &seed.to_string())], path)?;
        }
        let mut cfg = Config::from_toml(&text, path)?;
        let t = &mut cfg.training;
        if let Some(n) = o.max_updates {
            t.max_updates = n;
        }
        if let Some(n) = o.max_episodes {
            t.max_episodes = n;
        }
        if let Some(a) = &o.addr {
            t.addr = a.clone();
        }
        if let Some(m) = &o.metrics_addr {
            t.metrics_addr = m.clone();
        }
        if let Some(w) = &o.web_addr {
            t.web_addr = w.clone();
        }
        Ok(Self { text, cfg })
    }
}

/// One local actor process: how to start it, the process, and its restarts.
struct LocalActor {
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
struct LocalActors {
    exe: PathBuf,
    url: String,
    /// Their credentials, in their environment: the cluster token, and the CA (and, for
    /// mutual TLS, the learner's own certificate) when the learner speaks TLS.
    env: Vec<(&'static str, std::ffi::OsString)>,
    actors: Vec<LocalActor>,
}

impl LocalActors {
    fn start_one(&self, args: &[String], log: &Path) -> anyhow::Result<Child> {
        let stderr = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .with_context(|| log.display().to_string())?;
        Command::new(&self.exe)
            .args(["--learner-addr", &self.url, "--exit-with-parent"])
            .args(args)
            .envs(self.env.iter().map(|(k, v)| (k, v)))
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

    fn spawn(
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
        let mut me = Self {
            exe: std::env::current_exe()?.with_file_name("actor"),
            url: url.to_string(),
            env,
            actors: Vec::new(),
        };
        // A standalone replay serves no shared memory: local actors reach it over gRPC.
        let transport = if !cfg.training.replay_url.is_empty() && o.actor_transport == "shm" {
            info!("a standalone replay (training.replay_url): local actors send over gRPC");
            "grpc".to_string()
        } else {
            o.actor_transport.clone()
        };
        let mut wanted: Vec<(Vec<String>, PathBuf)> = (0..o.local_actors)
            .map(|i| {
                let args = vec![
                    "--envs".to_string(),
                    cfg.training.envs_per_actor.to_string(),
                    "--transport".into(),
                    transport.clone(),
                ];
                (args, paths.actor_log(i))
            })
            .collect();
        if o.local_actors > 0 && cfg.training.validate_every_s > 0.0 {
            wanted.push((vec!["--evaluator".into()], paths.evaluator_log()));
        }
        for (args, log) in wanted {
            let child = me.start_one(&args, &log)?;
            me.actors.push(LocalActor { args, log, child, restarts: 0, restart_at: None });
        }
        Ok(me)
    }

    /// Starts again the ones that died, once their backoff has passed; returns how many.
    fn restart_dead(&mut self, stopping: bool) -> u32 {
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
    fn wait_or_kill(&mut self, deadline: Instant) -> anyhow::Result<()> {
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

/// The replay the learner trains from: tables in this process (served on the learner's address
/// and over shared memory) or a standalone server; its batches come from a [`Source`].
struct ReplaySide {
    /// The embedded tables.
    tables: Option<Arc<Replay>>,
    ingest: Option<ShmIngest>,
    /// Where actors send transitions (gRPC), and the shared-memory service ("" for none).
    grpc_url: String,
    shm_service: String,
    /// A standalone replay's availability.
    away: Option<Arc<ReplayAway>>,
}

impl ReplaySide {
    fn start(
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
        let side =
            Self { tables: Some(replay), ingest, grpc_url: learner_url.to_string(), shm_service, away: None };
        Ok((side, source))
    }
}

/// Writes one checkpoint set (`crate::checkpoint_set`): the agent, the policies alone (for
/// `actor eval`), the embedded replay's tables and the counters; returns its folder's name.
fn checkpoint_all(
    agent: &mut Agent,
    shared: &Shared,
    run: &RunDir,
    tables: Option<&Arc<Replay>>,
    keep: usize,
) -> anyhow::Result<String> {
    let t0 = Instant::now();
    let mut set = SetWriter::begin(&run.paths).context("starting a checkpoint set")?;
    let p = set.paths.clone();
    let ctx = |f: std::path::PathBuf| move || format!("writing {}", f.display());
    set.write(&p.agent(), &checkpoint::agent_bytes(agent)?).with_context(ctx(p.agent()))?;
    let blob = checkpoint::policy_blob(agent, agent.updates, shared.incarnation, &shared.run_id)?;
    set.write(&p.policy(), &blob).with_context(ctx(p.policy()))?;
    if let Some(r) = tables {
        let i = tgpo_replay::checkpoint::save(r, &p.replay())?;
        set.record(&p.replay(), i.bytes, i.file_crc32);
    }
    let mut c = shared.counters();
    c.updates = agent.updates;
    set.write(&p.state(), serde_json::to_string_pretty(&c)?.as_bytes()).with_context(ctx(p.state()))?;
    let done = set.commit(&run.paths, agent.updates, keep).context("committing the checkpoint set")?;
    info!(updates = agent.updates, set = %done.name(), seconds = t0.elapsed().as_secs_f64(), "checkpoint");
    Ok(done.name())
}

fn load_counters(p: &SetPaths) -> anyhow::Result<RunCounters> {
    let path = p.state();
    let text = std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// Serves gRPC (learner, embedded replay, health, reflection) until `stop_serving`, and the
/// metrics.
fn serve(
    rt: &tokio::runtime::Runtime,
    svc: grpc::LearnerGrpc,
    tables: Option<&Arc<Replay>>,
    sec: &tgpo_proto::net::ServerSecurity,
    listener: tokio::net::TcpListener,
    metrics_addr: &str,
    stop_serving: CancellationToken,
) -> anyhow::Result<(tokio::task::JoinHandle<anyhow::Result<()>>, String)> {
    let (shared, replay_status) = (svc.shared.clone(), svc.replay_status.clone());
    let replay_svc = tables.cloned().map(|r| ReplayGrpc::new(r, sec).into_server());
    let server =
        rt.spawn(grpc::serve(svc, replay_svc, sec.clone(), listener, stop_serving.clone().cancelled_owned()));
    let mut shown = String::from("off");
    if !metrics_addr.is_empty() {
        let l = rt
            .block_on(tokio::net::TcpListener::bind(metrics_addr))
            .with_context(|| format!("binding [training] metrics_addr {metrics_addr}"))?;
        shown = l.local_addr()?.to_string();
        let sh = shared.clone();
        rt.spawn(metrics::serve(
            l,
            Arc::new(move || grpc::status(&sh, replay_status())),
            stop_serving.clone(),
        ));
    }
    Ok((server, shown))
}

/// The dashboard on `addr` ("" = off): its URL, or "off". An address in use (another run on
/// this host) is warned about and skipped: the dashboard is not needed to train.
fn start_dashboard(
    rt: &tokio::runtime::Runtime,
    addr: &str,
    web: web::Web,
    stop: CancellationToken,
) -> String {
    if addr.is_empty() {
        return "off".into();
    }
    match rt.block_on(tokio::net::TcpListener::bind(addr)).and_then(|l| Ok((l.local_addr()?, l))) {
        Ok((bound, l)) => {
            rt.spawn(web::serve(l, Arc::new(web), stop));
            info!(url = %format!("http://{bound}/"), "dashboard");
            format!("http://{bound}/")
        }
        Err(e) => {
            warn!(%addr, "dashboard off: binding [training] web_addr: {e} (--web-addr to choose another)");
            "off".into()
        }
    }
}

/// A fresh agent, or a checkpoint set's with its counters (`--resume`).
fn start_agent(cfg: &Config, resume: Option<&SetPaths>) -> anyhow::Result<(Agent, RunCounters)> {
    let mut agent = Agent::new(cfg, cfg.training.seed)?;
    let mut counters = RunCounters::default();
    if let Some(set) = resume {
        checkpoint::load(&mut agent, &set.agent())?;
        counters = load_counters(set)?;
        info!(updates = agent.updates, episodes = counters.episodes, set = %set.name(), "resumed");
    }
    counters.updates = agent.updates;
    counters.policy_version = agent.updates;
    Ok((agent, counters))
}

/// The end of a run, once training has stopped: actors are told and awaited, then the final
/// weights are published and one checkpoint of everything is written.
fn finish(
    trainer: &mut Trainer,
    replay: &mut ReplaySide,
    actors: &Mutex<LocalActors>,
    run_dir: &RunDir,
    keep: usize,
) -> anyhow::Result<()> {
    let shared = trainer.shared.clone();
    shared.cancel.cancel();
    // No more samples will come: close the tables so inserts waiting for the rate limiter
    // return (unacknowledged, so not lost) and actors get to their next report.
    if let Some(r) = &replay.tables {
        r.close();
    }
    // Actors learn of the end from their next report (every ~0.5 s): wait until every actor
    // heard from lately has been told, and local ones have exited, at most 10 s.
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline && shared.actors_not_told(5.0) > 0 {
        std::thread::sleep(Duration::from_millis(20));
    }
    actors.lock().unwrap_or_else(|e| e.into_inner()).wait_or_kill(deadline)?;
    // Then the final state: the weights as trained, the tables (closed above: an insert still
    // in flight is refused, not half-stored), one checkpoint of all of it.
    trainer.publish()?;
    if let Some(i) = replay.ingest.take() {
        i.stop()?;
    }
    let set = checkpoint_all(&mut trainer.agent, &shared, run_dir, replay.tables.as_ref(), keep)?;
    shared.checkpoints.lock().unwrap_or_else(|e| e.into_inner()).ok(set);
    Ok(())
}

pub fn run(o: RunOptions, cancel: CancellationToken) -> anyhow::Result<()> {
    let RunConfig { text, cfg } = RunConfig::load(&o)?;
    let t = cfg.training.clone();
    let root = o.run_dir.clone().unwrap_or_else(|| RunPaths::default_for(&o.config, t.seed));
    let run_dir = Arc::new(RunDir::open(&root, &text, &LastUpdate::header(), o.resume, o.reuse_folder)?);
    let paths = run_dir.paths.clone();
    // The newest complete checkpoint set (torn ones skipped); RunDir::open made sure there is one.
    let resume_from = if o.resume { checkpoint_set::newest_complete(&paths) } else { None };
    let (agent, counters) = start_agent(&cfg, resume_from.as_ref())?;
    let ids = ActorIds::start(&paths)?;
    let incarnation = ids.incarnation();

    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let listener = rt
        .block_on(tokio::net::TcpListener::bind(&t.addr))
        .with_context(|| format!("binding [training] addr {}", t.addr))?;
    let addr = listener.local_addr()?;
    let sec = tgpo_proto::net::ServerSecurity::new(&cfg.security, addr, o.insecure)
        .map_err(|e| anyhow::anyhow!("learner {addr}: {e}"))?;
    // Remote actors are told `advertised`; local ones use `url`.
    let (advertised, url) = t.urls(addr, &tgpo_proto::host::hostname(), sec.scheme());
    let run_id = ids.run_id();
    let (mut replay, source) =
        ReplaySide::start(&cfg, resume_from.as_ref(), &rt, &advertised, &sec, &run_id)?;

    let blob = checkpoint::policy_blob(&agent, agent.updates, incarnation, &run_id)?;
    // The run's own weights channel (its name goes to actors at Hello): runs can share a host.
    let weights_service = format!("{}/weights/{run_id}", cfg.replay.shm_service);
    let weights = WeightsPublisher::open(&weights_service, blob.len())
        .map_err(|e| warn!("weights over shared memory off: {e}"))
        .ok();
    let shared = Arc::new(Shared::new(
        text,
        tgpo_proto::host::host_id(),
        replay.grpc_url.clone(),
        replay.shm_service.clone(),
        weights_service,
        t.seed,
        t.weights_every,
        root.display().to_string(),
        counters,
        blob,
        cancel.clone(),
        replay.away.clone(),
        ids,
        cfg.security.clone(),
        sec.guard.refusals.clone(),
    ));
    let best = Arc::new(Mutex::new(Best::open(run_dir.clone(), &cfg)));
    let validating = t.validate_every_s > 0.0;
    let tables = replay.tables.clone();
    let replay_status: grpc::ReplayStatusFn = {
        let tables = tables.clone();
        Arc::new(move || tables.as_ref().map(|r| r.status()))
    };
    let web_status: metrics::StatusFn = {
        let (sh, rs) = (shared.clone(), replay_status.clone());
        Arc::new(move || grpc::status(&sh, rs()))
    };
    let svc = grpc::LearnerGrpc {
        shared: shared.clone(),
        replay_status,
        best: validating.then(|| best.clone()),
        max_message_bytes: cfg.replay.max_message_bytes,
    };
    // The servers outlive the training loop: actors hear "stop" and evaluators report last.
    let stop_serving = CancellationToken::new();
    let (server, metrics_addr) =
        serve(&rt, svc, tables.as_ref(), &sec, listener, &t.metrics_addr, stop_serving.clone())?;
    let dashboard = start_dashboard(
        &rt,
        &t.web_addr,
        web::Web {
            shared: shared.clone(),
            status: web_status,
            guard: sec.guard.clone(),
            cfg: cfg.clone(),
            run: paths.clone(),
        },
        stop_serving.clone(),
    );
    // One line on stdout for scripts and tests.
    println!(
        "learner listening on {addr} (metrics {metrics_addr}, dashboard {dashboard}, run dir {})",
        root.display()
    );
    info!(
        %addr,
        tls = sec.tls.is_some(),
        token = sec.guard.requires_token(),
        mutual_tls = cfg.security.tls_client_ca.is_some(),
        "serving"
    );
    let actors = Arc::new(Mutex::new(LocalActors::spawn(&o, &url, &cfg, &paths, &sec)?));
    let progress = {
        let (sh, rd, la) = (shared.clone(), run_dir.clone(), actors.clone());
        let window = (!validating).then(|| best.clone());
        let t = t.clone();
        std::thread::spawn(move || progress_loop(&sh, &rd, &t, window, &la))
    };

    let mut trainer = Trainer {
        agent,
        source,
        shared: shared.clone(),
        weights,
        run_dir: run_dir.clone(),
        max_updates: t.max_updates,
        checkpoint_every: (t.checkpoint_every_s > 0.0).then(|| Duration::from_secs_f64(t.checkpoint_every_s)),
    };
    trainer.publish()?;
    let keep = t.checkpoints_kept;
    let result = trainer.run(&|a: &mut Agent| checkpoint_all(a, &shared, &run_dir, tables.as_ref(), keep));
    finish(&mut trainer, &mut replay, &actors, &run_dir, keep)?;
    result?;
    let _ = progress.join();
    stop_serving.cancel();
    let _ = rt.block_on(async { tokio::time::timeout(Duration::from_secs(3), server).await });
    let c = shared.counters();
    let rows: Vec<usize> = tables.as_ref().map_or(vec![], |r| r.counts().iter().map(|t| t.size).collect());
    println!(
        "{}",
        serde_json::json!({"updates": c.updates, "episodes": c.episodes, "env_steps": c.env_steps,
            "policy_version": c.policy_version, "replay_rows": rows, "seconds": shared.started.elapsed().as_secs_f64()})
    );
    Ok(())
}

/// Progress bar, episode log and figures; with the training-window judge, the best policy.
fn progress_loop(
    shared: &Shared,
    run_dir: &RunDir,
    t: &tgpo_proto::config::TrainingConfig,
    window: Option<Arc<Mutex<Best>>>,
    local: &Mutex<LocalActors>,
) {
    let max_episodes = t.max_episodes;
    let mut logged = shared.episodes.load(Ordering::Relaxed);
    let mut progress = progress::Progress::new(max_episodes, logged, false);
    let mut last_plot = Instant::now();
    loop {
        let stopping = shared.stopping();
        let eps = std::mem::take(&mut *shared.unlogged.lock().unwrap_or_else(|e| e.into_inner()));
        run_dir.log_episodes(
            eps.iter().enumerate().map(|(i, (actor, e))| episode_line(logged + i as u64, *actor, e)),
        );
        logged += eps.len() as u64;
        let (ups, sps) = shared.rates();
        let j = shared.jump_stats();
        let msg = format!(
            "updates {} ({ups:.0}/s) | env steps/s {sps:.0} | z_i {:.3} x_i {:.3} lift-off {:.0}% touch-down {:.0}% | v{}",
            shared.updates.load(Ordering::Relaxed),
            j.mean_z_i,
            j.mean_x_i,
            100.0 * j.lift_off_rate,
            100.0 * j.landed_rate,
            shared.policy_version()
        );
        progress.update(shared.episodes.load(Ordering::Relaxed), &msg);
        shared.drop_silent_actors(t.actor_timeout_s);
        let restarted = local.lock().unwrap_or_else(|e| e.into_inner()).restart_dead(stopping);
        shared.local_actor_restarts.fetch_add(restarted as u64, Ordering::Relaxed);
        match window.as_ref().map(|b| b.lock().unwrap_or_else(|e| e.into_inner()).offer_window(shared)) {
            Some(Ok(Some(score))) => {
                info!(score, "best policy so far ({})", run_dir.paths.best_policy().display())
            }
            Some(Err(e)) => warn!("best policy: {e}"),
            _ => {}
        }
        if last_plot.elapsed() > Duration::from_secs(30) || stopping {
            if let Err(e) = crate::plots::draw_run(&run_dir.paths) {
                warn!("plot: {e}");
            }
            last_plot = Instant::now();
        }
        if max_episodes > 0 && shared.episodes.load(Ordering::Relaxed) >= max_episodes {
            shared.cancel.cancel();
        }
        if stopping {
            progress.finish();
            return;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// One line of `episodes.csv` (`run_dir::EPISODE_HEADER`).
fn episode_line(n: u64, actor: u32, e: &tgpo_proto::pb::EpisodeReport) -> String {
    format!(
        "{n},{actor},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        e.env_id,
        e.episode_id,
        e.policy_version,
        e.steps,
        e.x_i,
        e.z_i,
        e.lifted_off as u8,
        e.touched_down as u8,
        e.lift_off_pitch,
        e.touch_down_pitch,
        e.lambda,
        e.take_off_factor,
        e.return_take_off,
        e.return_flight_landing,
        e.x_d,
        e.z_d
    )
}
