//! The training service: `learner --config FILE [--local-actors N] [--run-dir DIR] [--resume]`.
//! Wires the replay (embedded, or a standalone server), the training loop, the gRPC services,
//! metrics, local actor processes (training actors and one evaluator), progress and the run
//! folder. One `CancellationToken` ends the run: SIGINT/SIGTERM, a limit reached, or an error.

pub mod best;
pub mod checkpoint_set;
mod credentials;
pub(crate) mod figures;
pub(crate) mod grpc;
pub(crate) mod metrics;
pub(crate) mod progress;
mod replay_side;
mod report;
pub mod run_dir;
mod snapshot;
pub(crate) mod source;
pub(crate) mod state;
mod supervisor;
pub(crate) mod text;
pub(crate) mod train;
pub(crate) mod web;

pub use text::status_text;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use tgpo_proto::config::Config;
use tgpo_proto::sync::lock;
use tgpo_proto::transport::Transport;
use tgpo_proto::weights::WeightsPublisher;
use tgpo_replay::grpc::ReplayGrpc;
use tokio_util::sync::CancellationToken;
use tracing::{info, warn};

use crate::algo::agent::Agent;
use crate::algo::checkpoint;
use best::Best;
use replay_side::ReplaySide;
use report::progress_loop;
use run_dir::{ActorIds, RunDir, RunLock, RunPaths};
use snapshot::{checkpoint_all, start_agent};
use state::{LastUpdate, RunIdentity, Shared, SharedParts};
use supervisor::LocalActors;
use train::Trainer;

#[derive(Debug, Clone)]
pub struct RunOptions {
    pub config: PathBuf,
    pub local_actors: usize,
    /// `None`: a new folder named after the config, the seed and the time.
    pub run_dir: Option<PathBuf>,
    pub resume: bool,
    /// `--resume` of a folder without `run.json`: continue under a new run id.
    pub new_run_id: bool,
    /// `--resume-or-start`: resume if the folder holds a complete checkpoint set, else a new
    /// run that may use a folder that holds files but no complete checkpoint set (a start
    /// killed before its first checkpoint; its logs are appended to).
    pub resume_or_start: bool,
    /// Overrides of `[training]`.
    pub max_updates: Option<u64>,
    pub max_episodes: Option<u64>,
    pub seed: Option<u64>,
    pub metrics_addr: Option<String>,
    pub web_addr: Option<String>,
    pub addr: Option<String>,
    /// `--transport` of the local actors.
    pub actor_transport: Transport,
    /// Serve a non-loopback address without a token (`--insecure`).
    pub insecure: bool,
}

/// The run's config: the file with the command line's overrides applied and checked, and the
/// same written out as TOML (the run's `config.toml`, and what actors are handed at hello).
pub(crate) struct RunConfig {
    pub(crate) text: String,
    pub(crate) cfg: Config,
}

impl RunConfig {
    pub(crate) fn load(o: &RunOptions) -> anyhow::Result<Self> {
        let mut cfg = Config::load(&o.config)?;
        let t = &mut cfg.training;
        if let Some(seed) = o.seed {
            t.seed = seed;
        }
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
        cfg.validate().map_err(|e| {
            anyhow::anyhow!(
                "{}, with the command line's overrides: {}: {}",
                o.config.display(),
                e.key,
                e.reason
            )
        })?;
        let text = cfg.to_toml().context("writing the run's config out")?;
        Ok(Self { text, cfg })
    }
}

/// Serves gRPC (learner, embedded replay, health, reflection) until `stop_serving`, and the
/// metrics.
fn serve(
    s: &Setup,
    svc: grpc::LearnerGrpc,
    listener: tokio::net::TcpListener,
    metrics: Option<tokio::net::TcpListener>,
    stop_serving: CancellationToken,
) -> anyhow::Result<(tokio::task::JoinHandle<anyhow::Result<()>>, String)> {
    let (rt, tables, sec) = (&s.rt, s.replay.tables.as_ref(), &s.sec);
    let (shared, replay_status) = (svc.shared.clone(), svc.replay_status.clone());
    let replay_svc = tables.cloned().map(|r| ReplayGrpc::new(r, sec).into_server());
    let replay = replay_svc.zip(tables.cloned());
    let server =
        rt.spawn(grpc::serve(svc, replay, sec.clone(), listener, stop_serving.clone().cancelled_owned()));
    let mut shown = String::from("off");
    if let Some(l) = metrics {
        shown = l.local_addr()?.to_string();
        let sh = shared.clone();
        rt.spawn(metrics::serve(
            l,
            Arc::new(move || grpc::status(&sh, replay_status())),
            sec,
            stop_serving.clone(),
        ));
    }
    Ok((server, shown))
}

/// The dashboard on `addr` ("" = off): its URL, or "off". An address in use (another run on
/// this host) is warned about and skipped: the dashboard is not needed to train. One off
/// loopback without `insecure` is an error (plain HTTP).
fn start_dashboard(
    rt: &tokio::runtime::Runtime,
    addr: &str,
    web: web::Web,
    sec: &tgpo_proto::net::ServerSecurity,
    insecure: bool,
    stop: CancellationToken,
) -> anyhow::Result<String> {
    if addr.is_empty() {
        return Ok("off".into());
    }
    match rt.block_on(tokio::net::TcpListener::bind(addr)).and_then(|l| Ok((l.local_addr()?, l))) {
        Ok((bound, l)) => {
            tgpo_proto::net::ServerSecurity::check_http_addr("training.web_addr", bound, insecure)
                .map_err(anyhow::Error::msg)?;
            rt.spawn(web::serve(l, Arc::new(web), sec, stop));
            info!(url = %format!("http://{bound}/"), "dashboard");
            Ok(format!("http://{bound}/"))
        }
        Err(e) => {
            warn!(%addr, "dashboard off: binding [training] web_addr: {e} (--web-addr to choose another)");
            Ok("off".into())
        }
    }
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
    while Instant::now() < deadline && shared.actors.not_told(5.0) > 0 {
        std::thread::sleep(Duration::from_millis(20));
    }
    lock(actors).wait_or_kill(deadline)?;
    // Then the final state: the weights as trained, the tables (closed above: an insert still
    // in flight is refused, not half-stored), one checkpoint of all of it.
    trainer.publish()?;
    if let Some(i) = replay.ingest.take() {
        i.stop()?;
    }
    let set = checkpoint_all(&mut trainer.agent, &shared, run_dir, replay.tables.as_ref(), keep)?;
    shared.training.checkpoint_ok(set);
    Ok(())
}

/// What a run has once it is set up, before anything is served.
struct Setup {
    cfg: Config,
    run_dir: Arc<RunDir>,
    rt: tokio::runtime::Runtime,
    /// The learner's address and the metrics', bound; taken by the servers.
    listener: Option<tokio::net::TcpListener>,
    metrics: Option<tokio::net::TcpListener>,
    sec: tgpo_proto::net::ServerSecurity,
    /// `--insecure`: plain servers off loopback allowed.
    insecure: bool,
    /// The learner's URL for local actors.
    url: String,
    replay: ReplaySide,
    source: source::Source,
    agent: Agent,
    weights: Option<WeightsPublisher>,
    shared: Arc<Shared>,
}

/// The learner's addresses, bound, and its security (tokens read, TLS loaded).
struct Bound {
    listener: tokio::net::TcpListener,
    /// `[training] metrics_addr`'s listener (None: off).
    metrics: Option<tokio::net::TcpListener>,
    sec: tgpo_proto::net::ServerSecurity,
}

impl Bound {
    fn bind(rt: &tokio::runtime::Runtime, cfg: &Config, insecure: bool) -> anyhow::Result<Self> {
        let t = &cfg.training;
        let listener = rt
            .block_on(tokio::net::TcpListener::bind(&t.addr))
            .with_context(|| format!("binding [training] addr {}", t.addr))?;
        let addr = listener.local_addr()?;
        let sec = tgpo_proto::net::ServerSecurity::new(&cfg.security, addr, insecure)
            .map_err(|e| anyhow::anyhow!("learner {addr}: {e}"))?;
        let metrics = match t.metrics_addr.as_str() {
            "" => None,
            m => {
                let l = rt
                    .block_on(tokio::net::TcpListener::bind(m))
                    .with_context(|| format!("binding [training] metrics_addr {m}"))?;
                tgpo_proto::net::ServerSecurity::check_http_addr(
                    "training.metrics_addr",
                    l.local_addr()?,
                    insecure,
                )
                .map_err(anyhow::Error::msg)?;
                Some(l)
            }
        };
        // The dashboard binds later (an address in use only turns it off), but its loopback
        // rule is checked now, before anything is written.
        use std::net::ToSocketAddrs;
        for a in t.web_addr.to_socket_addrs().into_iter().flatten() {
            tgpo_proto::net::ServerSecurity::check_http_addr("training.web_addr", a, insecure)
                .map_err(anyhow::Error::msg)?;
        }
        Ok(Self { listener, metrics, sec })
    }
}

/// How long the end of a run waits for the figure thread's last drawing.
const PROGRESS_GRACE: Duration = Duration::from_secs(20);

/// Every listener's connections, and a reserve, within RLIMIT_NOFILE (raised to its hard limit).
fn fit_descriptors(o: &RunOptions, cfg: &mut Config) -> anyhow::Result<()> {
    let http =
        [(&cfg.training.web_addr, web::CONNECTIONS), (&cfg.training.metrics_addr, metrics::CONNECTIONS)];
    let http: usize = http.iter().filter(|(a, _)| !a.is_empty()).map(|(_, n)| n).sum();
    let reserve = tgpo_proto::listen::FD_RESERVE + 8 * o.local_actors;
    tgpo_proto::listen::fit_descriptors(&mut cfg.security, http, reserve, tgpo_proto::listen::raise_nofile())
        .map_err(|e| anyhow::anyhow!("{}: {e}", o.config.display()))
}

/// Takes the run folder's lock, then checks and sets up everything (the agent, resumed or
/// fresh; the learner's addresses and security; the replay side) before the first write into
/// the folder: a start that fails leaves the folder as it was.
fn set_up(o: &RunOptions, cancel: CancellationToken) -> anyhow::Result<Setup> {
    let RunConfig { text, mut cfg } = RunConfig::load(o)?;
    fit_descriptors(o, &mut cfg)?;
    let t = &cfg.training;
    let root = o.run_dir.clone().unwrap_or_else(|| RunPaths::default_for(&o.config, t.seed));
    let lock = RunLock::take(&root)?;
    // The newest complete checkpoint set, looked for once (torn ones skipped with a warning).
    let newest =
        (o.resume || o.resume_or_start).then(|| checkpoint_set::newest_complete(&lock.paths)).flatten();
    let resume = o.resume || newest.is_some();
    lock.check(resume, newest.as_ref(), o.resume_or_start)?;
    let (agent, counters) = start_agent(&cfg, newest.as_ref())?;
    let ids = ActorIds::read(&lock.paths, resume, o.new_run_id)?;
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let Bound { listener, metrics, mut sec } = Bound::bind(&rt, &cfg, o.insecure)?;
    let addr = listener.local_addr()?;
    // Who is who (docs/SECURITY.md "Identity"): credentials issued at Hello and checked on every
    // call made as an actor; the local evaluator's token when none is configured.
    let run_key = credentials::identity_key(&sec.guard, &lock.paths)?;
    let identity = run_key.key.clone();
    sec.guard.ensure_evaluator_token();
    sec.guard = sec.guard.clone().with_identity(identity.clone());
    // Remote actors are told `advertised`; local ones use `url`.
    let (advertised, url) = t.urls(addr, &tgpo_proto::host::hostname(), sec.scheme());
    let run_id = ids.run_id();
    let (replay, source) = ReplaySide::start(&cfg, newest.as_ref(), &rt, &advertised, &sec, &run_id)?;
    let blob = checkpoint::policy_blob(&agent, agent.updates, ids.incarnation(), &run_id)?;
    // The run's own weights channel (its name goes to actors at Hello): runs can share a host.
    let weights_service = format!("{}/weights/{run_id}", cfg.replay.shm_service);
    let weights = WeightsPublisher::open(&weights_service, blob.len())
        .map_err(|e| warn!("weights over shared memory off: {e}"))
        .ok();
    // The first writes: the folder's config, logs and run.json.
    let run_dir = Arc::new(RunDir::open(lock, &text, &LastUpdate::header())?);
    run_key.record(&run_dir.paths)?;
    ids.record()?;
    let identity = RunIdentity {
        config_text: text,
        host_id: tgpo_proto::host::host_id(),
        replay_grpc_url: replay.grpc_url.clone(),
        replay_shm_service: replay.shm_service.clone(),
        weights_shm_service: weights_service,
        seed: t.seed,
        weights_every: t.weights_every,
        run_dir: root.display().to_string(),
        incarnation: ids.incarnation(),
        run_id,
        identity,
        ids,
        started: Instant::now(),
    };
    let parts = SharedParts {
        counters,
        blob,
        limits: cfg.security.clone(),
        replay_away: replay.away.clone(),
        auth: sec.guard.refusals.clone(),
        stored: replay.stored.clone(),
        log_writes: run_dir.failures.clone(),
        listen: sec.counts.clone(),
        cancel,
    };
    let shared = Arc::new(Shared::new(identity, parts));
    let insecure = o.insecure;
    Ok(Setup {
        cfg,
        run_dir,
        rt,
        listener: Some(listener),
        metrics,
        sec,
        insecure,
        url,
        replay,
        source,
        agent,
        weights,
        shared,
    })
}

/// The servers of a run: gRPC and metrics, and the dashboard; they outlive the training loop
/// (actors hear "stop" and evaluators report last) until `stop_serving`.
struct Servers {
    grpc: tokio::task::JoinHandle<anyhow::Result<()>>,
    stop_serving: CancellationToken,
    best: Arc<Mutex<Best>>,
}

fn start_servers(s: &mut Setup) -> anyhow::Result<Servers> {
    let (cfg, shared) = (&s.cfg, &s.shared);
    let best = Arc::new(Mutex::new(Best::open(s.run_dir.clone(), cfg)));
    let validating = cfg.training.validate_every_s > 0.0;
    let replay_status: grpc::ReplayStatusFn = {
        let tables = s.replay.tables.clone();
        Arc::new(move || tables.as_ref().map(|r| r.status()))
    };
    let status: metrics::StatusFn = {
        let (sh, rs) = (shared.clone(), replay_status.clone());
        Arc::new(move || grpc::status(&sh, rs()))
    };
    let svc = grpc::LearnerGrpc {
        shared: shared.clone(),
        replay_status,
        best: validating.then(|| best.clone()),
        max_message_bytes: cfg.replay.max_message_bytes,
        max_steps: u32::try_from(cfg.task.max_steps).unwrap_or(u32::MAX),
    };
    let stop_serving = CancellationToken::new();
    let listener = s.listener.take().context("the learner's address is served once")?;
    let addr = listener.local_addr()?;
    let metrics = s.metrics.take();
    let (grpc, metrics_addr) = serve(s, svc, listener, metrics, stop_serving.clone())?;
    let web = web::Web {
        shared: shared.clone(),
        status,
        guard: s.sec.guard.clone(),
        cfg: cfg.clone(),
        run: s.run_dir.paths.clone(),
    };
    let dashboard =
        start_dashboard(&s.rt, &cfg.training.web_addr, web, &s.sec, s.insecure, stop_serving.clone())?;
    // One line on stdout for scripts and tests.
    println!(
        "learner listening on {addr} (metrics {metrics_addr}, dashboard {dashboard}, run dir {})",
        shared.run.run_dir
    );
    info!(
        %addr,
        tls = s.sec.tls.is_some(),
        token = s.sec.guard.requires_token(),
        mutual_tls = cfg.security.tls_client_ca.is_some(),
        "serving"
    );
    Ok(Servers { grpc, stop_serving, best })
}

/// `learner --config FILE`: sets the run up, serves it, starts the local actors and trains
/// until a limit, a signal or an error ends it; then finishes it (docs/DESIGN.md "Shutdown").
pub fn run(o: RunOptions, cancel: CancellationToken) -> anyhow::Result<()> {
    let mut s = set_up(&o, cancel)?;
    let servers = start_servers(&mut s)?;
    let Setup { cfg, run_dir, rt, sec, url, mut replay, source, agent, weights, shared, .. } = s;
    let t = &cfg.training;
    let actors = Arc::new(Mutex::new(LocalActors::spawn(&o, &url, &cfg, &run_dir.paths, &sec)?));
    let progress = {
        let (sh, rd, la) = (shared.clone(), run_dir.clone(), actors.clone());
        let window = (t.validate_every_s <= 0.0).then(|| servers.best.clone());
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
    let (keep, tables) = (t.checkpoints_kept, replay.tables.clone());
    let result = trainer.run(&|a: &mut Agent| checkpoint_all(a, &shared, &run_dir, tables.as_ref(), keep));
    finish(&mut trainer, &mut replay, &actors, &run_dir, keep)?;
    result?;
    // The figure thread draws once more, then ends; a stuck one (a figure that never finishes)
    // must not keep the learner from exiting: its work is only figures, redrawn by `learner plot`.
    let deadline = Instant::now() + PROGRESS_GRACE;
    while !progress.is_finished() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    if progress.is_finished() {
        let _ = progress.join();
    } else {
        warn!("the figure thread is still drawing {PROGRESS_GRACE:?} after the end; exiting without it");
    }
    servers.stop_serving.cancel();
    let _ = rt.block_on(async { tokio::time::timeout(Duration::from_secs(3), servers.grpc).await });
    let c = shared.counters();
    let rows: Vec<usize> = tables.as_ref().map_or(vec![], |r| r.counts().iter().map(|t| t.size).collect());
    println!(
        "{}",
        serde_json::json!({"updates": c.updates, "episodes": c.episodes, "env_steps": c.env_steps,
            "policy_version": c.policy_version, "replay_rows": rows, "seconds": shared.run.started.elapsed().as_secs_f64()})
    );
    Ok(())
}
