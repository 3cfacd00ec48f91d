//! `actor eval --grid N`: a policy commanded over an N × N grid of the config's target range
//! (`task.x_d_range` × `task.z_d_range`, docs/METHOD.md §10), `--jumps` mean-action test jumps
//! per target from the same seeds: per-target table (`grid.md`), JSON (`grid.json`) and a
//! figure of commanded against achieved (x, z) (`grid.svg`). `actor eval --target X,Z` is the
//! one-target case of the ordinary evaluation.

use std::path::Path;

use plotters::prelude::*;
use serde::Serialize;

use crate::config::Config;
use crate::task::reward::Point;
use crate::tools::eval::{self, EvalReport};
use tgpo_proto::policy::PolicySet;

/// The success rate a target needs to count as met in the table and figure (the bar's).
const MET_SUCCESS: f32 = 0.9;

/// One commanded target and what its test jumps did.
#[derive(Debug, Clone, Serialize)]
pub struct GridTarget {
    pub(crate) x_d: f32,
    pub(crate) z_d: f32,
    /// Means over the target's jumps: x_i (the flight from lift-off) and z_i (height above
    /// stance), m, as `actor eval` measures them.
    pub(crate) mean_x_i: f32,
    pub(crate) mean_z_i: f32,
    /// Means of |x_i − x_d| and |z_i − z_d| over the jumps, m.
    pub(crate) mean_abs_error_x_m: f32,
    pub(crate) mean_abs_error_z_m: f32,
    /// Landed and standing, the share of the jumps.
    pub(crate) success: f32,
    pub(crate) jumps: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct GridReport {
    pub policy_version: u64,
    /// Whether the policy reads the target (a fixed-target policy is measured all the same).
    pub(crate) target_conditioned: bool,
    pub(crate) grid: usize,
    pub(crate) jumps_per_target: usize,
    pub(crate) seed: u64,
    /// Over every jump of every target.
    pub mean_abs_error_x_m: f32,
    pub mean_abs_error_z_m: f32,
    pub success_rate: f32,
    pub targets: Vec<GridTarget>,
}

/// `n` evenly spaced values from `lo` to `hi` (the midpoint when `n` is 1).
fn spaced([lo, hi]: [f32; 2], n: usize) -> Vec<f32> {
    if n <= 1 {
        return vec![0.5 * (lo + hi)];
    }
    (0..n).map(|i| lo + (hi - lo) * i as f32 / (n - 1) as f32).collect()
}

/// The grid's targets, x_d-major: an n × n grid over the config's ranges.
pub(crate) fn targets(cfg: &Config, n: usize) -> Vec<Point> {
    let t = &cfg.task;
    let zs = spaced(t.z_d_range, n);
    spaced(t.x_d_range, n).into_iter().flat_map(|x| zs.iter().map(move |z| [x, *z])).collect()
}

/// What one target's evaluation measured.
fn summarize(p_d: Point, r: &EvalReport) -> GridTarget {
    let n = r.jumps.len().max(1) as f32;
    let mean = |f: &dyn Fn(&eval::JumpRecord) -> f32| r.jumps.iter().map(f).sum::<f32>() / n;
    GridTarget {
        x_d: p_d[0],
        z_d: p_d[1],
        mean_x_i: r.mean_displacement_m,
        mean_z_i: r.mean_height_m,
        mean_abs_error_x_m: mean(&|j| (j.displacement_m - p_d[0]).abs()),
        mean_abs_error_z_m: mean(&|j| (j.height_m - p_d[1]).abs()),
        success: r.success_rate,
        jumps: r.jumps.len(),
    }
}

/// Evaluates `policies` at every target of the n × n grid; `progress(done, total)` after each.
pub fn run(
    policies: &PolicySet,
    cfg: &Config,
    n: usize,
    jumps: usize,
    seed: u64,
    progress: &dyn Fn(usize, usize),
) -> anyhow::Result<GridReport> {
    anyhow::ensure!(n >= 1 && jumps >= 1, "--grid and --jumps must be at least 1");
    let all = targets(cfg, n);
    let mut out = Vec::with_capacity(all.len());
    for (k, p_d) in all.iter().enumerate() {
        let mut c = cfg.clone();
        c.task.fix_target(*p_d);
        let (r, _) = eval::evaluate(policies, &c, jumps, seed)?;
        out.push(summarize(*p_d, &r));
        progress(k + 1, all.len());
    }
    let m = out.len().max(1) as f32;
    let mean = |f: &dyn Fn(&GridTarget) -> f32| out.iter().map(f).sum::<f32>() / m;
    Ok(GridReport {
        policy_version: policies.version,
        target_conditioned: policies.target_conditioned(),
        grid: n,
        jumps_per_target: jumps,
        seed,
        mean_abs_error_x_m: mean(&|t| t.mean_abs_error_x_m),
        mean_abs_error_z_m: mean(&|t| t.mean_abs_error_z_m),
        success_rate: mean(&|t| t.success),
        targets: out,
    })
}

pub fn table_markdown(r: &GridReport) -> String {
    let mut s = format!(
        "Policy version {} ({}) commanded over a {n} × {n} grid of targets, {} mean-action test \
         jumps per target from seed {}.\n\n\
         | x_d (m) | z_d (m) | mean x_i (m) | mean z_i (m) | mean abs error x (m) | mean abs error z (m) | success |\n\
         |---|---|---|---|---|---|---|\n",
        r.policy_version,
        if r.target_conditioned { "target-conditioned" } else { "a fixed-target policy" },
        r.jumps_per_target,
        r.seed,
        n = r.grid,
    );
    for t in &r.targets {
        s += &format!(
            "| {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} % |\n",
            t.x_d,
            t.z_d,
            t.mean_x_i,
            t.mean_z_i,
            t.mean_abs_error_x_m,
            t.mean_abs_error_z_m,
            100.0 * t.success
        );
    }
    s += &format!(
        "| **all** | | | | **{:.3}** | **{:.3}** | **{:.0} %** |\n",
        r.mean_abs_error_x_m,
        r.mean_abs_error_z_m,
        100.0 * r.success_rate
    );
    s
}

/// Commanded (circles) against achieved (dots at the end of each line), green where the
/// target's jumps stood at least 90 % of the time.
fn figure(r: &GridReport, path: &Path) -> anyhow::Result<()> {
    let pts = r.targets.iter().flat_map(|t| [(t.x_d, t.z_d), (t.mean_x_i, t.mean_z_i)]);
    let (x0, x1, z0, z1) = pts
        .fold((0f32, 0.1f32, 0f32, 0.1f32), |(a, b, c, d), (x, z)| (a.min(x), b.max(x), c.min(z), d.max(z)));
    let root = SVGBackend::new(path, (700, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Commanded (circles) against achieved (dots), {} jumps per target", r.jumps_per_target),
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d((x0 - 0.03)..(x1 + 0.05), (z0 - 0.03)..(z1 + 0.05))?;
    chart.configure_mesh().x_desc("forward x (m)").y_desc("height above stance z (m)").draw()?;
    for t in &r.targets {
        let color = if t.success >= MET_SUCCESS { RGBColor(0, 150, 60) } else { RED };
        let (c, a) = ((t.x_d, t.z_d), (t.mean_x_i, t.mean_z_i));
        chart.draw_series(std::iter::once(Circle::new(c, 6, color.stroke_width(2))))?;
        chart.draw_series(LineSeries::new([c, a], color.stroke_width(2)))?;
        chart.draw_series(std::iter::once(Circle::new(a, 3, color.filled())))?;
    }
    root.present()?;
    Ok(())
}

/// Writes grid.md, grid.json and grid.svg into `out`.
pub fn write(r: &GridReport, out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join("grid.md"), table_markdown(r))?;
    std::fs::write(out.join("grid.json"), serde_json::to_string_pretty(r)?)?;
    figure(r, &out.join("grid.svg"))
}
