//! Checkpoint sets of the whole run (docs/DESIGN.md "Faults"): written as a unit, and read back
//! to resume.

use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use tgpo_proto::config::Config;
use tgpo_replay::Replay;
use tracing::info;

use super::state::{RunCounters, Shared};
use crate::algo::agent::Agent;
use crate::algo::checkpoint;
use crate::service::checkpoint_set::SetWriter;
use crate::service::run_dir::{RunDir, SetPaths};

/// Writes one checkpoint set (`crate::service::checkpoint_set`): the agent, the policies alone (for
/// `actor eval`), the embedded replay's tables and the counters; returns its folder's name.
pub(crate) fn checkpoint_all(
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
    let blob = checkpoint::policy_blob(agent, agent.updates, shared.run.incarnation, &shared.run.run_id)?;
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

pub(crate) fn load_counters(p: &SetPaths) -> anyhow::Result<RunCounters> {
    let path = p.state();
    let text = std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// A fresh agent, or a checkpoint set's with its counters (`--resume`).
pub(crate) fn start_agent(cfg: &Config, resume: Option<&SetPaths>) -> anyhow::Result<(Agent, RunCounters)> {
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
