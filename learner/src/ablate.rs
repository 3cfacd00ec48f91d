//! `learner ablate`: trains variants of one config with the same seed and episode budget, one
//! after the other (each a full `learner --config` run with local actors), evaluates each run's
//! best policy with `actor eval`, and plots their take-off returns together (Fig. 11).
//!
//! A variant is a named set of config overrides ([`VARIANTS`]: the paper's ablations and the
//! docs/METHOD.md §6A repairs switched off one at a time) or `NAME=FILE`, another config file. A variant
//! whose run folder already holds its budget is not trained again, so an interrupted ablation
//! continues where it stopped.

use std::path::{Path, PathBuf};

use crate::run_dir::RunPaths;
use std::process::Command;

use anyhow::Context;

/// (name, what it is, overrides as (table, key, TOML value)).
pub type Variant = (&'static str, &'static str, &'static [(&'static str, &'static str, &'static str)]);

pub const VARIANTS: &[Variant] = &[
    ("full", "the config as given", &[]),
    ("no_tg", "without target-guided factor (λ ≡ 1, μ off)", &[("reward", "lambda", "\"off\"")]),
    ("no_icm", "without ICM (r_c ≡ 0)", &[("icm", "enabled", "false")]),
    ("no_both", "without both", &[("reward", "lambda", "\"off\""), ("icm", "enabled", "false")]),
    // docs/METHOD.md §6A's repairs and this project's, each switched back to the literal reading.
    (
        "paper_pos",
        "r_pos as written, ≤ 0 (§6A.5: waiting is cheaper)",
        &[("reward", "pos_baseline", "\"none\""), ("reward", "lambda", "\"floored\"")],
    ),
    (
        "paper_lambda",
        "λ of eq. (23) as written (§6A.3)",
        &[("reward", "pos_baseline", "\"none\""), ("reward", "lambda", "\"paper\"")],
    ),
    (
        "paper_traj",
        "per-step penalties in raw units (§6A.1)",
        &[("reward", "traj_scale", "\"paper\""), ("icm", "reward_scale", "1.0")],
    ),
    ("paper_lift_off", "lift-off = all feet unloaded (§6A.2)", &[("task", "lift_off", "\"paper\"")]),
    (
        "paper_actions",
        "actions over the whole joint range (§6A.4)",
        &[("task", "action_mapping", "\"paper\"")],
    ),
    ("paper_pitch", "pitch terms in degrees (§6A.5)", &[("reward", "pitch_unit", "\"deg\"")]),
    (
        "paper_deadlines",
        "phases cut by N bootstrapped, no take-off deadline (§6A.5)",
        &[
            ("task", "take_off_deadline", "\"truncate\""),
            ("task", "landing_deadline", "\"truncate\""),
            ("task", "take_off_max_steps", "150"),
        ],
    ),
    (
        "paper_landing",
        "p_i of any flight from lift-off, landed or not",
        &[("task", "jump_measure", "\"from_lift_off\"")],
    ),
    (
        "paper_sac",
        "eq. (6) with the entropy bonus, the paper's learning rates",
        &[
            ("sac", "backup_entropy", "true"),
            ("sac", "lr_actor", "5e-4"),
            ("sac", "lr_critic", "1e-3"),
            ("sac", "lr_alpha", "5e-4"),
        ],
    ),
    ("paper_critic", "plain MLP critics, no LayerNorm", &[("sac", "critic_layer_norm", "false")]),
    (
        "paper",
        "every reading literal (paper.toml) at the default's network sizes and pacing",
        &[
            ("task", "action_mapping", "\"paper\""),
            ("task", "lift_off", "\"paper\""),
            ("task", "jump_measure", "\"paper\""),
            ("task", "take_off_deadline", "\"truncate\""),
            ("task", "landing_deadline", "\"truncate\""),
            ("task", "take_off_max_steps", "150"),
            ("task", "train_settle_s", "0.0"),
            ("reward", "lambda", "\"paper\""),
            ("reward", "traj_scale", "\"paper\""),
            ("reward", "pitch_unit", "\"deg\""),
            ("reward", "pos_baseline", "\"none\""),
            ("icm", "reward_scale", "1.0"),
            ("sac", "backup_entropy", "true"),
            ("sac", "lr_actor", "5e-4"),
            ("sac", "lr_critic", "1e-3"),
            ("sac", "lr_alpha", "5e-4"),
            ("sac", "critic_layer_norm", "false"),
        ],
    ),
];

pub struct AblateOptions {
    pub config: PathBuf,
    pub variants: Vec<String>,
    pub out: PathBuf,
    pub max_episodes: u64,
    pub local_actors: usize,
    pub jumps: usize,
}

/// The config text of a variant: `base` with the overrides applied.
pub fn variant_config(base: &str, overrides: &[(&str, &str, &str)], file: &Path) -> anyhow::Result<String> {
    let mut doc: toml::Table = toml::from_str(base).with_context(|| format!("{}", file.display()))?;
    for (table, key, value) in overrides {
        let v: toml::Table = toml::from_str(&format!("v = {value}"))?;
        let t = doc.entry(table.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let t = t.as_table_mut().with_context(|| format!("{}: `{table}` is not a table", file.display()))?;
        t.insert(key.to_string(), v["v"].clone());
    }
    Ok(toml::to_string(&doc)?)
}

fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let p = exe.with_file_name(name);
    anyhow::ensure!(p.exists(), "{} not found (build the workspace: cargo build --release)", p.display());
    Ok(p)
}

/// Episodes already in a run folder's checkpointed counters (0 when none).
fn episodes_done(dir: &Path) -> u64 {
    std::fs::read_to_string(RunPaths::new(dir).latest().state())
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v["episodes"].as_u64())
        .unwrap_or(0)
}

pub fn run(o: &AblateOptions) -> anyhow::Result<()> {
    // Resolved once: a rebuild during a long ablation replaces the file, and the running
    // process's own path then reads "(deleted)".
    let learner = std::env::current_exe()?;
    let actor = sibling("actor")?;
    let base = std::fs::read_to_string(&o.config).with_context(|| format!("{}", o.config.display()))?;
    std::fs::create_dir_all(&o.out)?;
    let mut runs = Vec::new();
    let mut rows = Vec::new();
    for v in &o.variants {
        let (name, what, text) = match v.split_once('=') {
            Some((name, file)) => {
                let t = std::fs::read_to_string(file).with_context(|| format!("variant {name}: {file}"))?;
                (name.to_string(), format!("config {file}"), t)
            }
            None => {
                let (name, what, ov) = VARIANTS.iter().find(|(n, _, _)| n == v).with_context(|| {
                    let names: Vec<_> = VARIANTS.iter().map(|(n, _, _)| *n).collect();
                    format!("unknown variant {v:?}: expected NAME=FILE or one of {}", names.join(", "))
                })?;
                (name.to_string(), what.to_string(), variant_config(&base, ov, &o.config)?)
            }
        };
        let dir = o.out.join(&name);
        let cfg_path = o.out.join(format!("{name}.toml"));
        std::fs::write(&cfg_path, &text)?;
        let done = episodes_done(&dir);
        let started = std::time::Instant::now();
        if done < o.max_episodes {
            eprintln!("== {name}: {what} ({} episodes)", o.max_episodes);
            let mut cmd = Command::new(&learner);
            cmd.arg("--config").arg(&cfg_path).arg("--local-actors").arg(o.local_actors.to_string());
            cmd.arg("--run-dir").arg(&dir).arg("--max-episodes").arg(o.max_episodes.to_string());
            if done > 0 {
                cmd.arg("--resume");
            }
            let status = cmd.status().with_context(|| format!("variant {name}: starting the learner"))?;
            anyhow::ensure!(status.success(), "variant {name}: the learner exited with {status}");
            let minutes = started.elapsed().as_secs_f64() / 60.0;
            std::fs::write(dir.join("trained.json"), serde_json::json!({ "minutes": minutes }).to_string())?;
        } else {
            eprintln!("== {name}: {} episodes already in {}", done, dir.display());
        }
        let read_json = |p: PathBuf| -> Option<serde_json::Value> {
            std::fs::read_to_string(p).ok().and_then(|t| serde_json::from_str(&t).ok())
        };
        let minutes = read_json(dir.join("trained.json"))
            .and_then(|v| v["minutes"].as_f64())
            .map_or("–".to_string(), |m| format!("{m:.1}"));
        let paths = RunPaths::new(&dir);
        let kept = read_json(paths.best_record())
            .and_then(|v| v["episodes"].as_u64())
            .map_or("–".to_string(), |e| e.to_string());
        // The run's best policy, as for the main run (docs/RESULTS.md); the final one if the
        // run never kept one (no landed jump).
        let eval_dir = dir.join("eval");
        let best = paths.best_policy();
        let policy = if best.exists() { best } else { paths.latest().policy() };
        let status = Command::new(&actor)
            .arg("eval")
            .arg("--checkpoint")
            .arg(&policy)
            .arg("--jumps")
            .arg(o.jumps.to_string())
            .arg("--out")
            .arg(&eval_dir)
            .status()?;
        anyhow::ensure!(status.success(), "variant {name}: actor eval exited with {status}");
        let e: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(eval_dir.join("table.json"))?)?;
        rows.push(format!(
            "| {name} | {what} | {:.3} | {:.3} | {:.0} % | {kept} | {minutes} |",
            e["mean_displacement_m"].as_f64().unwrap_or(f64::NAN),
            e["mean_height_m"].as_f64().unwrap_or(f64::NAN),
            100.0 * e["success_rate"].as_f64().unwrap_or(f64::NAN),
        ));
        runs.push((name, dir));
    }
    let plot = o.out.join("ablation.svg");
    crate::plots::draw_comparison(&plot, &runs, Some(o.max_episodes as usize))?;
    let mut table = String::from(
        "| variant | what | eval displacement, m | eval height, m | success | best kept at episode | training, min |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        table.push_str(&r);
        table.push('\n');
    }
    std::fs::write(o.out.join("ablation.md"), &table)?;
    print!("{table}");
    println!("{}", plot.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_replace_keys_and_add_tables() {
        let base = "[reward]\nlambda = \"signed\"\nw_pos = 50.0\n";
        let t = variant_config(
            base,
            &[("reward", "lambda", "\"off\""), ("icm", "enabled", "false")],
            Path::new("x.toml"),
        )
        .unwrap();
        let doc: toml::Table = toml::from_str(&t).unwrap();
        assert_eq!(doc["reward"]["lambda"].as_str(), Some("off"));
        assert_eq!(doc["reward"]["w_pos"].as_float(), Some(50.0));
        assert_eq!(doc["icm"]["enabled"].as_bool(), Some(false));
        // Every preset's overrides give a config the environment and the learner accept.
        let default = std::fs::read_to_string(tgpo_proto::config::resolve_asset(Path::new(
            "assets/configs/default.toml",
        )))
        .unwrap();
        for (name, _, ov) in VARIANTS {
            let t = variant_config(&default, ov, Path::new("default.toml")).unwrap();
            tgpo_proto::config::Config::from_toml(&t, Path::new(name))
                .unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
}
