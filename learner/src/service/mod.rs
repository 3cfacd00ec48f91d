//! The training service: `learner --config FILE [--local-actors N] [--run-dir DIR] [--resume]`.
//! Wires the replay (embedded, or a standalone server), the training loop, the gRPC services,
//! metrics, local actor processes, progress and the run folder.

pub mod best;
pub mod grpc;
pub mod metrics;
pub mod run_dir;
pub mod source;
pub mod state;
pub mod train;

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use rand::SeedableRng;
use tgpo_actor::config::EnvConfig;
use tgpo_actor::robot::RobotModel;
use tgpo_actor::spaces::{Action, Observation};
use tgpo_actor::weights::WeightsPublisher;
use tgpo_replay::grpc::ReplayGrpc;
use tgpo_replay::shm::ShmIngest;
use tgpo_replay::{Replay, ReplayConfig};
use tracing::{info, warn};

use crate::agent::Agent;
use crate::checkpoint;
use crate::config::LearnerConfig;
use run_dir::RunDir;
use source::Source;
use state::{RunCounters, Shared};
use train::Trainer;

#[derive(Debug, Clone)]
pub struct RunOptions {
    pub config: PathBuf,
    pub local_actors: usize,
    pub run_dir: PathBuf,
    pub resume: bool,
    /// Overrides of `[training]`.
    pub max_updates: Option<u64>,
    pub max_episodes: Option<u64>,
    pub addr: Option<String>,
    /// `--transport` of the local actors.
    pub actor_transport: String,
}

const AGENT_FILE: &str = "agent.safetensors";
const REPLAY_FILE: &str = "replay.ckpt";
const POLICY_FILE: &str = "policy.safetensors";

/// Everything the run needs from the config file, checked before anything starts.
pub struct RunConfig {
    pub text: String,
    pub env: EnvConfig,
    pub learner: LearnerConfig,
    pub replay: ReplayConfig,
}

impl RunConfig {
    pub fn load(path: &std::path::Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let env = EnvConfig::from_toml(&text, path)?;
        let learner = LearnerConfig::from_toml(&text, path)?;
        let replay = ReplayConfig::from_toml(&text, path)?;
        RobotModel::load(&env.urdf_path()).with_context(|| format!("{}: [sim] urdf", path.display()))?;
        Ok(Self { text, env, learner, replay })
    }
}

fn spawn_actor(
    i: usize,
    url: &str,
    envs: usize,
    transport: &str,
    log_dir: &std::path::Path,
) -> anyhow::Result<Child> {
    let exe = std::env::current_exe()?.with_file_name("actor");
    let log = std::fs::File::create(log_dir.join(format!("actor-{i}.log")))?;
    Command::new(&exe)
        .args(["--learner-addr", url, "--envs", &envs.to_string(), "--transport", transport])
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .with_context(|| {
            format!("starting local actor {} (build it: cargo build --release -p tgpo-actor)", exe.display())
        })
}

pub fn run(o: RunOptions) -> anyhow::Result<()> {
    let rc = RunConfig::load(&o.config)?;
    let mut lcfg = rc.learner.clone();
    if let Some(n) = o.max_updates {
        lcfg.training.max_updates = n;
    }
    if let Some(n) = o.max_episodes {
        lcfg.training.max_episodes = n;
    }
    if let Some(a) = &o.addr {
        lcfg.training.addr = a.clone();
    }
    let t = lcfg.training.clone();
    let run_dir = Arc::new(RunDir::open(&o.run_dir, &rc.text)?);
    let ck = run_dir.checkpoints();
    let mut agent = Agent::new(Observation::DIM, Action::DIM, &lcfg, t.seed)?;
    let mut counters = RunCounters::default();
    if o.resume {
        checkpoint::load(&mut agent, &ck.join(AGENT_FILE))?;
        counters = run_dir.load_counters()?;
        info!(updates = agent.updates, episodes = counters.episodes, "resumed");
    }
    counters.updates = agent.updates;
    counters.policy_version = agent.updates;

    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let listener = rt
        .block_on(tokio::net::TcpListener::bind(&t.addr))
        .with_context(|| format!("binding [training] addr {}", t.addr))?;
    let addr = listener.local_addr()?;
    let url = format!("http://{addr}");

    // The replay: embedded (tables here, served on the learner's address and over shared
    // memory) or standalone.
    let embedded = t.replay_url.is_empty();
    let mut ingest = None;
    let (source, replay, replay_url) = if embedded {
        let rcfg = ReplayConfig { checkpoint: Some(ck.join(REPLAY_FILE)), ..rc.replay.clone() };
        let replay = Arc::new(Replay::new(rcfg)?);
        if o.resume && ck.join(REPLAY_FILE).exists() {
            tgpo_replay::checkpoint::restore(&replay, &ck.join(REPLAY_FILE))?;
        }
        ingest = Some(ShmIngest::spawn(replay.clone(), &rc.replay.shm_service)?);
        let rng = rand_chacha::ChaCha8Rng::seed_from_u64(t.seed ^ 0x7265_706c);
        (Source::Embedded { replay: replay.clone(), rng, rows: Vec::new() }, Some(replay), url.clone())
    } else {
        let client = rt
            .block_on(tgpo_proto::pb::replay_client::ReplayClient::connect(t.replay_url.clone()))
            .with_context(|| format!("[training] replay_url {}", t.replay_url))?
            .max_decoding_message_size(rc.replay.max_message_bytes);
        (Source::Remote { client, rt: rt.handle().clone() }, None, t.replay_url.clone())
    };

    let blob = checkpoint::policy_blob(&agent, agent.updates)?;
    let weights_service = format!("{}/weights", rc.replay.shm_service);
    let weights = match WeightsPublisher::open(&weights_service, blob.len()) {
        Ok(w) => Some(w),
        Err(e) => {
            warn!("weights over shared memory off: {e}");
            None
        }
    };
    let shared = Arc::new(Shared::new(
        rc.text.clone(),
        tgpo_actor::service::host_id(),
        replay_url,
        // Shared memory only to the tables in this process; a standalone replay is told to
        // actors by its gRPC address.
        if embedded { rc.replay.shm_service.clone() } else { String::new() },
        weights_service,
        t.seed,
        t.weights_every,
        o.run_dir.display().to_string(),
        counters,
        blob,
    ));

    let replay_status: grpc::ReplayStatusFn = {
        let replay = replay.clone();
        Arc::new(move || replay.as_ref().map(|r| r.status()))
    };
    let svc = grpc::LearnerGrpc { shared: shared.clone(), replay_status: replay_status.clone() };
    let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
    let replay_svc = replay.clone().map(|r| ReplayGrpc::new(r).into_server());
    let server = rt.spawn(grpc::serve(svc, replay_svc, listener, async move {
        let _ = stop_rx.changed().await;
    }));
    let mut metrics_addr = String::from("off");
    if !t.metrics_addr.is_empty() {
        let l = rt
            .block_on(tokio::net::TcpListener::bind(&t.metrics_addr))
            .with_context(|| format!("binding [training] metrics_addr {}", t.metrics_addr))?;
        metrics_addr = l.local_addr()?.to_string();
        let (sh, rs) = (shared.clone(), replay_status.clone());
        rt.spawn(metrics::serve(l, Arc::new(move || grpc::status(&sh, rs()))));
    }
    // One line on stdout for scripts and tests.
    println!("learner listening on {addr} (metrics {metrics_addr}, run dir {})", o.run_dir.display());
    {
        let sh = shared.clone();
        rt.spawn(async move {
            tgpo_replay::grpc::shutdown_signal().await;
            info!("signal: checkpointing and stopping");
            sh.stop.store(true, Ordering::Relaxed);
        });
    }

    let mut actors: Vec<Child> = Vec::new();
    for i in 0..o.local_actors {
        actors.push(spawn_actor(i, &url, t.envs_per_actor, &o.actor_transport, &o.run_dir)?);
    }

    // Progress, episode log and curves, once a second.
    let logger = {
        let (sh, rd) = (shared.clone(), run_dir.clone());
        let max_episodes = t.max_episodes;
        let best = best::Best::open(&ck, &rc.env, &t);
        let (window, validator) = match best.judge {
            best::Judge::TrainingWindow => (Some(best), None),
            best::Judge::Validation { .. } => {
                let sh = shared.clone();
                (None, Some(std::thread::spawn(move || best::validate_loop(&sh, best))))
            }
        };
        (std::thread::spawn(move || progress_loop(&sh, &rd, max_episodes, window)), validator)
    };

    let checkpoint_all = {
        let (sh, rd, replay, ck) = (shared.clone(), run_dir.clone(), replay.clone(), ck.clone());
        move |agent: &mut Agent| -> anyhow::Result<()> {
            let t0 = Instant::now();
            checkpoint::save(agent, &ck.join(AGENT_FILE))?;
            // The policies alone, for `actor eval --checkpoint`.
            let tmp = ck.join(format!("{POLICY_FILE}.tmp"));
            std::fs::write(&tmp, checkpoint::policy_blob(agent, agent.updates)?)?;
            std::fs::rename(&tmp, ck.join(POLICY_FILE))?;
            if let Some(r) = &replay {
                tgpo_replay::checkpoint::save(r, &ck.join(REPLAY_FILE))?;
            }
            let mut c = sh.counters();
            c.updates = agent.updates;
            rd.save_counters(&c)?;
            info!(updates = agent.updates, seconds = t0.elapsed().as_secs_f64(), "checkpoint");
            Ok(())
        }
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
    let result = trainer.run(&checkpoint_all);
    shared.stop.store(true, Ordering::Relaxed);
    // No more samples will come: close the tables so inserts waiting for the rate limiter
    // return (unacknowledged, so not lost) and actors get to their next report.
    if let Some(r) = &replay {
        r.close();
    }

    // Actors learn of the end from their next report (every ~0.5 s): wait until every actor
    // heard from lately has been told, and local ones have exited, at most 10 s.
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline && shared.actors_not_told(5.0) > 0 {
        std::thread::sleep(Duration::from_millis(20));
    }
    for a in &mut actors {
        while Instant::now() < deadline && a.try_wait()?.is_none() {
            std::thread::sleep(Duration::from_millis(20));
        }
        if a.try_wait()?.is_none() {
            let _ = a.kill();
        }
        let _ = a.wait();
    }
    // Then the final state: the weights as trained, the tables (closed above: an insert still
    // in flight is refused, not half-stored), one checkpoint of all three.
    trainer.publish()?;
    if let Some(i) = ingest.take() {
        i.stop()?;
    }
    checkpoint_all(&mut trainer.agent)?;
    result?;
    let _ = logger.0.join();
    if let Some(v) = logger.1 {
        let _ = v.join();
    }
    let _ = stop_tx.send(true);
    let _ = rt.block_on(async { tokio::time::timeout(Duration::from_secs(3), server).await });
    let c = shared.counters();
    let rows: Vec<usize> = replay.as_ref().map_or(vec![], |r| r.counts().iter().map(|t| t.size).collect());
    println!(
        "{}",
        serde_json::json!({"updates": c.updates, "episodes": c.episodes, "env_steps": c.env_steps,
            "policy_version": c.policy_version, "replay_rows": rows, "seconds": shared.started.elapsed().as_secs_f64()})
    );
    Ok(())
}

/// Progress bar, episode log and figures; with the training-window judge, the best policy.
fn progress_loop(shared: &Shared, run_dir: &RunDir, max_episodes: u64, mut best: Option<best::Best>) {
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
            .expect("a valid template"),
    );
    let mut logged = shared.episodes.load(Ordering::Relaxed);
    let mut last_plot = Instant::now();
    loop {
        let stopping = shared.stopping();
        let eps = std::mem::take(&mut *shared.unlogged.lock().unwrap_or_else(|e| e.into_inner()));
        run_dir.log_episodes(logged, &eps);
        logged += eps.len() as u64;
        let (ups, sps) = shared.rates();
        let j = shared.jump_stats();
        bar.set_message(format!(
            "episodes {} | updates {} ({ups:.0}/s) | env steps/s {sps:.0} | z_i {:.3} x_i {:.3} lift-off {:.0}% | v{}",
            shared.episodes.load(Ordering::Relaxed),
            shared.updates.load(Ordering::Relaxed),
            j.mean_z_i,
            j.mean_x_i,
            100.0 * j.lift_off_rate,
            shared.policy_version()
        ));
        bar.tick();
        match best.as_mut().map(|b| b.offer(shared)) {
            Some(Ok(Some(score))) => {
                info!(score, "best policy so far (checkpoints/{})", best::BEST_POLICY_FILE)
            }
            Some(Err(e)) => warn!("best policy: {e}"),
            _ => {}
        }
        if last_plot.elapsed() > Duration::from_secs(30) || stopping {
            if let Err(e) = run_dir.plot() {
                warn!("plot: {e}");
            }
            last_plot = Instant::now();
        }
        if max_episodes > 0 && shared.episodes.load(Ordering::Relaxed) >= max_episodes {
            shared.stop.store(true, Ordering::Relaxed);
        }
        if stopping {
            bar.finish();
            return;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// A status for people (`learner status`).
pub fn status_text(s: &tgpo_proto::pb::LearnerStatus) -> String {
    use std::fmt::Write;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "updates {} ({:.1}/s) | episodes {} | env steps {} ({:.0}/s) | weights v{} | uptime {:.0} s",
        s.updates, s.updates_per_s, s.episodes, s.env_steps, s.env_steps_per_s, s.policy_version, s.uptime_s
    );
    if let Some(j) = &s.jumps {
        let _ = writeln!(
            o,
            "last {} episodes: z_i {:.3} (max {:.3}) x_i {:.3} | lift-off {:.0}% touched down {:.0}% | return take-off {:.2} flight-landing {:.2}",
            j.episodes,
            j.mean_z_i,
            j.max_z_i,
            j.mean_x_i,
            100.0 * j.lift_off_rate,
            100.0 * j.landed_rate,
            j.mean_return_take_off,
            j.mean_return_flight_landing
        );
    }
    let _ = writeln!(
        o,
        "alpha take-off {:.4} flight-landing {:.4} | r_c {:.4} | mean policy lag {:.0} updates",
        s.alpha_take_off, s.alpha_flight_landing, s.curiosity_reward, s.mean_policy_lag_updates
    );
    if let Some(r) = &s.replay {
        for t in &r.tables {
            let _ = writeln!(
                o,
                "replay {}: {} rows, {} inserted, {} sampled",
                t.name, t.size, t.inserted, t.sampled
            );
        }
    }
    for a in &s.actors {
        let _ = writeln!(
            o,
            "actor {} {}:{} {} acting v{} (lag {} updates) episodes {} heartbeat {:.1} s ago",
            a.actor_id,
            a.hostname,
            a.pid,
            a.transport,
            a.acting_version,
            a.policy_lag_updates,
            a.episodes,
            a.seconds_since_heartbeat
        );
    }
    o
}
