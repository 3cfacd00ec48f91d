//! The learner's figures, each declared once ([`FIGURES`]: name, kind, unit, help and how it
//! reads off a `LearnerStatus`). Prometheus (`metrics.rs`) and `learner status` (`text.rs`)
//! render this table; the dashboard's JSON is the status message itself (serde derives on the
//! generated messages, proto/build.rs). A new figure is a field of `LearnerStatus` and a row here.

use tgpo_proto::pb::LearnerStatus;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Kind {
    Counter,
    Gauge,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Unit {
    Count,
    Meters,
    Seconds,
    PerSecond,
    /// A share in [0, 1] (shown as a percentage to people).
    Ratio,
    /// A value of the method (α, a loss, a return).
    Value,
}

/// One sample's labels, e.g. `[("phase", "take_off")]`.
pub(crate) type Labels = Vec<(&'static str, String)>;

/// How a figure reads off a status: one value (absent: not known yet), or one per label set.
pub(crate) enum Read {
    One(fn(&LearnerStatus) -> Option<f64>),
    Each(fn(&LearnerStatus) -> Vec<(Labels, f64)>),
}

pub(crate) struct Figure {
    /// The Prometheus name without the `tgpo_` prefix (and a counter's `_total`).
    pub(crate) name: &'static str,
    pub(crate) kind: Kind,
    pub(crate) unit: Unit,
    pub(crate) help: &'static str,
    pub(crate) read: Read,
}

impl Figure {
    /// This figure's samples in `s` (none when it is not known).
    pub(crate) fn samples(&self, s: &LearnerStatus) -> Vec<(Labels, f64)> {
        match self.read {
            Read::One(f) => f(s).map(|v| (Vec::new(), v)).into_iter().collect(),
            Read::Each(f) => f(s),
        }
    }
}

const fn one(
    name: &'static str,
    kind: Kind,
    unit: Unit,
    help: &'static str,
    f: fn(&LearnerStatus) -> Option<f64>,
) -> Figure {
    Figure { name, kind, unit, help, read: Read::One(f) }
}

const fn each(
    name: &'static str,
    kind: Kind,
    unit: Unit,
    help: &'static str,
    f: fn(&LearnerStatus) -> Vec<(Labels, f64)>,
) -> Figure {
    Figure { name, kind, unit, help, read: Read::Each(f) }
}

fn jumps(s: &LearnerStatus, f: fn(&tgpo_proto::pb::JumpStats) -> f64) -> Option<f64> {
    s.jumps.as_ref().filter(|j| j.episodes > 0).map(f)
}

fn phases(take_off: f64, flight_landing: f64) -> Vec<(Labels, f64)> {
    vec![
        (vec![("phase", "take_off".into())], take_off),
        (vec![("phase", "flight_landing".into())], flight_landing),
    ]
}

fn tables(s: &LearnerStatus, f: fn(&tgpo_proto::pb::TableStatus) -> u64) -> Vec<(Labels, f64)> {
    let tables = s.replay.as_ref().map(|r| r.tables.as_slice()).unwrap_or_default();
    tables.iter().map(|t| (vec![("table", t.name.clone())], f(t) as f64)).collect()
}

use Kind::{Counter, Gauge};
use Unit::{Count, Meters, PerSecond, Ratio, Seconds, Value};

/// Every figure of the learner's status, in the order people read them.
pub(crate) const FIGURES: &[Figure] = &[
    one("updates", Counter, Count, "Combined updates (both SACs and the ICM).", |s| Some(s.updates as f64)),
    one("updates_per_second", Gauge, PerSecond, "Updates per second over the last 10 s.", |s| {
        Some(s.updates_per_s)
    }),
    one("episodes", Counter, Count, "Episodes reported by actors.", |s| Some(s.episodes as f64)),
    one("env_steps", Counter, Count, "Control steps reported by actors.", |s| Some(s.env_steps as f64)),
    one("env_steps_per_second", Gauge, PerSecond, "Control steps per second over the last 10 s.", |s| {
        Some(s.env_steps_per_s)
    }),
    one("policy_version", Gauge, Count, "Version of the newest published weights.", |s| {
        Some(s.policy_version as f64)
    }),
    one(
        "policy_lag_updates",
        Gauge,
        Count,
        "Mean over actors of learner updates minus acting version.",
        |s| Some(s.mean_policy_lag_updates),
    ),
    one("uptime_seconds", Gauge, Seconds, "Seconds since this learner started.", |s| Some(s.uptime_s)),
    one("jump_height_meters", Gauge, Meters, "Mean z_i of the last 100 episodes.", |s| {
        jumps(s, |j| j.mean_z_i)
    }),
    one("jump_max_height_meters", Gauge, Meters, "Highest z_i of the last 100 episodes.", |s| {
        jumps(s, |j| j.max_z_i)
    }),
    one("jump_displacement_meters", Gauge, Meters, "Mean x_i of the last 100 episodes.", |s| {
        jumps(s, |j| j.mean_x_i)
    }),
    one("lift_off_ratio", Gauge, Ratio, "Share of the last 100 episodes that lifted off.", |s| {
        jumps(s, |j| j.lift_off_rate)
    }),
    one("landed_ratio", Gauge, Ratio, "Share of the last 100 episodes that touched down.", |s| {
        jumps(s, |j| j.landed_rate)
    }),
    one("return_take_off", Gauge, Value, "Mean take-off return of the last 100 episodes.", |s| {
        jumps(s, |j| j.mean_return_take_off)
    }),
    one("return_flight_landing", Gauge, Value, "Mean flight-landing return of the last 100 episodes.", |s| {
        jumps(s, |j| j.mean_return_flight_landing)
    }),
    each("alpha", Gauge, Value, "SAC temperature per phase.", |s| {
        phases(s.alpha_take_off, s.alpha_flight_landing)
    }),
    each("critic_loss", Gauge, Value, "Critic loss of the last update per phase.", |s| {
        phases(s.critic_loss_take_off, s.critic_loss_flight_landing)
    }),
    one("curiosity_reward", Gauge, Value, "Mean r_c of the last take-off batch (eq. 22).", |s| {
        Some(s.curiosity_reward)
    }),
    one(
        "incarnation",
        Gauge,
        Count,
        "Which start of the run this learner is (1, then one more per resume).",
        |s| Some(s.incarnation as f64),
    ),
    one(
        "seconds_since_checkpoint",
        Gauge,
        Seconds,
        "Age of the newest complete checkpoint set (absent: none yet).",
        |s| s.seconds_since_checkpoint,
    ),
    one(
        "checkpoint_failures",
        Counter,
        Count,
        "Scheduled checkpoints that failed (training went on).",
        |s| Some(s.checkpoint_failures as f64),
    ),
    one(
        "log_write_failures",
        Counter,
        Count,
        "Lines of episodes.csv, losses.csv or validation.csv that could not be written (lost).",
        |s| Some(s.log_write_failures as f64),
    ),
    one("best_write_failures", Counter, Count, "Failed writes of the best policy or its record.", |s| {
        Some(s.best_write_failures as f64)
    }),
    one("can_train", Gauge, Count, "0 while training cannot go on (health NOT_SERVING), else 1.", |s| {
        Some(s.cannot_train.is_empty() as u8 as f64)
    }),
    one("replay_away", Gauge, Count, "1 while a standalone replay does not answer (training waits).", |s| {
        Some(s.replay_away as u8 as f64)
    }),
    one("replay_outages", Counter, Count, "Times the standalone replay went away.", |s| {
        Some(s.replay_outages as f64)
    }),
    each("replay_rows", Gauge, Count, "Rows held per replay table.", |s| tables(s, |t| t.size)),
    each("replay_inserted", Counter, Count, "Rows inserted per replay table.", |s| tables(s, |t| t.inserted)),
    each("replay_sampled", Counter, Count, "Rows sampled per replay table.", |s| tables(s, |t| t.sampled)),
    one("actors_lost", Counter, Count, "Actors dropped after a heartbeat timeout.", |s| {
        Some(s.actors_lost as f64)
    }),
    one("actors_evicted", Counter, Count, "Actors dropped to keep within security.max_actors.", |s| {
        Some(s.actors_evicted as f64)
    }),
    one(
        "local_actor_restarts",
        Counter,
        Count,
        "Local actor processes started again after they died.",
        |s| Some(s.local_actor_restarts as f64),
    ),
    one(
        "nonfinite_batches",
        Counter,
        Count,
        "Batches skipped because a loss or gradient was not finite (weights untouched).",
        |s| Some(s.nonfinite_batches as f64),
    ),
    one(
        "reports_refused",
        Counter,
        Count,
        "Actor reports refused for coming faster than security.reports_per_s.",
        |s| Some(s.reports_refused as f64),
    ),
    one(
        "episodes_pending",
        Gauge,
        Count,
        "Reported episodes waiting until the replay has stored their transitions.",
        |s| Some(s.episodes_pending as f64),
    ),
    one(
        "episodes_unbacked",
        Counter,
        Count,
        "Reported episodes never counted: their transitions were not stored.",
        |s| Some(s.episodes_unbacked as f64),
    ),
    one(
        "hellos_refused",
        Counter,
        Count,
        "Registrations refused for coming faster than security.hellos_per_s from one address.",
        |s| Some(s.hellos_refused as f64),
    ),
    one(
        "validations_refused",
        Counter,
        Count,
        "Validation reports refused: out of range, or not agreed by the quorum.",
        |s| Some(s.validations_refused as f64),
    ),
    one("shm_ingest_down", Gauge, Count, "1 while the shared-memory ingest is down (restarting).", |s| {
        s.replay.as_ref().map(|r| r.shm_ingest_down as u8 as f64)
    }),
    one("shm_ingest_restarts", Counter, Count, "Times the shared-memory ingest was started again.", |s| {
        s.replay.as_ref().map(|r| r.shm_ingest_restarts as f64)
    }),
    each(
        "auth_refused",
        Counter,
        Count,
        "Calls refused before any handler, and connections closed over the limits, by reason.",
        |s| {
            let a = s.auth.unwrap_or_default();
            [
                ("missing_token", a.missing_token),
                ("wrong_token", a.wrong_token),
                ("not_admin", a.not_admin),
                ("connection_limit", a.connections_refused),
                ("bad_credential", a.bad_credential),
                ("not_this_actor", a.not_this_actor),
            ]
            .into_iter()
            .map(|(why, n)| (vec![("reason", why.to_string())], n as f64))
            .collect()
        },
    ),
    each(
        "connections_closed",
        Counter,
        Count,
        "Connections the listeners closed: no handshake and first request within \
         security.handshake_timeout_s, or HTTP idle past security.idle_timeout_s.",
        |s| {
            let a = s.auth.unwrap_or_default();
            [("handshake_timeout", a.handshake_timeouts), ("idle", a.idle_closed)]
                .into_iter()
                .map(|(why, n)| (vec![("reason", why.to_string())], n as f64))
                .collect()
        },
    ),
    one(
        "accept_errors",
        Counter,
        Count,
        "Accepts that failed for the learner's own reasons (out of file descriptors), each backed off.",
        |s| Some(s.auth.unwrap_or_default().accept_errors as f64),
    ),
    one(
        "http_rate_limited",
        Counter,
        Count,
        "Dashboard requests refused (429) for coming faster than an address's rate.",
        |s| Some(s.auth.unwrap_or_default().rate_limited as f64),
    ),
    one("watch_streams", Gauge, Count, "WatchPolicy streams open.", |s| Some(s.watch_streams as f64)),
    one(
        "watch_streams_refused",
        Counter,
        Count,
        "WatchPolicy streams refused over security.max_watch_streams or max_watch_streams_per_ip.",
        |s| Some(s.watch_streams_refused as f64),
    ),
    each("actor_heartbeat_age_seconds", Gauge, Seconds, "Seconds since each actor's last report.", |s| {
        let age = |a: &tgpo_proto::pb::ActorStatus| {
            a.seconds_since_heartbeat.map(|t| (vec![("actor", a.actor_id.to_string())], t))
        };
        s.actors.iter().filter_map(age).collect()
    }),
    each("actor_transitions_lost", Counter, Count, "Transitions an actor lost, by reason.", |s| {
        s.actors
            .iter()
            .flat_map(|a| {
                [("lost_unacked", a.transitions_lost_unacked), ("dropped", a.transitions_dropped)].map(
                    |(why, n)| {
                        (vec![("actor", a.actor_id.to_string()), ("reason", why.to_string())], n as f64)
                    },
                )
            })
            .collect()
    }),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_prometheus_shaped() {
        let mut seen = std::collections::HashSet::new();
        for f in FIGURES {
            assert!(seen.insert(f.name), "{} declared twice", f.name);
            assert!(f.name.chars().all(|c| c.is_ascii_lowercase() || c == '_'), "{}", f.name);
            assert!(!f.name.ends_with("_total"), "{}: a counter's _total is added when rendered", f.name);
            assert!(f.help.ends_with('.'), "{}", f.name);
        }
    }

    #[test]
    fn unknown_figures_are_absent_not_sentinels() {
        let s = LearnerStatus::default();
        let find = |n: &str| FIGURES.iter().find(|f| f.name == n).unwrap();
        assert!(find("seconds_since_checkpoint").samples(&s).is_empty(), "no checkpoint yet: absent");
        assert!(find("jump_height_meters").samples(&s).is_empty(), "no episode yet: absent");
        assert_eq!(find("updates").samples(&s), vec![(Vec::new(), 0.0)]);
    }
}
