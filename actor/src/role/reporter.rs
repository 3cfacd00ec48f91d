//! The training actor's reports to the learner, on a thread of their own: finished episodes,
//! steps and the delivery figures every 0.5 s (or at 32 episodes), so that the heartbeat goes
//! on while the main loop waits on the replay (the rate limiter holding an insert, a replay
//! away). A failed report keeps its episodes for the next (at most 1,000, the oldest dropped)
//! and the next try waits 1 s, 2 s, … 8 s; one the learner refuses as invalid (a non-finite
//! figure) is dropped with a warning, as sending it again cannot help.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use tgpo_proto::pb;
use tgpo_proto::transport::Transport;
use tracing::warn;

use crate::role::link::LearnerLink;

const EVERY: Duration = Duration::from_millis(500);
const MAX_PENDING: usize = 1000;

/// What the actor's delivery and policies stand at (sent with every report).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Figures {
    pub(crate) acting_version: u64,
    pub(crate) acked: u64,
    pub(crate) lost_unacked: u64,
    pub(crate) dropped: u64,
    pub(crate) buffered: u64,
    /// None while no sink is connected (reported as `none`).
    pub(crate) transport: Option<Transport>,
}

#[derive(Default)]
struct State {
    pending: Vec<pb::EpisodeReport>,
    steps: u64,
    figures: Figures,
    done: bool,
}

pub(crate) struct Reporter {
    state: Arc<(Mutex<State>, Condvar)>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Reporter {
    /// Takes over the link: from now on only this thread talks to the learner.
    pub(crate) fn start(mut link: LearnerLink) -> Self {
        let state: Arc<(Mutex<State>, Condvar)> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let (st, sp) = (state.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let (lock, cv) = &*st;
            let mut every = EVERY;
            loop {
                let (req, done) = {
                    let g = tgpo_proto::sync::lock(lock);
                    let (mut g, _) = cv
                        .wait_timeout_while(g, every, |s| !s.done && (s.pending.len() < 32 || every > EVERY))
                        .unwrap_or_else(|e| e.into_inner());
                    let f = g.figures;
                    let req = pb::ReportRequest {
                        actor_id: link.actor_id(),
                        acting_version: f.acting_version,
                        env_steps: std::mem::take(&mut g.steps),
                        episodes: std::mem::take(&mut g.pending),
                        transitions_acked: f.acked,
                        transport: f.transport.map_or("none", Transport::name).into(),
                        transitions_lost_unacked: f.lost_unacked,
                        transitions_dropped: f.dropped,
                        transitions_buffered: f.buffered,
                        hostname: tgpo_proto::host::hostname(),
                        pid: std::process::id(),
                        evaluator: false,
                        relay: false,
                    };
                    (req, g.done)
                };
                match link.report(req.clone()) {
                    Ok(r) => {
                        every = EVERY;
                        if r.stop {
                            sp.store(true, Ordering::Release);
                        }
                    }
                    // The learner refused what the report says (a figure no episode can have):
                    // sending it again cannot help, and would hold every later heartbeat back.
                    Err(s) if s.code() == tonic::Code::InvalidArgument => {
                        warn!("report refused, its {} episodes dropped: {}", req.episodes.len(), s.message());
                    }
                    // Refused for its credentials (a learner restarted with another identity key,
                    // or a new run id): no retry can help; the actor stops, to register anew.
                    Err(s)
                        if matches!(
                            s.code(),
                            tonic::Code::Unauthenticated | tonic::Code::PermissionDenied
                        ) =>
                    {
                        warn!("report refused for this actor's credentials, stopping: {}", s.message());
                        sp.store(true, Ordering::Release);
                    }
                    Err(s) => {
                        every = (every * 2).clamp(Duration::from_secs(1), Duration::from_secs(8));
                        warn!("report: {} (next try in {every:?})", s.message());
                        let mut g = tgpo_proto::sync::lock(lock);
                        let mut back = req.episodes;
                        back.append(&mut g.pending);
                        let over = back.len().saturating_sub(MAX_PENDING);
                        back.drain(..over);
                        g.pending = back;
                        g.steps += req.env_steps;
                    }
                }
                if done {
                    return;
                }
            }
        });
        Self { state, stop, thread: Some(thread) }
    }

    /// One finished episode (sent with the next report).
    pub(crate) fn episode(&self, e: pb::EpisodeReport, steps: u64, figures: Figures) {
        let (lock, cv) = &*self.state;
        let mut g = tgpo_proto::sync::lock(lock);
        g.pending.push(e);
        g.steps += steps;
        g.figures = figures;
        if g.pending.len() >= 32 {
            cv.notify_one();
        }
    }

    /// Whether the learner has ended the run.
    pub(crate) fn stop_heard(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// Sends the last report (one try) with the final figures and ends the thread.
    pub(crate) fn finish(mut self, figures: Figures) {
        {
            let (lock, cv) = &*self.state;
            let mut g = tgpo_proto::sync::lock(lock);
            g.figures = figures;
            g.done = true;
            cv.notify_one();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
