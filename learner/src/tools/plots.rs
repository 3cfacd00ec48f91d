//! Training figures drawn from a run folder's logs (`episodes.csv`, `losses.csv`), so that they
//! can be redrawn any time (`learner plot`), across resumes, and for several runs together
//! (ablations, Fig. 11):
//! - `curves.svg`: take-off and flight-landing returns (Fig. 7, 9) and the jump (z_i, x_i);
//! - `curiosity.svg`: mean curiosity reward r_c over updates (Fig. 8);
//! - `scatter.svg`: the jumps (x_i, z_i) of each quarter of training (Fig. 10);
//! - `losses.svg`: critic and actor losses, temperatures α, Q, entropies and the ICM's loss;
//! - `validation.svg`: the newest policy's mean-action test jumps over training time
//!   (`validation.csv`, the evaluator actor's reports), the kept best marked.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;

use crate::service::run_dir::RunPaths;
use plotters::prelude::*;

/// One CSV log: its columns by header name.
pub struct Log {
    pub(crate) path: PathBuf,
    columns: HashMap<String, Vec<f32>>,
    pub rows: usize,
}

impl Log {
    /// Reads a CSV file of numbers with a header line (the run folder's own logs). A line with
    /// the wrong number of fields, or a field that is not a number, is an error naming the
    /// file and line; a last line cut short (a run killed mid-write) is skipped.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let mut lines = text.lines();
        let header: Vec<String> = lines
            .next()
            .ok_or_else(|| anyhow::anyhow!("{}: empty file", path.display()))?
            .split(',')
            .map(str::to_string)
            .collect();
        let mut cols: Vec<Vec<f32>> = vec![Vec::new(); header.len()];
        let body: Vec<&str> = lines.filter(|l| !l.is_empty()).collect();
        let complete = if text.ends_with('\n') { body.len() } else { body.len().saturating_sub(1) };
        for (i, line) in body[..complete].iter().enumerate() {
            let fields: Vec<&str> = line.split(',').collect();
            if fields.len() != header.len() {
                anyhow::bail!(
                    "{}:{}: {} fields, the header has {}",
                    path.display(),
                    i + 2,
                    fields.len(),
                    header.len()
                );
            }
            for (c, f) in cols.iter_mut().zip(fields) {
                let v = f
                    .parse::<f32>()
                    .map_err(|e| anyhow::anyhow!("{}:{}: {f:?}: {e}", path.display(), i + 2))?;
                c.push(v);
            }
        }
        Ok(Self { path: path.into(), columns: header.into_iter().zip(cols).collect(), rows: complete })
    }

    pub fn col(&self, name: &str) -> anyhow::Result<&[f32]> {
        self.columns
            .get(name)
            .map(Vec::as_slice)
            .ok_or_else(|| anyhow::anyhow!("{}: no column {name:?}", self.path.display()))
    }
}

/// Means of consecutive blocks of `n` values (a last partial block is dropped), with the index
/// (1-based) of each block's last value.
pub(crate) fn block_means(v: &[f32], n: usize) -> Vec<(f32, f32)> {
    v.chunks(n)
        .filter(|c| c.len() == n)
        .enumerate()
        .map(|(k, c)| (((k + 1) * n) as f32, c.iter().sum::<f32>() / n as f32))
        .collect()
}

/// A block size that gives ~60 points over `rows` values (at least 10).
fn block_for(rows: usize) -> usize {
    (rows / 60).max(10)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Labelled line series of one panel.
type Series = Vec<(String, Vec<(f32, f32)>)>;

const COLORS: [RGBColor; 7] = [
    RED,
    BLUE,
    RGBColor(0, 150, 0),
    RGBColor(200, 120, 0),
    RGBColor(150, 0, 200),
    BLACK,
    RGBColor(0, 170, 200),
];

/// Line series on one panel: (label, points), autoscaled.
fn panel(
    area: &Area,
    title: &str,
    x_desc: &str,
    series: &[(String, Vec<(f32, f32)>)],
    log_y: bool,
) -> anyhow::Result<()> {
    let pts = series.iter().flat_map(|(_, p)| p.iter());
    let (x_max, lo, hi) = bounds(pts.map(|&(x, y)| (x, if log_y { y.max(1e-6).log10() } else { y })));
    let y_desc = if log_y { "log10" } else { "" };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 17))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(55)
        .build_cartesian_2d(0f32..x_max, lo..hi)?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).draw()?;
    for (k, (label, p)) in series.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let line = p.iter().map(|&(x, y)| (x, if log_y { y.max(1e-6).log10() } else { y }));
        let s = chart.draw_series(LineSeries::new(line, color.stroke_width(2)))?;
        if !label.is_empty() {
            s.label(label.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
        }
    }
    if series.iter().any(|(l, _)| !l.is_empty()) {
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    Ok(())
}

/// Every figure of one run folder. Missing logs (a run that has not started) draw nothing.
pub fn draw_run(paths: &RunPaths) -> anyhow::Result<()> {
    let episodes = paths.episodes();
    if episodes.exists() {
        let e = Log::read(&episodes)?;
        if e.rows >= 20 {
            draw_curves(paths, &e)?;
            draw_scatter(paths, &e)?;
        }
    }
    let validation = paths.validation();
    if validation.exists() {
        let v = Log::read(&validation)?;
        if v.rows >= 2 {
            draw_validation(paths, &v)?;
        }
    }
    let losses = paths.losses();
    if losses.exists() {
        let l = Log::read(&losses)?;
        if l.rows >= 2 {
            draw_losses(paths, &l)?;
        }
    }
    Ok(())
}

fn draw_curves(paths: &RunPaths, e: &Log) -> anyhow::Result<()> {
    let b = block_for(e.rows);
    let path = paths.figure("curves.svg");
    let root = SVGBackend::new(&path, (900, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((3, 1));
    let one = |c: &str| -> anyhow::Result<Series> { Ok(vec![(String::new(), block_means(e.col(c)?, b))]) };
    panel(
        &areas[0],
        &format!("take-off return (Fig. 7), means of {b} episodes"),
        "episode",
        &one("return_take_off")?,
        false,
    )?;
    panel(&areas[1], "flight-landing return (Fig. 9)", "episode", &one("return_flight_landing")?, false)?;
    let jump = vec![
        ("z_i, m".to_string(), block_means(e.col("z_i")?, b)),
        ("x_i, m".to_string(), block_means(e.col("x_i")?, b)),
        ("touched down".to_string(), block_means(e.col("touched_down")?, b)),
    ];
    panel(&areas[2], "jump of the training episodes", "episode", &jump, false)?;
    root.present()?;
    Ok(())
}

/// The validations: displacement, height and success of each over training episodes (they
/// count on across resumes), the nominal and the drawn-world jumps apart where the log has
/// them; the score's running best (the policy kept).
fn draw_validation(paths: &RunPaths, v: &Log) -> anyhow::Result<()> {
    let t = v.col("episodes")?;
    // NaN: a validation that made no jumps of that kind.
    let xy = |c: &str| -> anyhow::Result<Vec<(f32, f32)>> {
        Ok(t.iter().copied().zip(v.col(c)?.iter().copied()).filter(|(_, y)| y.is_finite()).collect())
    };
    let mut best = f32::MIN;
    let kept: Vec<(f32, f32)> = xy("score")?
        .into_iter()
        .map(|(x, s)| {
            best = best.max(s);
            (x, best)
        })
        .collect();
    let path = paths.figure("validation.svg");
    let root = SVGBackend::new(&path, (900, 600)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, 1));
    // (label, the kinds' column suffix, the column over all jumps in a log without them)
    let figures = [
        ("height, m", "height_m", "mean_height_m"),
        ("displacement, m", "displacement_m", "mean_displacement_m"),
        ("standing", "success_rate", "success_rate"),
    ];
    let mut jumps = Vec::new();
    for (label, c, all) in figures {
        match v.col(&format!("nominal_{c}")) {
            Ok(_) => {
                jumps.push((format!("{label} (nominal)"), xy(&format!("nominal_{c}"))?));
                jumps.push((format!("{label} (drawn worlds)"), xy(&format!("drawn_{c}"))?));
            }
            Err(_) => jumps.push((label.to_string(), xy(all)?)),
        }
    }
    panel(&areas[0], "validation: mean-action test jumps of the newest policy", "episode", &jumps, false)?;
    let score = vec![("score".to_string(), xy("score")?), ("best so far (kept)".to_string(), kept)];
    panel(&areas[1], "validation score (1 = landed on the target)", "episode", &score, false)?;
    root.present()?;
    Ok(())
}

/// Fig. 10: the (x_i, z_i) of every training episode, one panel per quarter, target marked.
fn draw_scatter(paths: &RunPaths, e: &Log) -> anyhow::Result<()> {
    let (x, z) = (e.col("x_i")?, e.col("z_i")?);
    let path = paths.figure("scatter.svg");
    let root = SVGBackend::new(&path, (1000, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, 2));
    // Axes from the finite values only: one ±inf in an old log must not make the range infinite.
    let finite = |v: &[f32]| v.iter().copied().filter(|v| v.is_finite()).collect::<Vec<f32>>();
    let (xf, zf) = (finite(x), finite(z));
    let (x_max, z_max) =
        (xf.iter().fold(0.5f32, |a, &b| a.max(b)) * 1.05, zf.iter().fold(0.5f32, |a, &b| a.max(b)) * 1.05);
    let x_min = xf.iter().fold(0f32, |a, &b| a.min(b));
    let q = e.rows.div_ceil(4);
    for (k, area) in areas.iter().enumerate() {
        let (from, to) = (k * q, ((k + 1) * q).min(e.rows));
        let mut chart = ChartBuilder::on(area)
            .caption(format!("quarter {} (episodes {}–{})", k + 1, from + 1, to), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(x_min..x_max, 0f32..z_max)?;
        chart.configure_mesh().x_desc("x_i, m").y_desc("z_i, m").draw()?;
        let points = (from..to).filter(|&i| x[i].is_finite() && z[i].is_finite());
        chart.draw_series(points.map(|i| Circle::new((x[i], z[i]), 2, BLUE.mix(0.35).filled())))?;
        chart.draw_series(std::iter::once(Cross::new((0.4f32, 0.4f32), 7, RED.stroke_width(3))))?;
    }
    root.present()?;
    Ok(())
}

fn draw_losses(paths: &RunPaths, l: &Log) -> anyhow::Result<()> {
    let u = l.col("update")?;
    let s = |c: &str| -> anyhow::Result<Vec<(f32, f32)>> {
        Ok(u.iter().copied().zip(l.col(c)?.iter().copied()).collect())
    };
    // Fig. 8: r_c as the learner adds it (mean over the take-off batch).
    let path = paths.figure("curiosity.svg");
    let root = SVGBackend::new(&path, (900, 400)).into_drawing_area();
    root.fill(&WHITE)?;
    panel(
        &root,
        "mean curiosity reward r_c (Fig. 8)",
        "update",
        &[(String::new(), s("curiosity_reward")?)],
        false,
    )?;
    root.present()?;

    let path = paths.figure("losses.svg");
    let root = SVGBackend::new(&path, (900, 1500)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((6, 1));
    let two = |a: &str, b: &str| -> anyhow::Result<Series> {
        Ok(vec![("take-off".into(), s(a)?), ("flight-landing".into(), s(b)?)])
    };
    panel(
        &areas[0],
        "critic loss",
        "update",
        &two("critic_loss_take_off", "critic_loss_flight_landing")?,
        true,
    )?;
    panel(
        &areas[1],
        "actor loss",
        "update",
        &two("actor_loss_take_off", "actor_loss_flight_landing")?,
        false,
    )?;
    panel(&areas[2], "temperature α", "update", &two("alpha_take_off", "alpha_flight_landing")?, true)?;
    panel(&areas[3], "mean Q of the batch", "update", &two("q_take_off", "q_flight_landing")?, false)?;
    panel(
        &areas[4],
        "policy entropy −E[log π] (target −12)",
        "update",
        &two("entropy_take_off", "entropy_flight_landing")?,
        false,
    )?;
    panel(&areas[5], "ICM forward loss L_o", "update", &[(String::new(), s("icm_loss_o")?)], true)?;
    root.present()?;
    Ok(())
}

/// Fig. 11: the take-off return (and jump height) of several runs over episodes, one line each.
pub(crate) fn draw_comparison(
    out: &Path,
    runs: &[(String, PathBuf)],
    max_episodes: Option<usize>,
) -> anyhow::Result<()> {
    let mut ret = Vec::new();
    let mut height = Vec::new();
    for (label, dir) in runs {
        let e = Log::read(&dir.join("episodes.csv"))?;
        let n = max_episodes.map_or(e.rows, |m| m.min(e.rows));
        let b = block_for(n);
        ret.push((label.clone(), block_means(&e.col("return_take_off")?[..n], b)));
        height.push((label.clone(), block_means(&e.col("z_i")?[..n], b)));
    }
    let root = SVGBackend::new(out, (900, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, 1));
    panel(&areas[0], "take-off return (Fig. 11)", "episode", &ret, false)?;
    panel(&areas[1], "jump height z_i, m", "episode", &height, false)?;
    root.present()?;
    Ok(())
}

/// One variant's runs over seeds, for [`draw_seeds`].
pub(crate) struct SeedCurves {
    pub(crate) variant: String,
    pub(crate) dirs: Vec<PathBuf>,
}

/// Block means of one column of each run, over the rows all runs have (at most
/// `max_episodes`).
fn seed_blocks(logs: &[Log], column: &str, max_episodes: usize) -> anyhow::Result<Vec<Vec<(f32, f32)>>> {
    let n = logs.iter().map(|e| e.rows).min().unwrap_or(0).min(max_episodes);
    let b = block_for(n);
    logs.iter().map(|e| Ok(block_means(&e.col(column)?[..n], b))).collect()
}

/// The y range of a panel's points (padded) and its largest x.
fn bounds(points: impl Iterator<Item = (f32, f32)>) -> (f32, f32, f32) {
    let (mut x_max, mut lo, mut hi) = (1f32, f32::MAX, f32::MIN);
    for (x, y) in points {
        if y.is_finite() {
            (x_max, lo, hi) = (x_max.max(x), lo.min(y), hi.max(y));
        }
    }
    if lo > hi {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(1e-3);
    (x_max, lo - pad, hi + pad)
}

/// The interquartile mean over seeds at each block, and its 95 % bootstrap interval
/// (`stats.rs`): (x, iqm, low, high).
pub(crate) fn iqm_band(per_seed: &[Vec<(f32, f32)>]) -> Vec<(f32, f32, f32, f32)> {
    let len = per_seed.iter().map(Vec::len).min().unwrap_or(0);
    (0..len)
        .map(|k| {
            let v: Vec<f64> = per_seed.iter().map(|s| s[k].1 as f64).collect();
            let (lo, hi) =
                crate::tools::stats::bootstrap_ci(&v, crate::tools::stats::iqm, 0.95, 500, k as u64);
            (per_seed[0][k].0, crate::tools::stats::iqm(&v) as f32, lo as f32, hi as f32)
        })
        .collect()
}

/// Fig. 11 over seeds: per variant, each seed's curve (thin), the interquartile mean over seeds
/// (thick) and its 95 % bootstrap interval (band), for the take-off return and the jump height.
pub(crate) fn draw_seeds(out: &Path, variants: &[SeedCurves], max_episodes: usize) -> anyhow::Result<()> {
    let logs: Vec<Vec<Log>> = variants
        .iter()
        .map(|v| v.dirs.iter().map(|d| Log::read(&d.join("episodes.csv"))).collect())
        .collect::<anyhow::Result<_>>()?;
    let root = SVGBackend::new(out, (900, 760)).into_drawing_area();
    root.fill(&WHITE)?;
    let areas = root.split_evenly((2, 1));
    for (area, (column, title)) in
        areas.iter().zip([("return_take_off", "take-off return (Fig. 11)"), ("z_i", "jump height z_i, m")])
    {
        let curves =
            logs.iter().map(|l| seed_blocks(l, column, max_episodes)).collect::<anyhow::Result<Vec<_>>>()?;
        let (x_max, lo, hi) = bounds(curves.iter().flatten().flatten().copied());
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{title}: IQM over seeds, 95 % bootstrap band"), ("sans-serif", 17))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(55)
            .build_cartesian_2d(0f32..x_max, lo..hi)?;
        chart.configure_mesh().x_desc("episode").draw()?;
        for (k, (v, seeds)) in variants.iter().zip(&curves).enumerate() {
            let color = COLORS[k % COLORS.len()];
            let band = iqm_band(seeds);
            let outline: Vec<(f32, f32)> = band
                .iter()
                .map(|&(x, _, l, _)| (x, l))
                .chain(band.iter().rev().map(|&(x, _, _, h)| (x, h)))
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(outline, color.mix(0.18).filled())))?;
            for s in seeds {
                chart.draw_series(LineSeries::new(s.iter().copied(), color.mix(0.35).stroke_width(1)))?;
            }
            chart
                .draw_series(LineSeries::new(band.iter().map(|&(x, m, _, _)| (x, m)), color.stroke_width(3)))?
                .label(format!("{} ({} seeds)", v.variant, seeds.len()))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(3)));
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logs_are_read_by_column_and_bad_lines_are_named() {
        let dir = std::env::temp_dir().join(format!("tgpo-plots-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.csv");
        std::fs::write(&p, "a,b\n1,2\n3,4\n5").unwrap(); // the last line was cut short
        let l = Log::read(&p).unwrap();
        assert_eq!((l.rows, l.col("b").unwrap()), (2, &[2.0, 4.0][..]));
        assert!(l.col("c").unwrap_err().to_string().contains("\"c\""));
        std::fs::write(&p, "a,b\n1,2\n3\n").unwrap();
        let msg = Log::read(&p).err().unwrap().to_string();
        assert!(msg.contains("a.csv:3"), "{msg}");
        assert_eq!(block_means(&[1.0, 3.0, 5.0, 7.0, 9.0], 2), vec![(2.0, 2.0), (4.0, 6.0)]);
        // Over three seeds: the IQM of (1, 2, 6) is their mean, inside its interval.
        let band = iqm_band(&[vec![(10.0, 1.0)], vec![(10.0, 2.0)], vec![(10.0, 6.0)]]);
        let (x, m, lo, hi) = band[0];
        assert_eq!((x, m), (10.0, 3.0));
        assert!(lo <= m && m <= hi && lo >= 1.0 && hi <= 6.0, "{band:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_log_with_an_infinite_jump_still_draws_its_figures() {
        let dir = std::env::temp_dir().join(format!("tgpo-plots-inf-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let paths = RunPaths::new(&dir);
        let header = crate::service::run_dir::episode_header();
        let mut text = format!("{header}\n");
        for n in 0..40 {
            let e = tgpo_proto::pb::EpisodeReport {
                x_i: 0.3,
                z_i: if n == 7 { f32::INFINITY } else { 0.2 },
                ..Default::default()
            };
            text.push_str(&crate::service::run_dir::episode_row(n, 1, &e));
            text.push('\n');
        }
        std::fs::write(paths.episodes(), text).unwrap();
        draw_run(&paths).unwrap();
        let svg = std::fs::read_to_string(paths.figure("scatter.svg")).unwrap();
        assert!(svg.contains("<circle") && !svg.contains("inf"), "finite axes and points");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
