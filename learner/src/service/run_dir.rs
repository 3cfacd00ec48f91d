//! The run folder: the config as run, checkpoints, episode and loss logs (CSV), and the
//! training figures (`crate::plots`, SVG) redrawn from the logs as training goes.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use tgpo_proto::pb;

use super::state::{LastUpdate, RunCounters};

pub struct RunDir {
    pub path: PathBuf,
    episodes: Mutex<BufWriter<File>>,
    losses: Mutex<BufWriter<File>>,
}

const EPISODE_HEADER: &str = "episode,actor,env,actor_episode,policy_version,steps,x_i,z_i,lifted_off,touched_down,lift_off_pitch,touch_down_pitch,lambda,take_off_factor,return_take_off,return_flight_landing";

/// Opens a CSV log for appending; a new file gets `header` first.
pub(super) fn open_append(path: &Path, header: &str) -> std::io::Result<BufWriter<File>> {
    let new = !path.exists();
    let mut w = BufWriter::new(std::fs::OpenOptions::new().create(true).append(true).open(path)?);
    if new {
        writeln!(w, "{header}")?;
    }
    Ok(w)
}

impl RunDir {
    /// Creates (or, resuming, reopens) the folder and writes the config as run.
    pub fn open(path: &Path, config_text: &str) -> anyhow::Result<Self> {
        std::fs::create_dir_all(path.join("checkpoints"))?;
        std::fs::write(path.join("config.toml"), config_text)?;
        Ok(Self {
            path: path.to_path_buf(),
            episodes: Mutex::new(open_append(&path.join("episodes.csv"), EPISODE_HEADER)?),
            losses: Mutex::new(open_append(
                &path.join("losses.csv"),
                "update,seconds,alpha_take_off,alpha_flight_landing,critic_loss_take_off,critic_loss_flight_landing,actor_loss_take_off,actor_loss_flight_landing,q_take_off,q_flight_landing,entropy_take_off,entropy_flight_landing,curiosity_reward,icm_loss_o,updates_take_off,updates_flight_landing",
            )?),
        })
    }

    pub fn checkpoints(&self) -> PathBuf {
        self.path.join("checkpoints")
    }

    pub fn log_episodes(&self, first: u64, eps: &[(u32, pb::EpisodeReport)]) {
        let mut w = self.episodes.lock().unwrap_or_else(|e| e.into_inner());
        for (i, (actor, e)) in eps.iter().enumerate() {
            let n = first + i as u64;
            let _ = writeln!(
                w,
                "{n},{actor},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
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
                e.return_flight_landing
            );
        }
        let _ = w.flush();
    }

    pub fn log_update(&self, update: u64, seconds: f64, u: &LastUpdate) {
        let mut w = self.losses.lock().unwrap_or_else(|e| e.into_inner());
        let _ = writeln!(
            w,
            "{update},{seconds:.1},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            u.alpha_take_off,
            u.alpha_flight_landing,
            u.critic_loss_take_off,
            u.critic_loss_flight_landing,
            u.actor_loss_take_off,
            u.actor_loss_flight_landing,
            u.q_take_off,
            u.q_flight_landing,
            u.entropy_take_off,
            u.entropy_flight_landing,
            u.curiosity_reward,
            u.icm_loss_o,
            u.updates_take_off,
            u.updates_flight_landing
        );
        let _ = w.flush();
    }

    pub fn save_counters(&self, c: &RunCounters) -> anyhow::Result<()> {
        let path = self.checkpoints().join("state.json");
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(c)?)?;
        std::fs::rename(tmp, path)?;
        Ok(())
    }

    pub fn load_counters(&self) -> anyhow::Result<RunCounters> {
        let path = self.checkpoints().join("state.json");
        let text = std::fs::read_to_string(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }

    /// Redraws the training figures from the logs (`crate::plots`).
    pub fn plot(&self) -> anyhow::Result<()> {
        crate::plots::draw_run(&self.path)
    }
}
