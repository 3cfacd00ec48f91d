//! The `learner` binary.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};

use tgpo_learner::config::LearnerConfig;

// The allocator is the largest single lever on candle's CPU speed (candle-cpu-notes.md).
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[derive(Parser)]
#[command(name = "learner", version, about = "tgpo learner: two-phase SAC with curiosity")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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
/// in our own kernels (on rayon's pool) one thread is fastest (measured: README). A value the
/// user set is kept.
fn default_threads() {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
}

fn main() -> anyhow::Result<()> {
    default_threads();
    match Cli::parse().command {
        Command::Bench { config, paper, seconds, warmup } => {
            let cfg = match (config, paper) {
                (Some(p), _) => LearnerConfig::load(&p)?,
                (None, true) => LearnerConfig::paper(),
                (None, false) => LearnerConfig::default(),
            };
            let report = tgpo_learner::bench::run(&cfg, seconds, warmup)?;
            println!("{}", serde_json::to_string(&report).context("serializing the report")?);
        }
    }
    Ok(())
}
