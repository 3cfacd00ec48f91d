//! The `actor` binary.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand};

use tgpo_actor::role::train::ActorOptions;
use tgpo_actor::sim::robot::RobotModel;
use tgpo_proto::config::Config;

#[derive(Parser)]
#[command(name = "actor", version, about = "tgpo actor: simulated Aliengo jump episodes")]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The learner's gRPC address, e.g. http://127.0.0.1:50051: run episodes for it.
    #[arg(long)]
    learner_addr: Option<String>,
    /// Environments this actor steps (in turn, on one core).
    #[arg(long, default_value_t = 1)]
    envs: usize,
    /// How transitions reach the replay.
    /// auto (shared memory when the replay is on this host), shm or grpc.
    #[arg(long, default_value = "auto")]
    transport: tgpo_proto::transport::Transport,
    /// Stop after this many episodes (0: when the learner ends the run).
    #[arg(long, default_value_t = 0)]
    max_episodes: u64,
    /// Be the run's evaluator: validate each new policy with mean-action test jumps and report
    /// the scores, instead of training episodes.
    #[arg(long)]
    evaluator: bool,
    /// Be this host's weights relay: follow the learner's weights with one stream and publish
    /// them on the host's shared memory for its actors started with `--weights host`.
    #[arg(long, conflicts_with = "evaluator")]
    relay: bool,
    /// Where a training actor's weights come from: auto (the learner's shared memory on its
    /// host, else a stream of its own), stream, or host (the host's shared memory: the
    /// learner's, or the host's relay's).
    #[arg(long, env = "TGPO_WEIGHTS", default_value = "auto")]
    weights: tgpo_actor::role::weights::WeightsFrom,
    /// File holding the cluster token (or give the token itself in TGPO_TOKEN).
    #[arg(long, env = "TGPO_TOKEN_FILE")]
    token_file: Option<PathBuf>,
    /// CA certificate (PEM) to trust for https:// learner and replay URLs.
    #[arg(long, env = "TGPO_TLS_CA")]
    tls_ca: Option<PathBuf>,
    /// Client certificate and key (PEM) for servers that require mutual TLS.
    #[arg(long, env = "TGPO_TLS_CERT")]
    tls_cert: Option<PathBuf>,
    #[arg(long, env = "TGPO_TLS_KEY")]
    tls_key: Option<PathBuf>,
    /// The name the servers' certificates carry, when it is not the URL's host.
    #[arg(long, env = "TGPO_TLS_DOMAIN")]
    tls_domain: Option<String>,
    /// Collect for these targets instead of the run's ranges (a target-conditioned run, docs/METHOD.md
    /// §10): `X,Z` in metres, each a value or a range `LOW:HIGH` (e.g. 0.4,0.4 or 0.1:0.5,0.3).
    #[arg(long, env = "TGPO_TARGET", value_name = "X,Z", value_parser = tgpo_proto::config::parse_targets)]
    target: Option<[[f32; 2]; 2]>,
    /// Stop, as on SIGTERM, when the process that started this one exits (the learner passes
    /// it to its local actors, so that a learner killed outright leaves no actor behind).
    #[arg(long)]
    exit_with_parent: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Environment speed on one core under random actions: one JSON line.
    Bench {
        /// Environment config (TOML); the built-in defaults when omitted.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Wall-clock seconds to run.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Test jumps of a trained policy (mean action, seeded resets): Table 3 as Markdown and
    /// JSON, COM trajectories, pitch and frames as SVG in --out; the JSON summary on stdout.
    Eval {
        /// A weights file (e.g. runs/NAME/checkpoints/policy.safetensors).
        #[arg(long)]
        checkpoint: PathBuf,
        /// Environment config; default: the run's config.toml next to checkpoints/, else built-in.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value_t = 50)]
        jumps: usize,
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
        #[arg(long, default_value = "runs/eval")]
        out: PathBuf,
        /// Test jumps under a perturbation of `[perturb]` (or `all`) at the ends and middle of
        /// its range, --jumps per level: perturb.md, perturb.json, perturb.svg in --out.
        #[arg(long, value_name = "NAME|all")]
        perturb: Option<String>,
        /// Also draw the first test jump in 3D: jump.gif (animated, three-quarter view) and
        /// jump.png (its highest moment) in --out.
        #[arg(long, conflicts_with = "perturb")]
        gif: bool,
        /// The target of every test jump, `X,Z` in metres (default: the config's `task.x_d`,
        /// `task.z_d`, or targets drawn from its ranges when it is target-conditioned).
        #[arg(long, value_name = "X,Z", value_parser = parse_point)]
        target: Option<[f32; 2]>,
        /// Command the policy over an N × N grid of the config's target range (task.x_d_range ×
        /// task.z_d_range), --jumps per target: grid.md, grid.json, grid.svg in --out.
        #[arg(long, value_name = "N", conflicts_with_all = ["perturb", "gif", "target"])]
        grid: Option<usize>,
    },
    /// Serve the dashboard's 3D player for test jumps of a saved policy (no training) on
    /// http://ADDR/.
    View {
        /// A weights file (e.g. assets/policies/default.safetensors).
        #[arg(long)]
        checkpoint: PathBuf,
        /// Environment config; default: the run's config.toml next to checkpoints/, else built-in.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value = "127.0.0.1:8081")]
        addr: String,
        /// The first test jump's seed ("another test jump" takes the next).
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
    },
    /// Write both phases' policies of a weights file as ONNX graphs (take_off.onnx,
    /// flight_landing.onnx: observations in physical units → tanh-squashed mean action), with
    /// the action mapping and phase switch (policy.json) and one test jump (jump.json).
    ExportOnnx {
        /// A weights file (RUN/checkpoints/policy.safetensors, assets/policies/*.safetensors).
        #[arg(long)]
        checkpoint: PathBuf,
        /// The config (action mapping, robot); default: the run's config.toml, else the defaults.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// One evaluation episode of the hand-written open-loop jump: its summary as JSON.
    Scripted {
        /// Environment config (TOML); the built-in defaults when omitted.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

/// `X,Z`: one target.
fn parse_point(s: &str) -> Result<[f32; 2], String> {
    match tgpo_proto::config::parse_targets(s)? {
        [[x, x1], [z, z1]] if x == x1 && z == z1 => Ok([x, z]),
        _ => Err(format!("target {s:?}: one point X,Z, not a range")),
    }
}

fn load_config(path: Option<&PathBuf>) -> anyhow::Result<Config> {
    Ok(match path {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    })
}

/// `actor eval --grid N`: the policy commanded over an N × N grid of targets.
fn eval_grid(opts: &tgpo_actor::tools::eval::EvalOptions, n: usize) -> anyhow::Result<()> {
    let (policies, cfg) = tgpo_actor::tools::eval::load(opts)?;
    let bar = indicatif::ProgressBar::new((n * n) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} targets, {elapsed} ({eta} left)")
            .context("progress template")?,
    );
    let r = tgpo_actor::tools::grid::run(&policies, &cfg, n, opts.jumps, opts.seed, &|done, _| {
        bar.set_position(done as u64)
    })?;
    bar.finish_and_clear();
    tgpo_actor::tools::grid::write(&r, &opts.out)?;
    println!(
        "{}",
        serde_json::json!({"mean_abs_error_x_m": r.mean_abs_error_x_m, "mean_abs_error_z_m": r.mean_abs_error_z_m,
            "success_rate": r.success_rate, "targets": r.targets.len(), "jumps_per_target": opts.jumps,
            "policy_version": r.policy_version, "out": opts.out.display().to_string()})
    );
    Ok(())
}

/// `actor eval --perturb NAME|all`: test jumps at the ends and middle of each perturbation.
fn eval_perturb(opts: &tgpo_actor::tools::eval::EvalOptions, which: &str) -> anyhow::Result<()> {
    let (policies, cfg) = tgpo_actor::tools::eval::load(opts)?;
    let bar = indicatif::ProgressBar::new_spinner();
    let progress = |what: &str| {
        bar.set_message(what.to_string());
        bar.tick();
    };
    let r = tgpo_actor::tools::perturb_eval::run(&policies, &cfg, which, opts.jumps, opts.seed, &progress)?;
    bar.finish_and_clear();
    tgpo_actor::tools::perturb_eval::write(&r, &opts.out)?;
    let summary: serde_json::Map<String, serde_json::Value> = r
        .perturbations
        .iter()
        .map(|(k, v)| (k.clone(), serde_json::json!(v.iter().map(|l| l.success_rate).collect::<Vec<_>>())))
        .collect();
    println!(
        "{}",
        serde_json::json!({"success_rate": r.success_rate, "mean_displacement_m": r.mean_displacement_m,
            "mean_height_m": r.mean_height_m, "nominal_success_rate": r.nominal.success_rate,
            "perturbations": summary, "out": opts.out.display().to_string()})
    );
    Ok(())
}

/// `actor eval`: Table 3 and the figures of --jumps test jumps.
fn eval_jumps(opts: &tgpo_actor::tools::eval::EvalOptions) -> anyhow::Result<()> {
    let (r, rec, cfg) = tgpo_actor::tools::eval::run(opts)?;
    if opts.gif {
        tgpo_actor::tools::render::write_gif(&rec.moments, &cfg, &opts.out)?;
    }
    println!(
        "{}",
        serde_json::json!({"mean_displacement_m": r.mean_displacement_m, "mean_height_m": r.mean_height_m,
            "success_rate": r.success_rate, "jumps": r.jumps.len(), "policy_version": r.policy_version,
            "out": opts.out.display().to_string()})
    );
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let mut cli = Cli::parse();
    match cli.command.take() {
        Some(command) => run_command(command),
        None => run_role(cli),
    }
}

/// No subcommand: run episodes for a learner, as a training actor or its evaluator.
fn run_role(cli: Cli) -> anyhow::Result<()> {
    tgpo_proto::host::init_logging();
    let Some(learner_addr) = cli.learner_addr else {
        anyhow::bail!("give --learner-addr URL (run episodes for a learner) or a subcommand; see --help")
    };
    let creds = tgpo_proto::net::ClientCreds::from_files(
        cli.token_file.as_deref(),
        cli.tls_ca.as_deref(),
        cli.tls_cert.as_deref(),
        cli.tls_key.as_deref(),
        cli.tls_domain.as_deref(),
    )
    .map_err(anyhow::Error::msg)?;
    let cancel = tgpo_proto::host::cancel_on_signal()?;
    if cli.exit_with_parent {
        tgpo_proto::host::cancel_when_parent_exits(cancel.clone())?;
    }
    if cli.evaluator {
        // An evaluator registers with the evaluator token (TGPO_EVALUATOR_TOKEN, or a
        // --token-file holding it): the cluster token does not make one.
        let creds = creds.as_evaluator().map_err(anyhow::Error::msg)?;
        return tgpo_actor::role::evaluator::run(&learner_addr, creds, cancel);
    }
    if cli.relay {
        return tgpo_actor::role::relay::run(&learner_addr, creds, cancel);
    }
    let opts = ActorOptions {
        learner_addr,
        envs: cli.envs,
        transport: cli.transport,
        max_episodes: cli.max_episodes,
        creds,
        targets: cli.target,
        weights: cli.weights,
    };
    tgpo_actor::role::train::run(opts, cancel)
}

/// The offline subcommands.
fn run_command(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Bench { config, seconds, seed } => {
            let cfg = load_config(config.as_ref())?;
            let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
            let report = tgpo_actor::tools::bench::run(&cfg, model, seconds, seed);
            println!("{}", serde_json::to_string(&report).context("serializing the report")?);
        }
        Command::Eval { checkpoint, config, jumps, seed, out, perturb, gif, target, grid } => {
            // clap keeps --grid, --perturb, --gif and --target from conflicting combinations.
            let opts =
                tgpo_actor::tools::eval::EvalOptions { checkpoint, config, jumps, seed, out, gif, target };
            match (grid, perturb) {
                (Some(n), _) => eval_grid(&opts, n)?,
                (None, Some(which)) => eval_perturb(&opts, &which)?,
                (None, None) => eval_jumps(&opts)?,
            }
        }
        Command::View { checkpoint, config, addr, seed } => {
            let opts = tgpo_actor::tools::eval::EvalOptions {
                checkpoint: checkpoint.clone(),
                config,
                jumps: 1,
                seed,
                out: PathBuf::new(),
                gif: false,
                target: None,
            };
            let (policies, cfg) = tgpo_actor::tools::eval::load(&opts)?;
            tgpo_actor::tools::view::serve(policies, cfg, checkpoint.display().to_string(), &addr, seed)?;
        }
        Command::ExportOnnx { checkpoint, config, out } => {
            let cfg = tgpo_proto::run_paths::config_for(&checkpoint, config.as_deref())?;
            let e = tgpo_actor::tools::onnx::export(&checkpoint, &cfg, &out)?;
            for f in &e.files {
                println!("{}", f.display());
            }
            println!("policy version {}; jump.json: {} steps", e.version, e.jump_steps);
        }
        Command::Scripted { config, seed } => {
            let cfg = load_config(config.as_ref())?;
            let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
            let mut env = tgpo_actor::task::env::JumpEnv::new(&cfg, model, true);
            env.reset(seed);
            let episode = tgpo_actor::task::scripted::run(&mut env, |_, _| {});
            println!("{}", serde_json::to_string(&episode.summary).context("serializing the summary")?);
        }
    }
    Ok(())
}
