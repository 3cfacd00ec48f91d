//! The learner's report to people and to the run folder, every 0.5 s: the progress bar, the
//! episode log, the figures every 30 s, silent and dead actors; with the training-window
//! judge, the best policy; the end of the run at `max_episodes`.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tgpo_proto::sync::lock;
use tracing::{info, warn};

use super::best::Best;
use super::progress;
use super::state::Shared;
use super::supervisor::LocalActors;
use crate::service::run_dir::RunDir;

/// Progress bar, episode log and figures; with the training-window judge, the best policy.
pub(crate) fn progress_loop(
    shared: &Shared,
    run_dir: &RunDir,
    t: &tgpo_proto::config::TrainingConfig,
    window: Option<Arc<Mutex<Best>>>,
    local: &Mutex<LocalActors>,
) {
    let max_episodes = t.max_episodes;
    let mut logged = shared.counters.episodes();
    let mut progress = progress::Progress::new(max_episodes, logged, false);
    let mut last_plot = Instant::now();
    loop {
        let stopping = shared.stopping();
        let eps = shared.episodes.take_unlogged();
        run_dir.log_episodes(
            eps.iter()
                .enumerate()
                .map(|(i, (actor, e))| crate::service::run_dir::episode_row(logged + i as u64, *actor, e)),
        );
        logged += eps.len() as u64;
        let (ups, sps) = shared.counters.rates();
        let j = shared.episodes.jump_stats();
        let msg = format!(
            "updates {} ({ups:.0}/s) | env steps/s {sps:.0} | z_i {:.3} x_i {:.3} lift-off {:.0}% touch-down {:.0}% | v{}",
            shared.counters.updates(),
            j.mean_z_i,
            j.mean_x_i,
            100.0 * j.lift_off_rate,
            100.0 * j.landed_rate,
            shared.policy.version()
        );
        progress.update(shared.counters.episodes(), &msg);
        shared.actors.drop_silent(t.actor_timeout_s);
        let restarted = lock(local).restart_dead(stopping);
        shared.counters.local_actors_restarted(restarted as usize);
        // A failure is counted in the status and logged once (Best::offer_window).
        if let Some(Ok(Some(score))) = window.as_ref().map(|b| lock(b).offer_window(shared)) {
            info!(score, "best policy so far ({})", run_dir.paths.best_policy().display())
        }
        if last_plot.elapsed() > Duration::from_secs(30) || stopping {
            if let Err(e) = crate::tools::plots::draw_run(&run_dir.paths) {
                warn!("plot: {e}");
            }
            last_plot = Instant::now();
        }
        if max_episodes > 0 && shared.counters.episodes() >= max_episodes {
            shared.cancel.cancel();
        }
        if stopping {
            progress.finish();
            return;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}
