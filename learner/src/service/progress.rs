//! Training progress for people: a bar on a terminal, a log line every 10 s elsewhere (under
//! `docker logs` or nohup), both with the episodes done of the total and the time left.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use tracing::info;

/// How often the log line is written when stderr is not a terminal.
pub(crate) const LOG_EVERY: Duration = Duration::from_secs(10);

/// Where progress goes: indicatif's bar on a terminal, or periodic log lines.
pub(crate) struct Progress {
    bar: Option<indicatif::ProgressBar>,
    /// Episodes to reach (`training.max_episodes`), 0 = no limit.
    total: u64,
    started: Instant,
    /// Episodes already done when this process started (a resumed run counts on).
    start_episodes: u64,
    last_log: Option<Instant>,
}

impl Progress {
    /// `total` = 0: no episode limit, so no total and no time left. The bar is drawn when
    /// stderr is a terminal; `force_log` writes log lines even then.
    pub(crate) fn new(total: u64, start_episodes: u64, force_log: bool) -> Self {
        let bar = (std::io::stderr().is_terminal() && !force_log).then(|| {
            let (bar, template) = if total > 0 {
                (
                    indicatif::ProgressBar::new(total),
                    "{spinner} [{elapsed_precise}] {bar:24} {pos}/{len} episodes, {eta} left | {msg}",
                )
            } else {
                (
                    indicatif::ProgressBar::new_spinner(),
                    "{spinner} [{elapsed_precise}] episodes {pos} | {msg}",
                )
            };
            bar.set_style(indicatif::ProgressStyle::with_template(template).expect("a valid template"));
            bar.set_position(start_episodes);
            bar.reset_eta();
            bar
        });
        Self { bar, total, started: Instant::now(), start_episodes, last_log: None }
    }

    /// The time left at the rate of this process so far, once it has done some episodes.
    pub(crate) fn time_left(&self, episodes: u64) -> Option<Duration> {
        let done = episodes.checked_sub(self.start_episodes).filter(|d| *d > 0)?;
        if self.total == 0 {
            return None;
        }
        let left = self.total.saturating_sub(episodes);
        Some(self.started.elapsed().mul_f64(left as f64 / done as f64))
    }

    /// The figures line without the episodes (those the bar or the log line adds).
    pub(crate) fn update(&mut self, episodes: u64, msg: &str) {
        if let Some(bar) = &self.bar {
            bar.set_position(episodes);
            bar.set_message(msg.to_string());
            return;
        }
        if self.last_log.is_some_and(|t| t.elapsed() < LOG_EVERY) {
            return;
        }
        self.last_log = Some(Instant::now());
        info!("{}", self.line(episodes, msg));
    }

    /// The log line: episodes of the total, elapsed and time left, then `msg`.
    pub(crate) fn line(&self, episodes: u64, msg: &str) -> String {
        let elapsed = hms(self.started.elapsed());
        match (self.total, self.time_left(episodes)) {
            (0, _) => format!("episodes {episodes} | elapsed {elapsed} | {msg}"),
            (total, left) => {
                let left = left.map_or_else(|| "?".to_string(), hms);
                let pct = 100.0 * episodes.min(total) as f64 / total as f64;
                format!("episodes {episodes}/{total} ({pct:.0}%) | elapsed {elapsed}, {left} left | {msg}")
            }
        }
    }

    pub(crate) fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish();
        }
    }
}

/// A duration as h:mm:ss.
fn hms(d: Duration) -> String {
    let s = d.as_secs();
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_log_line_gives_the_total_and_the_time_left() {
        let mut p = Progress::new(1000, 200, true);
        p.started -= Duration::from_secs(100);
        // 100 episodes in 100 s, 700 to go: 700 s.
        let left = p.time_left(300).expect("a rate");
        assert!((left.as_secs_f64() - 700.0).abs() < 1.0, "{left:?}");
        let line = p.line(300, "updates 5");
        assert!(line.starts_with("episodes 300/1000 (30%) | elapsed 0:01:40, 0:11:4"), "{line}");
        assert!(line.ends_with("| updates 5"), "{line}");
        // No episode yet in this process: no rate, no time left.
        assert_eq!(p.time_left(200), None);
        assert!(p.line(200, "x").contains("? left"));
        // Without a limit there is no total.
        let q = Progress::new(0, 0, true);
        assert_eq!(q.time_left(10), None);
        assert!(q.line(10, "x").starts_with("episodes 10 | elapsed 0:00:00 | x"));
    }
}
