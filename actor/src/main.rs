//! The `actor` binary.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use clap::{Parser, Subcommand};

use tgpo_actor::config::EnvConfig;
use tgpo_actor::robot::RobotModel;

#[derive(Parser)]
#[command(name = "actor", version, about = "tgpo actor: simulated Aliengo jump episodes")]
struct Cli {
    #[command(subcommand)]
    command: Command,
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
    /// One evaluation episode of the hand-written open-loop jump: its summary as JSON.
    Scripted {
        /// Environment config (TOML); the built-in defaults when omitted.
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
}

fn load_config(path: Option<&PathBuf>) -> anyhow::Result<EnvConfig> {
    Ok(match path {
        Some(p) => EnvConfig::load(p)?,
        None => EnvConfig::default(),
    })
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Bench { config, seconds, seed } => {
            let cfg = load_config(config.as_ref())?;
            let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
            let report = tgpo_actor::bench::run(&cfg, model, seconds, seed);
            println!("{}", serde_json::to_string(&report).context("serializing the report")?);
        }
        Command::Scripted { config, seed } => {
            let cfg = load_config(config.as_ref())?;
            let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
            let mut env = tgpo_actor::env::JumpEnv::new(&cfg, model, true);
            env.reset(seed);
            let episode = tgpo_actor::scripted::run(&mut env, |_, _| {});
            println!("{}", serde_json::to_string(&episode.summary).context("serializing the summary")?);
        }
    }
    Ok(())
}
