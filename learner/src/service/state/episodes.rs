//! The episode log: the last [`RECENT`] episodes (the jump statistics, the training-window
//! judge) and those not yet written to `episodes.csv`.

use std::collections::VecDeque;
use std::sync::Mutex;

use tgpo_proto::pb;

use super::lock;

/// Episodes kept for the jump statistics.
pub(crate) const RECENT: usize = 100;

#[derive(Default)]
pub(crate) struct EpisodeLog {
    recent: Mutex<VecDeque<pb::EpisodeReport>>,
    /// (actor id, episode) not yet written to the run folder.
    unlogged: Mutex<Vec<(u32, pb::EpisodeReport)>>,
}

impl EpisodeLog {
    pub(crate) fn record(&self, actor_id: u32, episodes: &[pb::EpisodeReport]) {
        {
            let mut recent = lock(&self.recent);
            for e in episodes {
                recent.push_back(*e);
                if recent.len() > RECENT {
                    recent.pop_front();
                }
            }
        }
        lock(&self.unlogged).extend(episodes.iter().map(|e| (actor_id, *e)));
    }

    /// The episodes not yet written, now taken.
    pub(crate) fn take_unlogged(&self) -> Vec<(u32, pb::EpisodeReport)> {
        std::mem::take(&mut *lock(&self.unlogged))
    }

    /// `f` of the last [`RECENT`] episodes (oldest first).
    pub(crate) fn with_recent<T>(&self, f: impl FnOnce(&VecDeque<pb::EpisodeReport>) -> T) -> T {
        f(&lock(&self.recent))
    }

    pub(crate) fn jump_stats(&self) -> pb::JumpStats {
        self.with_recent(|recent| {
            let n = recent.len().max(1) as f64;
            let mean = |f: &dyn Fn(&pb::EpisodeReport) -> f64| recent.iter().map(f).sum::<f64>() / n;
            pb::JumpStats {
                episodes: recent.len() as u32,
                mean_x_i: mean(&|e| e.x_i as f64),
                mean_z_i: mean(&|e| e.z_i as f64),
                max_z_i: recent.iter().map(|e| e.z_i as f64).fold(0.0, f64::max),
                lift_off_rate: mean(&|e| e.lifted_off as u8 as f64),
                landed_rate: mean(&|e| e.touched_down as u8 as f64),
                mean_return_take_off: mean(&|e| e.return_take_off as f64),
                mean_return_flight_landing: mean(&|e| e.return_flight_landing as f64),
            }
        })
    }
}
