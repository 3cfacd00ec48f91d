//! The `learner` binary.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};

use tgpo_learner::service::{self, run_dir::RunPaths};
use tgpo_proto::config::Config;

// The allocator is the largest single lever on candle's CPU speed (docs/BENCHMARKS.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(name = "learner", version, about = "tgpo learner: two-phase SAC with curiosity")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The run's config file (TOML): environment, reward, networks, training, replay.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Start this many actor processes on this host (shared memory).
    #[arg(long, default_value_t = 0)]
    local_actors: usize,
    /// Run folder: config copy, checkpoints, logs, figures. Default: a new folder
    /// runs/<config name>-s<seed>-<UTC time>; a folder that holds anything is refused unless
    /// --resume.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Continue the run in --run-dir from its newest complete checkpoint set (networks,
    /// replay, counters).
    #[arg(long)]
    resume: bool,
    /// --resume if --run-dir holds a complete checkpoint set, else start the run there (for
    /// a service that is restarted with the same command line, e.g. a compose learner).
    #[arg(long, conflicts_with = "resume")]
    resume_or_start: bool,
    /// With --resume (or --resume-or-start): continue a folder that lacks run.json under a
    /// new run id, actor ids from 0 (refused without it: the run's id and ids are unknown).
    #[arg(long)]
    new_run_id: bool,
    /// Override `[training] seed` (written into the run's config.toml).
    #[arg(long)]
    seed: Option<u64>,
    /// Override `[training] metrics_addr` ("" = off; port 0 picks a free port), so that runs
    /// can share a host.
    #[arg(long)]
    metrics_addr: Option<String>,
    /// Override `[training] web_addr`, the live dashboard ("" = off; port 0 picks a free port).
    #[arg(long)]
    web_addr: Option<String>,
    /// Override `[training] max_updates`.
    #[arg(long)]
    max_updates: Option<u64>,
    /// Override `[training] max_episodes`.
    #[arg(long)]
    max_episodes: Option<u64>,
    /// Override `[training] addr` (port 0 picks a free port).
    #[arg(long)]
    addr: Option<String>,
    /// Transport of the local actors: auto, shm or grpc.
    #[arg(long, default_value = "shm")]
    actor_transport: tgpo_proto::transport::Transport,
    /// Serve a non-loopback address without a token: anyone who reaches the port may
    /// register, insert, sample and stop the run.
    #[arg(long)]
    insecure: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Write the policies of an agent checkpoint as a weights file for `actor eval`.
    ExportPolicy {
        /// An agent checkpoint (RUN/checkpoints/latest/agent.safetensors).
        #[arg(long)]
        checkpoint: PathBuf,
        /// The run's config (network shapes); default: config.toml next to checkpoints/.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Redraw a run folder's training figures from its logs (curves, curiosity, scatter, losses).
    Plot {
        #[arg(long)]
        run_dir: PathBuf,
    },
    /// Train variants of a config with the same seed and budget, evaluate each, and plot their
    /// take-off returns together (Fig. 11). Variants: full, no_tg, no_icm, no_both, the §6A
    /// repairs switched off (paper_pos, paper_lambda, paper_traj, paper_lift_off, paper_actions,
    /// paper_pitch, paper_deadlines, paper_landing, paper_sac, paper_critic, paper_returns,
    /// paper_settle) or all of them (paper), aim_past (r_pos charging an overshoot half a
    /// shortfall), or NAME=FILE.
    Ablate {
        #[arg(long, default_value = "assets/configs/default.toml")]
        config: PathBuf,
        #[arg(long, value_delimiter = ',', default_value = "full,no_tg,no_icm,no_both")]
        variants: Vec<String>,
        #[arg(long, default_value = "runs/ablation")]
        out: PathBuf,
        /// Training episodes per variant.
        #[arg(long, default_value_t = 2000)]
        max_episodes: u64,
        #[arg(long, default_value_t = 2)]
        local_actors: usize,
        /// Evaluation jumps per variant.
        #[arg(long, default_value_t = 50)]
        jumps: usize,
        /// Train each variant with these seeds (`training.seed`), e.g. 0,1,2,3,4: per-seed
        /// tables (seeds.csv) and the interquartile mean with its 95 % bootstrap interval.
        #[arg(long, value_delimiter = ',')]
        seeds: Vec<u64>,
        /// Judge the runs' validations again with this judge (bar_first, target_first, score)
        /// and test its picks instead of the kept policies (runs trained by ablate keep every
        /// policy that passed the bar): OUT/ablation-judge-NAME.md, seeds-judge-NAME.csv/json.
        #[arg(long)]
        judge: Option<tgpo_proto::config::Judge>,
    },
    /// Print a running learner's status (gRPC `tgpo.v1.Learner/Status`). Token and TLS from
    /// the environment: TGPO_TOKEN (or TGPO_TOKEN_FILE), TGPO_TLS_CA, TGPO_TLS_CERT/KEY.
    Status {
        #[arg(long, default_value = "http://127.0.0.1:50051")]
        addr: String,
        /// Every field of the status message (debug form) instead of a summary.
        #[arg(long)]
        raw: bool,
    },
    /// End a running learner's run as SIGTERM does (gRPC `tgpo.v1.Learner/Stop`, an admin
    /// call: the admin token in TGPO_TOKEN or TGPO_TOKEN_FILE; TLS from TGPO_TLS_*).
    Stop {
        #[arg(long, default_value = "http://127.0.0.1:50051")]
        addr: String,
    },
    /// Exit 0 if a learner answers grpc.health.v1 SERVING (container health checks).
    Health {
        #[arg(long, default_value = "http://127.0.0.1:50051")]
        addr: String,
        /// "" = the process; "tgpo.v1.Learner" = training can go on (NOT_SERVING while a
        /// standalone replay is away or the run is ending).
        #[arg(long, default_value = "")]
        service: String,
    },
    /// Combined updates per second (both SAC phases + ICM) on random data: one JSON line.
    Bench {
        /// Config (TOML; its [sac] and [icm] tables); the built-in default when omitted.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Use the paper's sizes (3 × 512, batch 1024) instead of a file.
        #[arg(long, conflicts_with = "config")]
        paper: bool,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[arg(long, default_value_t = 2)]
        warmup: usize,
    },
}

/// candle's element-wise thread pool spin-waits between ops; with the heavy element-wise work
/// in our own kernels (on rayon's pool) one thread is fastest (docs/BENCHMARKS.md). A value the
/// user set is kept.
fn default_threads() {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
}

/// `learner --config FILE`: the training service.
fn train(cli: Cli) -> anyhow::Result<()> {
    tgpo_proto::host::init_logging();
    let Some(config) = cli.config else {
        anyhow::bail!("give --config FILE (e.g. assets/configs/default.toml) or a subcommand; see --help")
    };
    anyhow::ensure!(
        !(cli.resume || cli.resume_or_start) || cli.run_dir.is_some(),
        "--resume and --resume-or-start need --run-dir DIR (the run to continue)"
    );
    anyhow::ensure!(
        !cli.new_run_id || cli.resume || cli.resume_or_start,
        "--new-run-id goes with --resume or --resume-or-start"
    );
    let cancel = tgpo_proto::host::cancel_on_signal()?;
    let options = service::RunOptions {
        config,
        local_actors: cli.local_actors,
        run_dir: cli.run_dir,
        resume: cli.resume,
        new_run_id: cli.new_run_id,
        resume_or_start: cli.resume_or_start,
        max_updates: cli.max_updates,
        max_episodes: cli.max_episodes,
        seed: cli.seed,
        metrics_addr: cli.metrics_addr,
        web_addr: cli.web_addr,
        addr: cli.addr,
        actor_transport: cli.actor_transport,
        insecure: cli.insecure,
    };
    service::run(options, cancel)
}

fn main() -> anyhow::Result<()> {
    default_threads();
    let mut cli = Cli::parse();
    let Some(command) = cli.command.take() else {
        return train(cli);
    };
    match command {
        Command::ExportPolicy { checkpoint, config, out } => {
            let cfg = tgpo_proto::run_paths::config_for(&checkpoint, config.as_deref())?;
            let mut agent = tgpo_learner::algo::agent::Agent::new(&cfg, 0)?;
            tgpo_learner::algo::checkpoint::load(&mut agent, &checkpoint)?;
            tgpo_proto::fsx::write_atomic(
                &out,
                &tgpo_learner::algo::checkpoint::policy_blob(&agent, agent.updates, 0, "")?,
            )?;
            println!("{} (version {})", out.display(), agent.updates);
        }
        Command::Plot { run_dir } => {
            tgpo_learner::tools::plots::draw_run(&RunPaths::new(&run_dir))?;
            println!("{}", run_dir.display());
        }
        Command::Ablate { config, variants, out, max_episodes, local_actors, jumps, seeds, judge } => {
            tgpo_learner::tools::ablate::run(&tgpo_learner::tools::ablate::AblateOptions {
                config,
                variants,
                out,
                max_episodes,
                local_actors,
                jumps,
                seeds,
                judge,
            })?;
        }
        Command::Status { addr, raw } => {
            let s = learner_call(&addr, |mut c| async move {
                tgpo_proto::net::call(c.status(tgpo_proto::pb::LearnerStatusRequest {})).await
            })?;
            if raw {
                println!("{s:?}");
            } else {
                print!("{}", service::status_text(&s));
            }
        }
        Command::Stop { addr } => {
            let r = learner_call(&addr, |mut c| async move {
                tgpo_proto::net::call(c.stop(tgpo_proto::pb::StopRequest {})).await
            })?;
            println!("{}", if r.already { "the run was already stopping" } else { "stopping" });
        }
        Command::Health { addr, service } => tgpo_proto::net::health_command(&addr, &service),
        Command::Bench { config, paper, seconds, warmup } => {
            let cfg = match (config, paper) {
                (Some(p), _) => Config::load(&p)?,
                (None, true) => Config::paper(),
                (None, false) => Config::default(),
            };
            let report = tgpo_learner::tools::bench::run(&cfg, seconds, warmup)?;
            println!("{}", serde_json::to_string(&report).context("serializing the report")?);
        }
    }
    Ok(())
}

/// One call to the learner at `addr`, token and TLS from the environment (`learner status`,
/// `learner stop`).
fn learner_call<T, F, Fut>(addr: &str, f: F) -> anyhow::Result<T>
where
    F: FnOnce(tgpo_proto::pb::learner_client::LearnerClient<tgpo_proto::net::AuthChannel>) -> Fut,
    Fut: std::future::Future<Output = Result<T, tonic::Status>>,
{
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let creds = tgpo_proto::net::ClientCreds::from_env().map_err(anyhow::Error::msg)?;
    rt.block_on(async {
        let ch = tgpo_proto::net::connect(addr, &creds).await?;
        f(tgpo_proto::pb::learner_client::LearnerClient::new(ch).max_decoding_message_size(1 << 30)).await
    })
    .map_err(|s| anyhow::anyhow!("{addr}: {}", s.message()))
}
