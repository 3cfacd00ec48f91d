//! `actor eval`: test jumps with the mean action from seeded resets, measured as the paper's
//! Table 3 (displacement, height above stance, lift-off and landing pitch, success), written as
//! Markdown and JSON, with COM trajectories (Fig. 13), pitch over control steps (Fig. 14) and
//! frames of one jump as side-view stick figures (Fig. 12), as SVG.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use plotters::prelude::*;
use serde::Serialize;

use crate::config::{Config, ValidateWorlds};
use crate::sim::robot::{Leg, RobotModel};
use crate::sim::variation::{Strata, Variation};
use crate::sim::world::Moment;
use crate::task::env::{Failure, JumpEnv};
use rand::SeedableRng;
use tgpo_proto::policy::PolicySet;

#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// A weights blob (`checkpoints/policy.safetensors`, `assets/policies/*.safetensors`).
    pub checkpoint: PathBuf,
    /// The environment config; default: `config.toml` of the run the checkpoint is in, else
    /// the built-in defaults.
    pub config: Option<PathBuf>,
    pub jumps: usize,
    pub seed: u64,
    pub out: PathBuf,
    /// Also draw the first jump as `jump.gif` and its highest moment as `jump.png`.
    pub gif: bool,
    /// The target of every jump (`--target`), instead of the config's.
    pub target: Option<[f32; 2]>,
}

/// One test jump (Table 3's columns) and its trajectory.
#[derive(Debug, Clone, Serialize)]
pub struct JumpRecord {
    pub seed: u64,
    /// The jump's target (x_d, z_d), m.
    pub(crate) target: [f32; 2],
    /// x_i, m: the flight as measured from lift-off, landed or not (`EpisodeSummary::flight`).
    pub displacement_m: f32,
    /// z_i: COM height above stance, m.
    pub height_m: f32,
    pub(crate) lift_off_pitch_deg: Option<f32>,
    pub(crate) landing_pitch_deg: Option<f32>,
    /// The deepest any foot sank below the ground's surface during the episode, m (`Sim::foot_sink`,
    /// once per control step).
    pub(crate) foot_sink_m: f32,
    pub(crate) success: bool,
    /// Why it failed (which body touched, the pitch reached, no lift-off, no touch-down).
    pub failure: Option<String>,
    /// The failure's kind (`Failure::kind`), for counting.
    #[serde(skip)]
    pub failure_kind: Option<&'static str>,
    /// The body that touched the ground, where that is why it failed.
    #[serde(skip)]
    pub touched: Option<String>,
    #[serde(skip)]
    pub(crate) com: Vec<(f32, f32)>,
    #[serde(skip)]
    pub(crate) pitch_deg: Vec<f32>,
}

#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub policy_version: u64,
    pub mean_displacement_m: f32,
    pub(crate) std_displacement_m: f32,
    pub mean_height_m: f32,
    pub(crate) std_height_m: f32,
    pub success_rate: f32,
    /// The mean over jumps of each jump's deepest foot sink, m.
    pub mean_foot_sink_m: f32,
    /// Failed jumps by cause: `no_lift_off`, `no_touch_down`, `contact`, `pitch`, `fell`.
    pub failures: BTreeMap<&'static str, usize>,
    /// The `contact` failures by the body that touched (`FR_calf`, `trunk`, ...).
    pub touched: BTreeMap<String, usize>,
    pub jumps: Vec<JumpRecord>,
}

/// Side-view segments of one moment: trunk and the two left legs, (x, z) pairs.
pub(crate) type Frame = Vec<[(f32, f32); 2]>;

/// What was recorded of the first jump, every control step.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// Side-view stick figures (`frames.svg`).
    pub(crate) frames: Vec<Frame>,
    /// The colliders where they were (`jump.gif`).
    pub moments: Vec<Moment>,
}

impl Recording {
    fn record(&mut self, env: &JumpEnv) {
        self.frames.push(frame(env));
        self.moments.push(Moment { solids: env.sim().solids(), phase: env.phase() });
    }
}

fn mean_std(v: &[f32]) -> (f32, f32) {
    let n = v.len().max(1) as f32;
    let m = v.iter().sum::<f32>() / n;
    (m, (v.iter().map(|x| (x - m).powi(2)).sum::<f32>() / n).sqrt())
}

fn frame(env: &JumpEnv) -> Frame {
    let s = env.sim();
    let xz = |v: rapier3d::math::Vector| (v.x, v.z);
    let mut segs = vec![[xz(s.joint_position(Leg::RL, 0)), xz(s.joint_position(Leg::FL, 0))]];
    let feet = s.foot_positions();
    for leg in [Leg::FL, Leg::RL] {
        let foot = feet[crate::sim::world::leg_index(leg)];
        segs.push([xz(s.joint_position(leg, 1)), xz(s.joint_position(leg, 2))]);
        segs.push([xz(s.joint_position(leg, 2)), xz(foot)]);
    }
    segs
}

/// Runs the test jumps on the nominal model; the first jump is recorded for the figures.
pub fn evaluate(
    policies: &PolicySet,
    cfg: &Config,
    jumps: usize,
    seed: u64,
) -> anyhow::Result<(EvalReport, Recording)> {
    evaluate_perturbed(policies, cfg, jumps, seed, World::Nominal)
}

/// Salt for the drawn worlds' strata, apart from the jumps' own seeds.
const STRATA_SALT: u64 = 0x5754_5241_5441;

/// The world of each test jump (docs/METHOD.md §9).
#[derive(Debug, Clone, Copy)]
pub enum World<'a> {
    /// The config's own model.
    Nominal,
    /// The nominal model with one perturbation (name, value) (`actor eval --perturb`).
    One(&'a str, f32),
    /// Every perturbation drawn from `[perturb]`'s ranges, per jump from its seed, or the
    /// jumps' worlds a Latin hypercube over them (the validation's perturbed jumps,
    /// `training.validate_perturbed_jumps`, `validate_worlds`; docs/METHOD.md §9).
    Drawn(ValidateWorlds),
}

/// Runs the test jumps in `world`; a push's direction and time, and a drawn world, come from
/// each jump's seed.
pub fn evaluate_perturbed(
    policies: &PolicySet,
    cfg: &Config,
    jumps: usize,
    seed: u64,
    world: World,
) -> anyhow::Result<(EvalReport, Recording)> {
    let model = Arc::new(RobotModel::load(&cfg.urdf_path())?);
    let mut env = JumpEnv::new(cfg, model, true);
    let mut records = Vec::new();
    let mut rec = Recording::default();
    let strata = matches!(world, World::Drawn(ValidateWorlds::Stratified))
        .then(|| Strata::new(jumps, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ STRATA_SALT)));
    for j in 0..jumps {
        let s = seed.wrapping_add(j as u64);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s);
        match world {
            World::Nominal => {}
            World::One(name, value) => {
                let v = Variation::one(cfg, name, value, &mut rng).map_err(anyhow::Error::msg)?;
                env.set_variation(Some(v));
            }
            World::Drawn(_) => env.set_variation(Some(match &strata {
                Some(strata) => Variation::sample_stratum(cfg, strata, j, &mut rng),
                None => Variation::sample(cfg, &mut rng),
            })),
        }
        let mut obs = env.reset(s);
        let start = env.sim().trunk_com();
        let (mut com, mut pitch) = (vec![(0.0, start.z)], vec![env.sim().pitch().to_degrees()]);
        let mut sink = env.sim().foot_sink();
        if j == 0 {
            rec.record(&env);
        }
        while let Some(phase) = env.phase() {
            let a = policies.get(phase).mean_action(&obs.scaled());
            obs = env.step(&a).obs;
            let c = env.sim().trunk_com();
            com.push((c.x - start.x, c.z));
            pitch.push(env.sim().pitch().to_degrees());
            sink = sink.max(env.sim().foot_sink());
            if j == 0 {
                rec.record(&env);
            }
        }
        let ep = env.take_episode().context("a finished episode")?;
        let sm = &ep.summary;
        records.push(JumpRecord {
            seed: s,
            target: sm.target,
            displacement_m: sm.flight[0],
            height_m: sm.flight[1],
            lift_off_pitch_deg: sm.lift_off.map(|l| l.pitch.to_degrees()),
            landing_pitch_deg: sm.touch_down.map(|t| t.pitch.to_degrees()),
            foot_sink_m: sink,
            success: sm.success.unwrap_or(false),
            failure: sm.failure.as_ref().map(|f| f.to_string()),
            failure_kind: sm.failure.as_ref().map(|f| f.kind()),
            touched: match &sm.failure {
                Some(Failure::Contact(body)) => Some(body.clone()),
                _ => None,
            },
            com,
            pitch_deg: pitch,
        });
    }
    Ok((EvalReport::of(policies.version, records), rec))
}

impl EvalReport {
    /// The figures of `jumps` made by policy `policy_version`.
    pub(crate) fn of(policy_version: u64, jumps: Vec<JumpRecord>) -> Self {
        let (md, sd) = mean_std(&jumps.iter().map(|r| r.displacement_m).collect::<Vec<_>>());
        let (mh, sh) = mean_std(&jumps.iter().map(|r| r.height_m).collect::<Vec<_>>());
        let success_rate = jumps.iter().filter(|r| r.success).count() as f32 / jumps.len().max(1) as f32;
        let mean_foot_sink_m = jumps.iter().map(|r| r.foot_sink_m).sum::<f32>() / jumps.len().max(1) as f32;
        let failures = tally(jumps.iter().filter_map(|r| r.failure_kind));
        let touched = tally(jumps.iter().filter_map(|r| r.touched.clone()));
        Self {
            policy_version,
            mean_displacement_m: md,
            std_displacement_m: sd,
            mean_height_m: mh,
            std_height_m: sh,
            success_rate,
            mean_foot_sink_m,
            failures,
            touched,
            jumps,
        }
    }
}

/// How many times each item occurs.
fn tally<K: Ord>(items: impl Iterator<Item = K>) -> BTreeMap<K, usize> {
    let mut counts = BTreeMap::new();
    for k in items {
        *counts.entry(k).or_insert(0) += 1;
    }
    counts
}

pub fn table_markdown(r: &EvalReport) -> String {
    let deg = |v: Option<f32>| v.map_or("–".to_string(), |d| format!("{d:.1}°"));
    let mut s = format!(
        "Test jumps of policy version {} (mean action, seeded resets), as the paper's Table 3.\n\n\
         | jump | seed | displacement x_i (m) | height z_i (m) | target (x_d, z_d) | lift-off pitch | landing pitch | deepest foot sink | success |\n|---|---|---|---|---|---|---|---|---|\n",
        r.policy_version
    );
    for (i, j) in r.jumps.iter().enumerate() {
        s += &format!(
            "| {} | {} | {:.3} | {:.3} | ({:.2}, {:.2}) | {} | {} | {:.1} cm | {} |\n",
            i + 1,
            j.seed,
            j.displacement_m,
            j.height_m,
            j.target[0],
            j.target[1],
            deg(j.lift_off_pitch_deg),
            deg(j.landing_pitch_deg),
            100.0 * j.foot_sink_m,
            match (&j.failure, j.success) {
                (_, true) => "yes".to_string(),
                (Some(why), false) => format!("no: {why}"),
                (None, false) => "no".to_string(),
            }
        );
    }
    s += &format!(
        "| **mean ± sd** | | **{:.3} ± {:.3}** | **{:.3} ± {:.3}** | | | | {:.1} cm | **{:.0} %** |\n",
        r.mean_displacement_m,
        r.std_displacement_m,
        r.mean_height_m,
        r.std_height_m,
        100.0 * r.mean_foot_sink_m,
        100.0 * r.success_rate
    );
    if !r.failures.is_empty() {
        let causes: Vec<String> = r.failures.iter().map(|(k, n)| format!("{k} {n}")).collect();
        s += &format!("\nFailed jumps by cause: {}.\n", causes.join(", "));
    }
    s
}

const COLORS: [RGBColor; 5] = [RED, BLUE, GREEN, MAGENTA, RGBColor(230, 140, 0)];

fn plot_lines(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    series: &[Vec<(f32, f32)>],
) -> anyhow::Result<()> {
    let pts = series.iter().flatten();
    let (x0, x1, y0, y1) = pts.fold((f32::MAX, f32::MIN, f32::MAX, f32::MIN), |(a, b, c, d), (x, y)| {
        (a.min(*x), b.max(*x), c.min(*y), d.max(*y))
    });
    let (px, py) = (((x1 - x0) * 0.05).max(1e-3), ((y1 - y0) * 0.1).max(1e-3));
    let root = SVGBackend::new(path, (800, 450)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d((x0 - px)..(x1 + px), (y0 - py)..(y1 + py))?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).draw()?;
    for (k, s) in series.iter().enumerate() {
        chart.draw_series(LineSeries::new(s.iter().copied(), &COLORS[k % COLORS.len()]))?;
    }
    root.present()?;
    Ok(())
}

/// Writes table.md, table.json, com.svg (Fig. 13), pitch.svg (Fig. 14), frames.svg (Fig. 12).
pub(crate) fn write(report: &EvalReport, frames: &[Frame], out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join("table.md"), table_markdown(report))?;
    std::fs::write(out.join("table.json"), serde_json::to_string_pretty(report)?)?;
    let five: Vec<&JumpRecord> = report.jumps.iter().take(5).collect();
    let com: Vec<_> = five.iter().map(|j| j.com.clone()).collect();
    plot_lines(
        &out.join("com.svg"),
        "COM trajectories of 5 test jumps (Fig. 13)",
        "x from start (m)",
        "COM height (m)",
        &com,
    )?;
    let pitch: Vec<_> =
        five.iter().map(|j| j.pitch_deg.iter().enumerate().map(|(i, p)| (i as f32, *p)).collect()).collect();
    plot_lines(
        &out.join("pitch.svg"),
        "Pitch over control steps (Fig. 14)",
        "control step",
        "pitch (deg)",
        &pitch,
    )?;
    // Frames: every 8th control step, drawn where they happened, darker as time goes on.
    let picked: Vec<&Frame> = frames.iter().step_by(8).collect();
    let pts = picked.iter().flat_map(|f| f.iter().flat_map(|s| s.iter()));
    let (x0, x1, z1) =
        pts.fold((f32::MAX, f32::MIN, 0f32), |(a, b, c), (x, z)| (a.min(*x), b.max(*x), c.max(*z)));
    let frames_path = out.join("frames.svg");
    let root = SVGBackend::new(&frames_path, (1000, 350)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("Frames of one jump, side view, every 8 control steps (Fig. 12)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(45)
        .build_cartesian_2d((x0 - 0.1)..(x1 + 0.1), 0f32..(z1 + 0.1))?;
    chart.configure_mesh().x_desc("x (m)").y_desc("z (m)").draw()?;
    for (k, f) in picked.iter().enumerate() {
        let shade = (200.0 * (1.0 - k as f32 / picked.len().max(1) as f32)) as u8;
        let color = RGBColor(shade, shade, 255);
        for seg in f.iter() {
            chart.draw_series(LineSeries::new(seg.iter().copied(), color.stroke_width(2)))?;
        }
    }
    root.present()?;
    Ok(())
}

/// The checkpoint's policies and the evaluation's config.
pub fn load(opts: &EvalOptions) -> anyhow::Result<(PolicySet, Config)> {
    let blob =
        std::fs::read(&opts.checkpoint).with_context(|| format!("reading {}", opts.checkpoint.display()))?;
    let policies = PolicySet::from_blob(&blob).with_context(|| opts.checkpoint.display().to_string())?;
    let mut cfg = tgpo_proto::run_paths::config_for(&opts.checkpoint, opts.config.as_deref())?;
    if let Some(p_d) = opts.target {
        cfg.task.fix_target(p_d);
        cfg.validate().map_err(|e| anyhow::anyhow!("--target: {}: {}", e.key, e.reason))?;
    }
    Ok((policies, cfg))
}

/// `actor eval`: the test jumps, their table and figures in `opts.out`; the recording of the
/// first jump and the config it ran with.
pub fn run(opts: &EvalOptions) -> anyhow::Result<(EvalReport, Recording, Config)> {
    let (policies, cfg) = load(opts)?;
    let (report, rec) = evaluate(&policies, &cfg, opts.jumps, opts.seed)?;
    write(&report, &rec.frames, &opts.out)?;
    Ok((report, rec, cfg))
}
