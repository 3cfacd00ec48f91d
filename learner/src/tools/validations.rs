//! A run's validations read back from `validation.csv` (docs/METHOD.md §7): judged again by
//! another judge (`learner ablate --judge`), the policies the judge kept in order, and how
//! long the run took to its first kept policy that passes the bar on the test jumps.

use std::path::Path;

use anyhow::Context;
use tgpo_proto::config::{Config, Judge};

use crate::service::best::{BestRecord, Figures, Validation};
use crate::service::run_dir::{VALIDATION_HEADER, VALIDATION_HEADER_BEFORE_SPLIT};

/// The validation `judge` would have kept, read back from a run's `validation.csv` by the rule
/// the run applies as it goes, so that a run can be judged again afterwards (`learner ablate
/// --judge`); None when no validation landed a jump.
pub fn pick_from_log(cfg: &Config, log: &Path, judge: Judge) -> anyhow::Result<Option<BestRecord>> {
    Ok(kept_in_order(read_validations(cfg, log)?, judge).pop())
}

/// Every validation of a run's `validation.csv`, as the run's judge records it. A log from
/// before the nominal and drawn jumps were written apart ([`VALIDATION_HEADER_BEFORE_SPLIT`])
/// reads as `bar_reads = "all"`, with no env steps.
pub(crate) fn read_validations(cfg: &Config, log: &Path) -> anyhow::Result<Vec<BestRecord>> {
    let text = std::fs::read_to_string(log).with_context(|| format!("reading {}", log.display()))?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default();
    anyhow::ensure!(
        header == VALIDATION_HEADER || header == VALIDATION_HEADER_BEFORE_SPLIT,
        "{}: header {header:?}, expected {VALIDATION_HEADER:?}",
        log.display()
    );
    let names: Vec<&str> = header.split(',').collect();
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != names.len() {
            continue; // a last line cut short by a killed run
        }
        // A column's value (None: not in this log's header).
        let num = |name: &str| -> anyhow::Result<Option<f64>> {
            let Some(k) = names.iter().position(|n| *n == name) else { return Ok(None) };
            let v = f[k].parse::<f64>();
            v.map(Some).with_context(|| format!("{}:{}: {name} {:?}", log.display(), i + 2, f[k]))
        };
        let req = |name: &str| num(name).map(|v| v.unwrap_or_default());
        // The figures of columns (displacement, height, success); None where absent or NaN.
        let figures = |cols: [&str; 3]| -> anyhow::Result<Option<Figures>> {
            let [x, z, s] = [num(cols[0])?, num(cols[1])?, num(cols[2])?];
            Ok(match (x, z, s) {
                (Some(x), Some(z), Some(s)) if !x.is_nan() => Some(Figures {
                    jumps: 0,
                    mean_displacement_m: x as f32,
                    mean_height_m: z as f32,
                    success_rate: s as f32,
                }),
                _ => None,
            })
        };
        let kind = |k: &str| {
            figures([&format!("{k}_displacement_m"), &format!("{k}_height_m"), &format!("{k}_success_rate")])
        };
        let v = Validation {
            all: figures(["mean_displacement_m", "mean_height_m", "success_rate"])?.unwrap_or_default(),
            nominal: kind("nominal")?,
            drawn: kind("drawn")?,
        };
        let (seconds, episodes, version) =
            (req("seconds")?, req("episodes")? as u64, req("policy_version")? as u64);
        let mut r = BestRecord::of_validation(cfg, req("score")?, version, episodes, seconds, v);
        r.env_steps = req("env_steps")? as u64;
        out.push(r);
    }
    Ok(out)
}

/// The validations the run's judge kept, in the order it kept them: each outranked every one
/// before it.
pub(crate) fn kept_in_order(records: Vec<BestRecord>, judge: Judge) -> Vec<BestRecord> {
    let mut kept: Vec<BestRecord> = Vec::new();
    for r in records {
        if r.outranks(kept.last(), judge) {
            kept.push(r);
        }
    }
    kept
}

/// Where a run was when it first got somewhere, from its start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Reached {
    pub(crate) minutes: f64,
    pub(crate) episodes: u64,
    /// 0 in a log from before env steps were written.
    pub(crate) env_steps: u64,
    pub(crate) policy_version: u64,
}

impl From<&BestRecord> for Reached {
    fn from(r: &BestRecord) -> Self {
        Self {
            minutes: r.seconds / 60.0,
            episodes: r.episodes,
            env_steps: r.env_steps,
            policy_version: r.policy_version,
        }
    }
}

/// The first validation past the bar, read as the run read it (None: none was).
pub(crate) fn first_past_bar(records: &[BestRecord]) -> Option<Reached> {
    records.iter().find(|r| r.passes_bar).map(Into::into)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tgpo_proto::config::BarReads;

    #[test]
    fn a_validation_log_is_judged_again_by_the_rule_of_the_run() {
        let cfg = Config::default();
        let dir = std::env::temp_dir().join(format!("tgpo-best-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let log = dir.join("validation.csv");
        // Under the bar but the best score; past the bar, closer; past the target, farther; a
        // tie with the closer one; a line cut short.
        let rows = [
            "1.0,100,10,10,0.39,0.33,1,0.95",
            "2.0,200,20,20,0.40,0.39,1,0.99",
            "3.0,300,30,30,0.42,0.41,0.9,0.96",
            "4.0,400,40,40,0.40,0.39,1,0.99",
            "5.0,500,50,50,0.4",
        ];
        std::fs::write(&log, format!("{VALIDATION_HEADER_BEFORE_SPLIT}\n{}", rows.join("\n"))).unwrap();
        let pick = |j| pick_from_log(&cfg, &log, j).unwrap().map(|r| r.policy_version);
        assert_eq!(pick(Judge::Score), Some(20));
        assert_eq!(pick(Judge::BarFirst), Some(20));
        assert_eq!(pick(Judge::TargetFirst), Some(30));
        // Written apart: under the bar over all jumps, past it on the nominal ones (the drawn
        // standing); then one that only validated nominal jumps (NaN for the drawn).
        let rows = [
            "1.0,100,4000,10,10,0.40,0.39,1,0.99,0.40,0.39,1,0.40,0.39,1",
            "2.0,200,8000,20,20,0.35,0.33,0.95,0.9,0.42,0.40,1,0.28,0.26,0.9",
            "3.0,300,12000,30,30,0.41,0.42,0.9,0.8,0.41,0.42,0.9,NaN,NaN,NaN",
        ];
        std::fs::write(&log, format!("{VALIDATION_HEADER}\n{}", rows.join("\n"))).unwrap();
        assert_eq!(pick(Judge::BarFirst), Some(10), "past the bar, the higher score");
        assert_eq!(pick(Judge::TargetFirst), Some(20), "the nominal jumps at the target, the higher score");
        let mut all = cfg.clone();
        all.training.bar_reads = BarReads::All;
        let r = pick_from_log(&all, &log, Judge::TargetFirst).unwrap().unwrap();
        assert_eq!(r.policy_version, 30, "one mean over all: 20 is under the bar");
        assert_eq!(r.validation.map(|v| (v.nominal.is_some(), v.drawn)), Some((true, None)));
        assert_eq!((r.episodes, r.env_steps, r.seconds), (300, 12000, 3.0));
        std::fs::write(&log, "seconds,episodes\n").unwrap();
        assert!(pick_from_log(&cfg, &log, Judge::BarFirst).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_kept_validations_come_in_order_and_the_first_past_the_bar_is_found() {
        let cfg = Config::default();
        let v = |x, z, s| Validation {
            all: Figures { jumps: 10, mean_displacement_m: x, mean_height_m: z, success_rate: s },
            ..Default::default()
        };
        let at = |n: u64, score, val| {
            let mut r = BestRecord::of_validation(&cfg, score, n, 100 * n, 60.0 * n as f64, val);
            r.env_steps = 4000 * n;
            r
        };
        let records = vec![
            at(1, 0.5, v(0.2, 0.2, 1.0)),
            at(2, 0.4, v(0.2, 0.2, 1.0)),
            at(3, 0.6, v(0.31, 0.36, 0.9)),
            at(4, 0.9, v(0.2, 0.3, 1.0)),
            at(5, 0.7, v(0.40, 0.40, 1.0)),
        ];
        let kept: Vec<u64> =
            kept_in_order(records.clone(), Judge::TargetFirst).iter().map(|r| r.policy_version).collect();
        assert_eq!(kept, [1, 3, 5]);
        let first = first_past_bar(&records).unwrap();
        assert_eq!(first, Reached { minutes: 3.0, episodes: 300, env_steps: 12000, policy_version: 3 });
        assert_eq!(first_past_bar(&records[..2]), None);
    }
}
