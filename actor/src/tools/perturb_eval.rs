//! `actor eval --perturb NAME|all`: the test jumps under each perturbation of `[perturb]` at the
//! low end, middle and high end of its range (docs/METHOD.md §9), one at a time, the rest
//! nominal; a table, JSON and a figure of success per perturbation.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::prelude::*;
use serde::Serialize;

use crate::config::{Config, PerturbConfig};
use crate::tools::eval::{evaluate, evaluate_perturbed, EvalReport, World};
use tgpo_proto::policy::PolicySet;

/// The test jumps at one value of one perturbation.
#[derive(Debug, Clone, Serialize)]
pub struct Level {
    /// The perturbation's value; none for the nominal model.
    pub(crate) value: Option<f32>,
    pub(crate) mean_displacement_m: f32,
    pub(crate) mean_height_m: f32,
    pub success_rate: f32,
    /// The mean of each jump's deepest foot sink below the ground's surface, m.
    pub(crate) mean_foot_sink_m: f32,
    /// Failed jumps by cause.
    pub(crate) failures: BTreeMap<&'static str, usize>,
    /// The `contact` failures by the body that touched.
    pub(crate) touched: BTreeMap<String, usize>,
}

/// Every perturbation's levels, the nominal model, and the means over all perturbed jumps.
#[derive(Debug, Clone, Serialize)]
pub struct PerturbReport {
    pub(crate) policy_version: u64,
    pub(crate) jumps_per_level: usize,
    pub nominal: Level,
    pub perturbations: BTreeMap<String, Vec<Level>>,
    /// Over every perturbed jump (all perturbations and levels).
    pub success_rate: f32,
    pub mean_displacement_m: f32,
    pub mean_height_m: f32,
}

fn level(value: Option<f32>, r: &EvalReport) -> Level {
    Level {
        value,
        mean_displacement_m: r.mean_displacement_m,
        mean_height_m: r.mean_height_m,
        success_rate: r.success_rate,
        mean_foot_sink_m: r.mean_foot_sink_m,
        failures: r.failures.clone(),
        touched: r.touched.clone(),
    }
}

/// The perturbations `which` names: one of `[perturb]`'s, or `all`.
pub(crate) fn selected(which: &str) -> anyhow::Result<Vec<&'static str>> {
    if which == "all" {
        return Ok(PerturbConfig::NAMES.to_vec());
    }
    PerturbConfig::NAMES.iter().find(|n| **n == which).map(|n| vec![*n]).ok_or_else(|| {
        anyhow::anyhow!(
            "--perturb: unknown perturbation `{which}` (known: all, {})",
            PerturbConfig::NAMES.join(", ")
        )
    })
}

/// The low end, middle and high end of a range (whole steps for the latency).
pub(crate) fn levels(name: &str, [lo, hi]: [f32; 2]) -> Vec<f32> {
    let mut v = vec![lo, 0.5 * (lo + hi), hi];
    if name == "latency_steps" {
        v.iter_mut().for_each(|x| *x = x.round());
    }
    v.dedup();
    v
}

/// Runs the test jumps on the nominal model and at each level of each selected perturbation.
pub fn run(
    policies: &PolicySet,
    cfg: &Config,
    which: &str,
    jumps: usize,
    seed: u64,
    progress: &dyn Fn(&str),
) -> anyhow::Result<PerturbReport> {
    let names = selected(which)?;
    let (nominal, _) = evaluate(policies, cfg, jumps, seed)?;
    let mut perturbations = BTreeMap::new();
    let (mut n, mut ok, mut dx, mut dz) = (0usize, 0.0f32, 0.0f32, 0.0f32);
    for spec in cfg.perturb.specs().into_iter().filter(|s| names.contains(&s.name)) {
        let mut rows = Vec::new();
        for value in levels(spec.name, spec.range) {
            progress(&format!("{} = {value}", spec.name));
            let (r, _) = evaluate_perturbed(policies, cfg, jumps, seed, World::One(spec.name, value))?;
            let k = r.jumps.len() as f32;
            n += r.jumps.len();
            ok += r.success_rate * k;
            dx += r.mean_displacement_m * k;
            dz += r.mean_height_m * k;
            rows.push(level(Some(value), &r));
        }
        perturbations.insert(spec.name.to_string(), rows);
    }
    let n = n.max(1) as f32;
    Ok(PerturbReport {
        policy_version: policies.version,
        jumps_per_level: jumps,
        nominal: level(None, &nominal),
        perturbations,
        success_rate: ok / n,
        mean_displacement_m: dx / n,
        mean_height_m: dz / n,
    })
}

/// A level's value with at most 4 decimals and no trailing zeros.
fn short(v: f32) -> String {
    let s = format!("{v:.4}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// `contact 20 (FL_calf 12, FR_calf 8), pitch 1`.
fn causes(l: &Level) -> String {
    if l.failures.is_empty() {
        return "–".to_string();
    }
    let bodies = l.touched.iter().map(|(b, n)| format!("{b} {n}")).collect::<Vec<_>>().join(", ");
    l.failures
        .iter()
        .map(|(k, n)| match *k {
            "contact" if !bodies.is_empty() => format!("{k} {n} ({bodies})"),
            _ => format!("{k} {n}"),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

pub(crate) fn table_markdown(r: &PerturbReport) -> String {
    let mut s = format!(
        "Test jumps of policy version {} under each perturbation (docs/METHOD.md §9), {} jumps per \
         level, the rest nominal.\n\n| perturbation | value | x_i (m) | z_i (m) | deepest foot sink | success | failures |\n|---|---|---|---|---|---|---|\n",
        r.policy_version, r.jumps_per_level
    );
    let row = |name: &str, value: String, l: &Level| {
        format!(
            "| {name} | {value} | {:.3} | {:.3} | {:.1} cm | {:.0} % | {} |\n",
            l.mean_displacement_m,
            l.mean_height_m,
            100.0 * l.mean_foot_sink_m,
            100.0 * l.success_rate,
            causes(l)
        )
    };
    s += &row("nominal", "–".to_string(), &r.nominal);
    for (name, levels) in &r.perturbations {
        for l in levels {
            s += &row(name, l.value.map_or_else(String::new, short), l);
        }
    }
    s += &format!(
        "| **all perturbed** | | **{:.3}** | **{:.3}** | | **{:.0} %** | |\n",
        r.mean_displacement_m,
        r.mean_height_m,
        100.0 * r.success_rate
    );
    s
}

/// Success rate per perturbation and level: three bars (low, middle, high) per perturbation.
fn plot(r: &PerturbReport, path: &Path) -> anyhow::Result<()> {
    let names: Vec<&String> = r.perturbations.keys().collect();
    let root = SVGBackend::new(path, (1000, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let n = names.len().max(1) as f32;
    let mut chart = ChartBuilder::on(&root)
        .caption("Success under each perturbation: low, middle, high end of its range", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(90)
        .y_label_area_size(50)
        .build_cartesian_2d(0f32..n, 0f32..1.05f32)?;
    let label = |x: &f32| names.get(x.floor() as usize).map_or(String::new(), |s| s.to_string());
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(names.len() * 2 + 1)
        .x_label_formatter(&|x| if (x.fract() - 0.5).abs() < 0.01 { label(x) } else { String::new() })
        .x_label_style(("sans-serif", 11).into_font().transform(FontTransform::Rotate90))
        .y_desc("landed and standing")
        .draw()?;
    let colors = [RGBColor(120, 160, 230), RGBColor(40, 90, 200), RGBColor(10, 30, 120)];
    for (i, levels) in r.perturbations.values().enumerate() {
        for (k, l) in levels.iter().enumerate() {
            let x0 = i as f32 + 0.1 + 0.27 * k as f32;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, 0.0), (x0 + 0.25, l.success_rate)],
                colors[k % 3].filled(),
            )))?;
        }
    }
    chart.draw_series(LineSeries::new([(0.0, 0.9), (n, 0.9)], RED.stroke_width(1)))?;
    root.present()?;
    Ok(())
}

/// Writes perturb.md, perturb.json and perturb.svg into `out`.
pub fn write(r: &PerturbReport, out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join("perturb.md"), table_markdown(r))?;
    std::fs::write(out.join("perturb.json"), serde_json::to_string_pretty(r)?)?;
    plot(r, &out.join("perturb.svg"))
}
