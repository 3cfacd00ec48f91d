//! `learner status` for people: what needs attention first, then every figure of the one table
//! (`figures.rs`) with its unit, then the run's places and its actors.

use std::fmt::Write;

use tgpo_proto::pb::{ActorStatus, LearnerStatus};

use super::figures::{Figure, Labels, Unit, FIGURES};

fn value(unit: Unit, v: f64) -> String {
    match unit {
        Unit::Count if v.fract() == 0.0 => format!("{v:.0}"),
        Unit::Count => format!("{v:.1}"),
        Unit::Meters => format!("{v:.3} m"),
        Unit::Seconds => format!("{v:.1} s"),
        Unit::PerSecond => format!("{v:.1}/s"),
        Unit::Ratio => format!("{:.0} %", 100.0 * v),
        Unit::Value => format!("{v:.4}"),
    }
}

fn labels(l: &Labels) -> String {
    l.iter().map(|(_, v)| v.as_str()).collect::<Vec<_>>().join(" ")
}

/// One figure's line, or none when it is not known.
fn line(f: &Figure, s: &LearnerStatus) -> Option<String> {
    let samples = f.samples(s);
    let name = f.name.replace('_', " ");
    match samples.as_slice() {
        [] => None,
        [(l, v)] if l.is_empty() => Some(format!("{name:<28} {}", value(f.unit, *v))),
        many => {
            let each: Vec<String> =
                many.iter().map(|(l, v)| format!("{} {}", labels(l), value(f.unit, *v))).collect();
            Some(format!("{name:<28} {}", each.join(" | ")))
        }
    }
}

/// What needs attention, before any figure.
fn alerts(s: &LearnerStatus) -> Vec<String> {
    let mut out = Vec::new();
    if !s.cannot_train.is_empty() {
        out.push(format!("TRAINING CANNOT GO ON: {}", s.cannot_train));
    }
    if s.replay_away {
        out.push(format!("replay: AWAY (training waits for it; {} outages so far)", s.replay_outages));
    }
    if !s.last_checkpoint_error.is_empty() {
        out.push(format!("last failed checkpoint: {}", s.last_checkpoint_error));
    }
    if !s.last_log_write_error.is_empty() {
        out.push(format!(
            "last failed log write ({} lines lost): {}",
            s.log_write_failures, s.last_log_write_error
        ));
    }
    if !s.last_best_write_error.is_empty() {
        out.push(format!("last failed best-policy write: {}", s.last_best_write_error));
    }
    out
}

fn actor_line(a: &ActorStatus) -> String {
    let heartbeat =
        a.seconds_since_heartbeat.map_or("no report yet".into(), |t| format!("heartbeat {t:.1} s ago"));
    format!(
        "actor {} ({}) {}:{} {} acting v{} (lag {} updates) episodes {} {heartbeat} | transitions acked {} lost {} dropped {} buffered {}",
        a.actor_id,
        a.role,
        a.hostname,
        a.pid,
        a.transport,
        a.acting_version,
        a.policy_lag_updates,
        a.episodes,
        a.transitions_acked,
        a.transitions_lost_unacked,
        a.transitions_dropped,
        a.transitions_buffered
    )
}

/// The whole text of `learner status`.
pub fn status_text(s: &LearnerStatus) -> String {
    let mut o = String::new();
    for a in alerts(s) {
        let _ = writeln!(o, "{a}");
    }
    for l in FIGURES.iter().filter_map(|f| line(f, s)) {
        let _ = writeln!(o, "{l}");
    }
    let set = if s.last_checkpoint_set.is_empty() { "none yet" } else { s.last_checkpoint_set.as_str() };
    let _ = writeln!(o, "{:<28} {set}", "checkpoint set");
    let _ = writeln!(o, "{:<28} {}", "run dir", s.run_dir);
    for a in &s.actors {
        let _ = writeln!(o, "{}", actor_line(a));
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_text_names_each_known_figure_with_its_unit_and_skips_unknown_ones() {
        let s = LearnerStatus {
            updates: 7,
            updates_per_s: 2.5,
            cannot_train: "the disk is full".into(),
            actors: vec![ActorStatus { actor_id: 2, role: "train".into(), ..Default::default() }],
            ..Default::default()
        };
        let t = status_text(&s);
        assert!(t.starts_with("TRAINING CANNOT GO ON: the disk is full\n"), "{t}");
        assert!(t.contains("\nupdates                      7\n"), "{t}");
        assert!(t.contains("updates per second           2.5/s"), "{t}");
        assert!(t.contains("alpha                        take_off 0.0000 | flight_landing 0.0000"), "{t}");
        assert!(!t.contains("seconds since checkpoint"), "not known yet: {t}");
        assert!(t.contains("actor 2 (train)") && t.contains("no report yet"), "{t}");
    }
}
