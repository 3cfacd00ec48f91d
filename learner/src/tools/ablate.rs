//! `learner ablate`: trains variants of one config with the same seed and episode budget, one
//! after the other (each a full `learner --config` run with local actors), evaluates each run's
//! best policy with `actor eval`, and plots their take-off returns together (Fig. 11).
//!
//! A variant is a named set of config overrides (`VARIANTS`: the paper's ablations and the
//! docs/METHOD.md §6A repairs switched off one at a time) or `NAME=FILE`, another config file. A variant
//! whose run folder already holds its budget is not trained again, so an interrupted ablation
//! continues where it stopped.

use std::path::{Path, PathBuf};

use crate::service::run_dir::RunPaths;
use crate::tools::validations::{first_past_bar, kept_in_order, pick_from_log, read_validations, Reached};
use std::process::Command;

use anyhow::Context;
use tgpo_proto::config::{Bar, Config, Judge};

/// (name, what it is, overrides as (table, key, TOML value)).
pub(crate) type Variant = (&'static str, &'static str, &'static [(&'static str, &'static str, &'static str)]);

pub(crate) const VARIANTS: &[Variant] = &[
    ("full", "the config as given", &[]),
    ("no_tg", "without target-guided factor (λ ≡ 1, μ off)", &[("reward", "lambda", "\"off\"")]),
    ("no_icm", "without ICM (r_c ≡ 0)", &[("icm", "enabled", "false")]),
    ("no_both", "without both", &[("reward", "lambda", "\"off\""), ("icm", "enabled", "false")]),
    (
        "nominal",
        "trained and validated on the nominal model only (docs/METHOD.md §9)",
        &[("perturb", "train", "false"), ("training", "validate_perturbed_jumps", "0")],
    ),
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
            ("sac", "n_step", "1"),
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
        "aim_past",
        "an excess past the target costs half a shortfall in r_pos (§6)",
        &[("reward", "overshoot_weight", "0.5")],
    ),
    ("paper_returns", "one-step targets, eq. (6) (§7)", &[("sac", "n_step", "1")]),
    (
        "paper_sigma",
        "ς_z = 1 as Table 2: height weighs 2/3 of distance in r_pos (§6)",
        &[("reward", "sigma_z", "1.0")],
    ),
    (
        "paper_landed",
        "landed only inside eq. (17)'s [−10°, 20°] (§6A.5)",
        &[("task", "landed_pitch_deg", "[-10.0, 20.0]")],
    ),
    (
        "paper_settle",
        "the phase ends at touch-down: no settle window, no r_stand in training (§5)",
        &[
            ("task", "train_settle_s", "0.0"),
            ("task", "train_fall_charges", "\"take_off\""),
            ("reward", "w_stand", "0.0"),
        ],
    ),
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
            ("task", "train_fall_charges", "\"take_off\""),
            ("reward", "w_stand", "0.0"),
            ("sac", "n_step", "1"),
            ("reward", "lambda", "\"paper\""),
            ("reward", "traj_scale", "\"paper\""),
            ("reward", "pitch_unit", "\"deg\""),
            ("reward", "pos_baseline", "\"none\""),
            ("icm", "reward_scale", "1.0"),
            ("reward", "sigma_z", "1.0"),
            ("sac", "backup_entropy", "true"),
            ("sac", "lr_actor", "5e-4"),
            ("sac", "lr_critic", "1e-3"),
            ("sac", "lr_alpha", "5e-4"),
            ("sac", "critic_layer_norm", "false"),
            ("perturb", "train", "false"),
            ("training", "validate_perturbed_jumps", "0"),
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
    /// Seeds of each variant (`training.seed`); empty: the config's own, one run per variant
    /// in `OUT/VARIANT/` (else `OUT/VARIANT/sSEED/`).
    pub seeds: Vec<u64>,
    /// Judge each run's validations again with this judge: the kept policy is its pick from
    /// `validation.csv` and `checkpoints/passing/` (every ablation run keeps its passing
    /// policies), tested into `eval-judge-NAME/`. None: the run's own kept policy.
    pub judge: Option<Judge>,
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

fn read_json(p: &Path) -> Option<serde_json::Value> {
    std::fs::read_to_string(p).ok().and_then(|t| serde_json::from_str(&t).ok())
}

/// An `actor eval` of `policy` into `out`: (displacement m, height m, success rate).
fn evaluate(actor: &Path, policy: &Path, jumps: usize, out: &Path) -> anyhow::Result<(f64, f64, f64)> {
    let status = Command::new(actor)
        .arg("eval")
        .arg("--checkpoint")
        .arg(policy)
        .arg("--jumps")
        .arg(jumps.to_string())
        .arg("--out")
        .arg(out)
        .stdout(std::process::Stdio::null())
        .status()?;
    anyhow::ensure!(status.success(), "actor eval of {} exited with {status}", policy.display());
    let e = read_json(&out.join("table.json")).with_context(|| format!("{}/table.json", out.display()))?;
    let f = |k: &str| e[k].as_f64().unwrap_or(f64::NAN);
    Ok((f("mean_displacement_m"), f("mean_height_m"), f("success_rate")))
}

/// The first policy the run kept that passes the bar on `o.jumps` test jumps (None: none
/// did): the kept validations past the bar in order (each in `checkpoints/passing/`), tested
/// into `DIR/eval-first-pass/vVERSION/` until one passes, at most [`FIRST_PASS_TRIES`].
fn first_passing_kept(
    o: &AblateOptions,
    actor: &Path,
    dir: &Path,
    cfg: &Config,
) -> anyhow::Result<Option<Reached>> {
    let paths = RunPaths::new(dir);
    let records = read_validations(cfg, &paths.validation())?;
    let candidates = kept_in_order(records, cfg.training.judge).into_iter().filter(|r| r.passes_bar);
    for r in candidates.take(FIRST_PASS_TRIES) {
        let policy = paths.passing_policy(r.policy_version);
        if !policy.exists() {
            continue; // a run trained without keep_passing
        }
        let out = dir.join("eval-first-pass").join(format!("v{}", r.policy_version));
        let (x, z, s) = evaluate(actor, &policy, o.jumps, &out)?;
        if cfg.training.bar.passes(x, z, s) {
            return Ok(Some((&r).into()));
        }
    }
    Ok(None)
}

/// Kept policies past the bar tested for the first one that passes on the test jumps.
const FIRST_PASS_TRIES: usize = 8;

/// One trained and evaluated run.
struct SeedRun {
    variant: String,
    seed: Option<u64>,
    dir: PathBuf,
    /// The kept (best validated, else final) and the final policy on the test seeds.
    kept: (f64, f64, f64),
    last: (f64, f64, f64),
    minutes: Option<f64>,
    /// The first validation past the bar, and the first kept policy past it on the test jumps.
    to_bar: Option<Reached>,
    to_pass: Option<Reached>,
    kept_at_episode: Option<u64>,
}

/// A variant's name, what it is, its config text and the file a config error is in.
fn resolve_variant(
    v: &str,
    base: &str,
    o: &AblateOptions,
) -> anyhow::Result<(String, String, String, PathBuf)> {
    Ok(match v.split_once('=') {
        Some((name, file)) => {
            let t = std::fs::read_to_string(file).with_context(|| format!("variant {name}: {file}"))?;
            (name.to_string(), format!("config {file}"), t, PathBuf::from(file))
        }
        None => {
            let (name, what, ov) = VARIANTS.iter().find(|(n, _, _)| *n == v).with_context(|| {
                let names: Vec<_> = VARIANTS.iter().map(|(n, _, _)| *n).collect();
                format!("unknown variant {v:?}: expected NAME=FILE or one of {}", names.join(", "))
            })?;
            (name.to_string(), what.to_string(), variant_config(base, ov, &o.config)?, o.config.clone())
        }
    })
}

/// Trains one run in `dir` to `o.max_episodes` (resuming one that stopped short), with the
/// learner binary `learner`; records its minutes in `trained.json`.
fn train_one(
    learner: &Path,
    o: &AblateOptions,
    label: &str,
    what: &str,
    dir: &Path,
    cfg_path: &Path,
) -> anyhow::Result<()> {
    let done = episodes_done(dir);
    if done >= o.max_episodes {
        eprintln!("== {label}: {} episodes already in {}", done, dir.display());
        return Ok(());
    }
    let started = std::time::Instant::now();
    eprintln!("== {label}: {what} ({} episodes)", o.max_episodes);
    let mut cmd = Command::new(learner);
    cmd.arg("--config").arg(cfg_path).arg("--local-actors").arg(o.local_actors.to_string());
    cmd.arg("--run-dir").arg(dir).arg("--max-episodes").arg(o.max_episodes.to_string());
    // Its own port and no metrics: another run may share the host.
    cmd.args(["--addr", "127.0.0.1:0", "--metrics-addr", ""]);
    if done > 0 {
        cmd.arg("--resume");
    }
    let status = cmd.status().with_context(|| format!("{label}: starting the learner"))?;
    anyhow::ensure!(status.success(), "{label}: the learner exited with {status}");
    let minutes = started.elapsed().as_secs_f64() / 60.0;
    std::fs::write(dir.join("trained.json"), serde_json::json!({ "minutes": minutes }).to_string())?;
    Ok(())
}

/// The policy a run keeps, as for the main run (docs/RESULTS.md): its best policy, or with
/// `--judge` the one that judge picks from its validations; the final one if it kept none (no
/// landed jump). With the episode it was kept at and where its evaluation goes.
fn kept_policy(
    o: &AblateOptions,
    dir: &Path,
    cfg: &Config,
    label: &str,
) -> anyhow::Result<(PathBuf, Option<u64>, PathBuf)> {
    let paths = RunPaths::new(dir);
    let (best, last_policy) = (paths.best_policy(), paths.latest().policy());
    let best_record = read_json(&paths.best_record());
    let Some(judge) = o.judge else {
        let kept = if best.exists() { best } else { last_policy };
        return Ok((kept, best_record.and_then(|v| v["episodes"].as_u64()), dir.join("eval")));
    };
    let eval_dir = dir.join(format!("eval-judge-{}", judge.as_str()));
    let Some(r) = pick_from_log(cfg, &paths.validation(), judge)? else {
        return Ok((last_policy, None, eval_dir));
    };
    let is_best = best_record.and_then(|v| v["policy_version"].as_u64()) == Some(r.policy_version);
    let p = if is_best { best } else { paths.passing_policy(r.policy_version) };
    anyhow::ensure!(
        p.exists(),
        "{label}: judge {} keeps policy version {}, which the run did not keep \
         ({} is missing: train with training.keep_passing = true)",
        judge.as_str(),
        r.policy_version,
        p.display()
    );
    Ok((p, Some(r.episodes), eval_dir))
}

/// The runs' take-off returns together (Fig. 11): one curve a run, or over seeds a band a
/// variant.
fn plot_runs(
    o: &AblateOptions,
    runs: &[SeedRun],
    described: &[(String, String)],
    plot: &Path,
) -> anyhow::Result<()> {
    if o.seeds.is_empty() {
        let curves: Vec<(String, PathBuf)> = runs
            .iter()
            .map(|r| (r.seed.map_or(r.variant.clone(), |s| format!("{} s{s}", r.variant)), r.dir.clone()))
            .collect();
        return crate::tools::plots::draw_comparison(plot, &curves, Some(o.max_episodes as usize));
    }
    let variants: Vec<crate::tools::plots::SeedCurves> = described
        .iter()
        .map(|(name, _)| crate::tools::plots::SeedCurves {
            variant: name.clone(),
            dirs: runs.iter().filter(|r| &r.variant == name).map(|r| r.dir.clone()).collect(),
        })
        .collect();
    crate::tools::plots::draw_seeds(plot, &variants, o.max_episodes as usize)
}

pub fn run(o: &AblateOptions) -> anyhow::Result<()> {
    // Resolved once: a rebuild during a long ablation replaces the file, and the running
    // process's own path then reads "(deleted)".
    let learner = std::env::current_exe()?;
    let actor = sibling("actor")?;
    let base = std::fs::read_to_string(&o.config).with_context(|| format!("{}", o.config.display()))?;
    // The base config's bar judges every variant's runs alike.
    let bar = Config::from_toml(&base, &o.config)?.training.bar;
    std::fs::create_dir_all(&o.out)?;
    let seeds: Vec<Option<u64>> =
        if o.seeds.is_empty() { vec![None] } else { o.seeds.iter().map(|s| Some(*s)).collect() };
    let (mut runs, mut described) = (Vec::new(), Vec::new());
    for v in &o.variants {
        let (name, what, text, src) = resolve_variant(v, &base, o)?;
        described.push((name.clone(), what.clone()));
        for &seed in &seeds {
            // Every run keeps its passing policies, so that it can be judged again (`--judge`).
            let keep = ("training", "keep_passing", "true");
            let (dir, cfg_path, text) = match seed {
                None => (
                    o.out.join(&name),
                    o.out.join(format!("{name}.toml")),
                    variant_config(&text, &[keep], &src)?,
                ),
                Some(s) => (
                    o.out.join(&name).join(format!("s{s}")),
                    o.out.join(format!("{name}-s{s}.toml")),
                    variant_config(&text, &[("training", "seed", &s.to_string()), keep], &src)?,
                ),
            };
            let label = seed.map_or(name.clone(), |s| format!("{name} seed {s}"));
            std::fs::write(&cfg_path, &text)?;
            train_one(&learner, o, &label, &what, &dir, &cfg_path)?;
            let cfg = Config::from_toml(&text, &cfg_path)?;
            let (kept_policy, kept_at_episode, eval_dir) = kept_policy(o, &dir, &cfg, &label)?;
            let kept = evaluate(&actor, &kept_policy, o.jumps, &eval_dir)?;
            let last =
                evaluate(&actor, &RunPaths::new(&dir).latest().policy(), o.jumps, &dir.join("eval-final"))?;
            runs.push(SeedRun {
                variant: name.clone(),
                seed,
                minutes: read_json(&dir.join("trained.json")).and_then(|v| v["minutes"].as_f64()),
                to_bar: first_past_bar(&read_validations(&cfg, &RunPaths::new(&dir).validation())?),
                to_pass: first_passing_kept(o, &actor, &dir, &cfg)?,
                kept_at_episode,
                dir,
                kept,
                last,
            });
        }
    }
    let plot = o.out.join("ablation.svg");
    plot_runs(o, &runs, &described, &plot)?;
    let table = if o.seeds.is_empty() {
        single_table(&runs, &described)
    } else {
        seeds_tables(&runs, &described, o, &bar)?
    };
    std::fs::write(out_file(o, "ablation", "md"), &table)?;
    print!("{table}");
    println!("{}", plot.display());
    Ok(())
}

/// `OUT/STEM.EXT`, or `OUT/STEM-judge-NAME.EXT` when the runs are judged again.
fn out_file(o: &AblateOptions, stem: &str, ext: &str) -> PathBuf {
    match o.judge {
        None => o.out.join(format!("{stem}.{ext}")),
        Some(j) => o.out.join(format!("{stem}-judge-{}.{ext}", j.as_str())),
    }
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or("–".into(), |m| format!("{m:.1}"))
}

/// One run per variant: the table as before seeds.
fn single_table(runs: &[SeedRun], described: &[(String, String)]) -> String {
    let mut t = String::from(
        "| variant | what | eval displacement, m | eval height, m | success | best kept at episode | training, min |\n|---|---|---|---|---|---|---|\n",
    );
    for (r, (_, what)) in runs.iter().zip(described) {
        t.push_str(&format!(
            "| {} | {what} | {:.3} | {:.3} | {:.0} % | {} | {} |\n",
            r.variant,
            r.kept.0,
            r.kept.1,
            100.0 * r.kept.2,
            r.kept_at_episode.map_or("–".into(), |e| e.to_string()),
            fmt_opt(r.minutes)
        ));
    }
    t
}

/// Per seed: `seeds.csv` (written) and the Markdown table's rows. "To bar": the first
/// validation past the bar; "to pass": the first kept policy past it on the test jumps.
fn per_seed_rows(runs: &[SeedRun], bar: &Bar) -> (String, String) {
    let mut csv = String::from(
        "variant,seed,kept_displacement_m,kept_height_m,kept_success,final_displacement_m,final_height_m,final_success,minutes_to_bar,episodes_to_bar,minutes_to_pass,episodes_to_pass,env_steps_to_pass,training_minutes,kept_at_episode\n",
    );
    let mut t = String::from(
        "| variant | seed | kept: displacement, height, success | final: displacement, height, success | kept passes | final passes | min to bar | to a passing kept policy: min, episodes, env steps |\n|---|---|---|---|---|---|---|---|\n",
    );
    let opt = |v: Option<f64>| v.map_or(String::new(), |m| format!("{m:.2}"));
    let count = |v: Option<u64>| v.map_or(String::new(), |n| n.to_string());
    for r in runs {
        let s = r.seed.unwrap_or_default();
        let (bar_at, pass_at) = (r.to_bar, r.to_pass);
        csv.push_str(&format!(
            "{},{s},{:.4},{:.4},{:.3},{:.4},{:.4},{:.3},{},{},{},{},{},{},{}\n",
            r.variant,
            r.kept.0,
            r.kept.1,
            r.kept.2,
            r.last.0,
            r.last.1,
            r.last.2,
            opt(bar_at.map(|b| b.minutes)),
            count(bar_at.map(|b| b.episodes)),
            opt(pass_at.map(|b| b.minutes)),
            count(pass_at.map(|b| b.episodes)),
            count(pass_at.map(|b| b.env_steps)),
            opt(r.minutes),
            count(r.kept_at_episode)
        ));
        let yes = |p: (f64, f64, f64)| if bar.passes(p.0, p.1, p.2) { "yes" } else { "no" };
        let pass =
            pass_at.map_or("–".into(), |p| format!("{:.1}, {}, {}", p.minutes, p.episodes, p.env_steps));
        t.push_str(&format!(
            "| {} | {s} | {:.3} m, {:.3} m, {:.0} % | {:.3} m, {:.3} m, {:.0} % | {} | {} | {} | {pass} |\n",
            r.variant,
            r.kept.0,
            r.kept.1,
            100.0 * r.kept.2,
            r.last.0,
            r.last.1,
            100.0 * r.last.2,
            yes(r.kept),
            yes(r.last),
            fmt_opt(bar_at.map(|b| b.minutes))
        ));
    }
    (csv, t)
}

fn seeds_tables(
    runs: &[SeedRun],
    described: &[(String, String)],
    o: &AblateOptions,
    bar: &Bar,
) -> anyhow::Result<String> {
    let (csv, mut t) = per_seed_rows(runs, bar);
    std::fs::write(out_file(o, "seeds", "csv"), csv)?;
    t.push_str(
        "\nInterquartile mean [95 % bootstrap interval] over seeds (a run that never got there counts as the whole budget: its minutes, its episodes):\n\n| variant | what | seeds | kept height, m | kept displacement, m | kept success | final height, m | min to bar | kept pass | final pass | median kept: displacement, height | median min to bar | median to a passing kept policy: min, episodes |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut summary = serde_json::Map::new();
    for (name, what) in described {
        let rs: Vec<&SeedRun> = runs.iter().filter(|r| &r.variant == name).collect();
        let col = |f: &dyn Fn(&SeedRun) -> f64| rs.iter().map(|r| f(r)).collect::<Vec<f64>>();
        let budget = rs.iter().filter_map(|r| r.minutes).fold(0.0f64, f64::max);
        let episodes = o.max_episodes as f64;
        use crate::tools::stats::summarize;
        let figures = [
            ("kept_height_m", summarize(&col(&|r| r.kept.1))),
            ("kept_displacement_m", summarize(&col(&|r| r.kept.0))),
            ("kept_success", summarize(&col(&|r| r.kept.2))),
            ("final_height_m", summarize(&col(&|r| r.last.1))),
            ("minutes_to_bar", summarize(&col(&|r| r.to_bar.map_or(budget, |b| b.minutes)))),
            ("minutes_to_pass", summarize(&col(&|r| r.to_pass.map_or(budget, |b| b.minutes)))),
            ("episodes_to_pass", summarize(&col(&|r| r.to_pass.map_or(episodes, |b| b.episodes as f64)))),
        ];
        let cell =
            |s: &crate::tools::stats::Summary| format!("{:.3} [{:.3}, {:.3}]", s.iqm, s.ci_low, s.ci_high);
        let kept_pass = rs.iter().filter(|r| bar.passes(r.kept.0, r.kept.1, r.kept.2)).count();
        let final_pass = rs.iter().filter(|r| bar.passes(r.last.0, r.last.1, r.last.2)).count();
        t.push_str(&format!(
            "| {name} | {what} | {} | {} | {} | {} | {} | {} | {kept_pass} of {n} | {final_pass} of {n} | {:.3} m, {:.3} m | {:.1} | {:.1}, {:.0} |\n",
            rs.len(),
            cell(&figures[0].1),
            cell(&figures[1].1),
            cell(&figures[2].1),
            cell(&figures[3].1),
            cell(&figures[4].1),
            figures[1].1.median,
            figures[0].1.median,
            figures[4].1.median,
            figures[5].1.median,
            figures[6].1.median,
            n = rs.len()
        ));
        let mut m = serde_json::Map::new();
        for (k, s) in figures {
            m.insert(k.into(), serde_json::to_value(s)?);
        }
        m.insert("kept_pass".into(), kept_pass.into());
        m.insert("final_pass".into(), final_pass.into());
        summary.insert(name.clone(), m.into());
    }
    std::fs::write(out_file(o, "seeds", "json"), serde_json::to_string_pretty(&summary)?)?;
    Ok(t)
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
