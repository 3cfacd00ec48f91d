//! The run folder: the config as run, checkpoints, episode and loss logs (CSV), and learning
//! curves (SVG) redrawn as training goes.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use plotters::prelude::*;
use tgpo_proto::pb;

use super::state::{LastUpdate, RunCounters};

pub struct RunDir {
    pub path: PathBuf,
    episodes: Mutex<BufWriter<File>>,
    losses: Mutex<BufWriter<File>>,
    /// (episode, take-off return, flight-landing return, z_i, x_i) for the curves.
    history: Mutex<Vec<[f32; 5]>>,
}

const EPISODE_HEADER: &str = "episode,actor,env,actor_episode,policy_version,steps,x_i,z_i,lifted_off,touched_down,lift_off_pitch,touch_down_pitch,lambda,take_off_factor,return_take_off,return_flight_landing";

fn open_append(path: &Path, header: &str) -> std::io::Result<BufWriter<File>> {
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
                "update,seconds,alpha_take_off,alpha_flight_landing,critic_loss_take_off,critic_loss_flight_landing,actor_loss_take_off,actor_loss_flight_landing,curiosity_reward,icm_loss_o,updates_take_off,updates_flight_landing",
            )?),
            history: Mutex::default(),
        })
    }

    pub fn checkpoints(&self) -> PathBuf {
        self.path.join("checkpoints")
    }

    pub fn log_episodes(&self, first: u64, eps: &[(u32, pb::EpisodeReport)]) {
        let mut w = self.episodes.lock().unwrap_or_else(|e| e.into_inner());
        let mut h = self.history.lock().unwrap_or_else(|e| e.into_inner());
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
            h.push([n as f32, e.return_take_off, e.return_flight_landing, e.z_i, e.x_i]);
        }
        let _ = w.flush();
    }

    pub fn log_update(&self, update: u64, seconds: f64, u: &LastUpdate) {
        let mut w = self.losses.lock().unwrap_or_else(|e| e.into_inner());
        let _ = writeln!(
            w,
            "{update},{seconds:.1},{},{},{},{},{},{},{},{},{},{}",
            u.alpha_take_off,
            u.alpha_flight_landing,
            u.critic_loss_take_off,
            u.critic_loss_flight_landing,
            u.actor_loss_take_off,
            u.actor_loss_flight_landing,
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

    /// Redraws `curves.svg`: returns of both phases and the jump (z_i, x_i) over episodes, as
    /// means of blocks of 50 episodes (Fig. 7, 9 and the height the paper reports).
    pub fn plot(&self) -> anyhow::Result<()> {
        let h = self.history.lock().unwrap_or_else(|e| e.into_inner()).clone();
        if h.len() < 50 {
            return Ok(());
        }
        let blocks: Vec<[f32; 5]> = h
            .chunks(50)
            .filter(|c| c.len() == 50)
            .map(|c| {
                let mut m = [0f32; 5];
                for r in c {
                    for k in 0..5 {
                        m[k] += r[k] / 50.0;
                    }
                }
                m[0] = c[c.len() - 1][0];
                m
            })
            .collect();
        let path = self.path.join("curves.svg");
        let root = SVGBackend::new(&path, (900, 900)).into_drawing_area();
        root.fill(&WHITE)?;
        let areas = root.split_evenly((3, 1));
        let panels: [(&str, &[usize]); 3] = [
            ("take-off return (Fig. 7)", &[1]),
            ("flight-landing return (Fig. 9)", &[2]),
            ("jump: z_i (red), x_i (blue), m", &[3, 4]),
        ];
        let x_max = blocks.last().map_or(1.0, |b| b[0]).max(1.0);
        for (area, (title, cols)) in areas.iter().zip(panels) {
            let vals = blocks.iter().flat_map(|b| cols.iter().map(move |c| b[*c]));
            let (lo, hi) = vals.fold((f32::MAX, f32::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
            let pad = ((hi - lo) * 0.1).max(1e-3);
            let mut chart = ChartBuilder::on(area)
                .caption(title, ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(30)
                .y_label_area_size(50)
                .build_cartesian_2d(0f32..x_max, (lo - pad)..(hi + pad))?;
            chart.configure_mesh().x_desc("episode").draw()?;
            for (k, c) in cols.iter().enumerate() {
                let color = if k == 0 { RED } else { BLUE };
                chart.draw_series(LineSeries::new(blocks.iter().map(|b| (b[0], b[*c])), &color))?;
            }
        }
        root.present()?;
        Ok(())
    }
}
