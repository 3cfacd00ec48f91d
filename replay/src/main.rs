//! `replay`: the standalone replay server, and its benchmark.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::{Parser, Subcommand};
use tgpo_replay::bench::BenchOptions;
use tgpo_replay::publish::{publish_grpc, publish_shm, PublishOptions};
use tgpo_replay::shm::ShmIngest;
use tgpo_replay::{checkpoint, grpc, Replay, ReplayConfig};
use tracing::{info, warn};

#[derive(Parser)]
#[command(version, about = "tgpo replay server: phase tables fed over shared memory and gRPC")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Serve the tables until SIGINT/SIGTERM (then checkpoint, if a file is configured).
    Serve {
        /// A tgpo config file; its `[replay]` table is read (defaults without one).
        #[arg(long)]
        config: Option<PathBuf>,
        /// gRPC address (overrides `replay.addr`); port 0 picks a free port.
        #[arg(long)]
        addr: Option<String>,
        /// iceoryx2 service name (overrides `replay.shm_service`).
        #[arg(long)]
        shm_service: Option<String>,
        /// Checkpoint file (overrides `replay.checkpoint`).
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// Do not subscribe over shared memory (gRPC only).
        #[arg(long)]
        no_shm: bool,
        /// Serve a non-loopback address without a token (anyone who reaches it may insert,
        /// sample and checkpoint).
        #[arg(long)]
        insecure: bool,
    },
    /// Print one JSON line about a checkpoint file: each table's rows and counters, and the
    /// rows of each actor (what a cluster's accounting compares with actors' acknowledgements).
    Inspect {
        #[arg(long)]
        checkpoint: PathBuf,
    },
    /// Exit 0 if a replay server answers grpc.health.v1 SERVING (container health checks).
    Health {
        #[arg(long, default_value = "http://127.0.0.1:50052")]
        addr: String,
        #[arg(long, default_value = "")]
        service: String,
    },
    /// Send synthetic transitions to a replay server; prints one JSON line of what was sent.
    /// Token and TLS from the environment (TGPO_TOKEN, TGPO_TLS_CA, ...).
    Publish {
        /// `shm` (iceoryx2, same host) or `grpc`.
        #[arg(long, default_value = "grpc")]
        transport: tgpo_proto::transport::Transport,
        /// gRPC URL (e.g. http://127.0.0.1:50052) or iceoryx2 service name.
        #[arg(long)]
        target: String,
        #[arg(long, default_value_t = 0)]
        actor_id: u32,
        #[arg(long, default_value_t = 10)]
        batches: usize,
        #[arg(long, default_value_t = 1024)]
        batch: usize,
        /// Make every Nth row invalid (0: none).
        #[arg(long, default_value_t = 0)]
        bad_every: usize,
    },
    /// Print one JSON line: ingest rates (iceoryx2, gRPC; 1 and 8 publishers), sampling, memory.
    Bench {
        #[arg(long, default_value_t = 5)]
        runs: usize,
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        #[arg(long, default_value_t = 1024)]
        batch: usize,
    },
}

fn main() -> anyhow::Result<()> {
    tgpo_proto::host::init_logging();
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    match Cli::parse().command {
        Command::Bench { runs, seconds, batch } => {
            anyhow::ensure!(
                runs > 0 && seconds > 0.0 && batch > 0,
                "runs, seconds and batch must be positive"
            );
            let line = tgpo_replay::bench::run(&BenchOptions { runs, seconds, batch })?;
            println!("{line}");
            Ok(())
        }
        Command::Health { addr, service } => tgpo_proto::net::health_command(&addr, &service),
        Command::Inspect { checkpoint } => {
            let (tables, _) = checkpoint::load(&checkpoint)?;
            let mut per_actor = std::collections::BTreeMap::<u32, u64>::new();
            let mut out = Vec::new();
            for t in &tables {
                for r in &t.rows {
                    *per_actor.entry(r.actor_id).or_default() += 1;
                }
                out.push(serde_json::json!({"name": t.name, "rows": t.rows.len(),
                    "inserted": t.counts.inserted, "evicted": t.counts.evicted}));
            }
            let per_actor: serde_json::Map<String, serde_json::Value> =
                per_actor.into_iter().map(|(k, v)| (k.to_string(), v.into())).collect();
            println!("{}", serde_json::json!({"tables": out, "rows_per_actor": per_actor}));
            Ok(())
        }
        Command::Publish { transport, target, actor_id, batches, batch, bad_every } => {
            let o = PublishOptions { actor_id, batches, batch, bad_every };
            use tgpo_proto::transport::Transport;
            let rep = match transport {
                Transport::Shm => publish_shm(&target, &o)?,
                Transport::Grpc => tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()?
                    .block_on(publish_grpc(
                        &target,
                        &tgpo_proto::net::ClientCreds::from_env().map_err(anyhow::Error::msg)?,
                        &o,
                    ))?,
                other => anyhow::bail!("--transport {other}: expected shm or grpc"),
            };
            println!("{}", serde_json::to_string(&rep)?);
            Ok(())
        }
        Command::Serve { config, addr, shm_service, checkpoint, no_shm, insecure } => {
            let (mut cfg, security) = match &config {
                Some(p) => {
                    let c = tgpo_proto::config::Config::load(p)?;
                    (c.replay, c.security)
                }
                None => (ReplayConfig::default(), Default::default()),
            };
            if let Some(a) = addr {
                cfg.addr = a;
            }
            if let Some(s) = shm_service {
                cfg.shm_service = s;
            }
            if checkpoint.is_some() {
                cfg.checkpoint = checkpoint;
            }
            cfg.validate().map_err(|e| anyhow::anyhow!("replay config: `{}`: {}", e.key, e.reason))?;
            serve(cfg, &security, insecure, !no_shm, tgpo_proto::host::cancel_on_signal()?)
        }
    }
}

/// Serves until `cancel` (SIGINT/SIGTERM), then checkpoints.
fn serve(
    cfg: ReplayConfig,
    security: &tgpo_proto::config::SecurityConfig,
    insecure: bool,
    shm: bool,
    cancel: tokio_util::sync::CancellationToken,
) -> anyhow::Result<()> {
    // One replay per checkpoint file, held for the process's life (`PATH.lock`).
    let _lock = cfg.checkpoint.as_deref().map(lock_checkpoint).transpose()?;
    let replay = Arc::new(Replay::new(cfg.clone())?);
    if let Some(path) = cfg.checkpoint.as_ref().filter(|p| p.exists()) {
        let digest = checkpoint::restore(&replay, path)?;
        let [a, b] = replay.counts();
        info!(path = %path.display(), digest = format!("{digest:08x}"), take_off = a.size, flight_landing = b.size, "restored");
    }
    let ingest = if shm { Some(ShmIngest::spawn(replay.clone(), &cfg.shm_service)?) } else { None };
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(&cfg.addr)
            .await
            .with_context(|| format!("binding {}", cfg.addr))?;
        let addr = listener.local_addr()?;
        let sec = server_security(security, addr, insecure)?;
        // One line on stdout for scripts and tests: where to connect.
        println!(
            "replay listening on {addr} (shm service {:?}, {}, token {})",
            if shm { cfg.shm_service.as_str() } else { "off" },
            if sec.tls.is_some() { "TLS" } else { "plaintext" },
            if sec.guard.requires_token() { "required" } else { "off" },
        );
        info!(%addr, shm, capacity = cfg.capacity, "serving");
        if let (Some(path), true) = (cfg.checkpoint.clone(), cfg.checkpoint_every_s > 0.0) {
            spawn_checkpoints(replay.clone(), path, Duration::from_secs_f64(cfg.checkpoint_every_s));
        }
        let server = grpc::serve(replay.clone(), sec, listener, cancel.clone().cancelled_owned());
        tokio::select! {
            r = server => r,
            _ = async {
                cancel.cancelled().await;
                // Graceful: open calls may finish; a client that keeps its connection open
                // does not keep the server (and its final checkpoint) waiting.
                tokio::time::sleep(SHUTDOWN_GRACE).await;
            } => {
                warn!("connections still open {SHUTDOWN_GRACE:?} after the signal; stopping anyway");
                Ok(())
            }
        }
    })?;
    info!("shutting down");
    replay.close();
    if let Some(i) = ingest {
        i.stop()?;
    }
    if let Some(path) = &cfg.checkpoint {
        let i = checkpoint::save(&replay, path)?;
        info!(path = %path.display(), bytes = i.bytes, "final checkpoint");
    }
    Ok(())
}

fn lock_checkpoint(p: &std::path::Path) -> anyhow::Result<tgpo_proto::fsx::ExclusiveLock> {
    let what = format!("replay checkpoint {}", p.display());
    tgpo_proto::fsx::ExclusiveLock::take(&tgpo_proto::fsx::ExclusiveLock::beside(p), &what, "another replay")
        .map_err(anyhow::Error::msg)
}

/// The server's security: its connections and a reserve within RLIMIT_NOFILE (raised to its
/// hard limit), tokens and TLS, and the identity key actor credentials are checked with.
fn server_security(
    security: &tgpo_proto::config::SecurityConfig,
    addr: std::net::SocketAddr,
    insecure: bool,
) -> anyhow::Result<tgpo_proto::net::ServerSecurity> {
    let mut security = security.clone();
    let nofile = tgpo_proto::listen::raise_nofile();
    tgpo_proto::listen::fit_descriptors(&mut security, 0, tgpo_proto::listen::FD_RESERVE, nofile)
        .map_err(|e| anyhow::anyhow!("replay {addr}: {e}"))?;
    let mut sec = tgpo_proto::net::ServerSecurity::new(&security, addr, insecure)
        .map_err(|e| anyhow::anyhow!("replay {addr}: {e}"))?;
    // Actor credentials are checked with the key the learner derives from the admin token
    // (docs/SECURITY.md "Identity"); without one, inserts are bound to no actor here.
    match sec.guard.shared_identity() {
        Some(key) => sec.guard = sec.guard.clone().with_identity(key),
        None if sec.guard.requires_token() => warn!(
            "no admin token: inserts are not checked against actor credentials (set security.admin_token_file)"
        ),
        None => {}
    }
    Ok(sec)
}

/// A checkpoint of the tables every `every`, off the async threads.
fn spawn_checkpoints(replay: Arc<Replay>, path: std::path::PathBuf, every: Duration) {
    tokio::spawn(async move {
        let mut tick = tokio::time::interval(every);
        tick.tick().await;
        loop {
            tick.tick().await;
            let (r, p) = (replay.clone(), path.clone());
            match tokio::task::spawn_blocking(move || checkpoint::save(&r, &p)).await {
                Ok(Ok(i)) => info!(bytes = i.bytes, seconds = i.seconds, "checkpoint"),
                Ok(Err(e)) => warn!("checkpoint failed: {e}"),
                Err(e) => warn!("checkpoint task: {e}"),
            }
        }
    });
}

/// How long open connections may finish after SIGINT/SIGTERM.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(3);
