//! Results over seeds, as the field reports them (Agarwal et al. 2021, "Deep RL at the edge of
//! the statistical precipice", the `rliable` library): the interquartile mean (IQM) and a
//! percentile bootstrap 95 % interval. With one task, as here, the stratified bootstrap is the
//! bootstrap over runs.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// The mean of the middle half: ⌊n/4⌋ values trimmed from each end (scipy's
/// `trim_mean(x, 0.25)`, as rliable computes it). NaN for no values.
pub(crate) fn iqm(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    let mid = &v[cut..v.len() - cut];
    if mid.is_empty() {
        return f64::NAN;
    }
    mid.iter().sum::<f64>() / mid.len() as f64
}

pub(crate) fn median(values: &[f64]) -> f64 {
    let mut v: Vec<f64> = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The percentile bootstrap interval of `stat` at `level` (e.g. 0.95): `reps` resamples of the
/// runs with replacement, from a seeded generator (the same values give the same interval).
pub(crate) fn bootstrap_ci(
    values: &[f64],
    stat: fn(&[f64]) -> f64,
    level: f64,
    reps: usize,
    seed: u64,
) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut stats: Vec<f64> = (0..reps)
        .map(|_| {
            let sample: Vec<f64> =
                (0..values.len()).map(|_| values[rng.random_range(0..values.len())]).collect();
            stat(&sample)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let q = |p: f64| stats[((p * (reps - 1) as f64).round() as usize).min(reps - 1)];
    let tail = (1.0 - level) / 2.0;
    (q(tail), q(1.0 - tail))
}

/// One figure over seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub(crate) struct Summary {
    pub(crate) n: usize,
    pub(crate) iqm: f64,
    /// The 95 % bootstrap interval of the IQM.
    pub(crate) ci_low: f64,
    pub(crate) ci_high: f64,
    pub(crate) median: f64,
    pub(crate) min: f64,
    pub(crate) max: f64,
}

/// Bootstrap resamples of every summary.
pub(crate) const BOOTSTRAP_REPS: usize = 2000;

pub(crate) fn summarize(values: &[f64]) -> Summary {
    let (ci_low, ci_high) = bootstrap_ci(values, iqm, 0.95, BOOTSTRAP_REPS, 0x5eed);
    let fold = |f: fn(f64, f64) -> f64, init: f64| values.iter().copied().fold(init, f);
    Summary {
        n: values.len(),
        iqm: iqm(values),
        ci_low,
        ci_high,
        median: median(values),
        min: if values.is_empty() { f64::NAN } else { fold(f64::min, f64::INFINITY) },
        max: if values.is_empty() { f64::NAN } else { fold(f64::max, f64::NEG_INFINITY) },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iqm_trims_a_quarter_from_each_end() {
        // n = 8: two trimmed each side, the mean of 3, 4, 5, 6.
        assert_eq!(iqm(&[8.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0]), 4.5);
        // n = 5: one trimmed each side.
        assert_eq!(iqm(&[0.0, 10.0, 1.0, 2.0, 3.0]), 2.0);
        // n < 4: nothing trimmed.
        assert_eq!(iqm(&[1.0, 2.0, 6.0]), 3.0);
        assert!(iqm(&[]).is_nan());
        assert_eq!(median(&[3.0, 1.0, 2.0, 10.0]), 2.5);
    }

    #[test]
    fn the_bootstrap_interval_holds_the_statistic_and_narrows_with_more_runs() {
        let few = [0.30, 0.35, 0.41, 0.28, 0.39];
        let s = summarize(&few);
        assert!(s.ci_low <= s.iqm && s.iqm <= s.ci_high, "{s:?}");
        assert!(s.ci_low >= 0.28 && s.ci_high <= 0.41, "{s:?}");
        assert_eq!(summarize(&few), s, "seeded: the same values give the same interval");
        let many: Vec<f64> = (0..100).map(|i| few[i % 5] + 0.001 * (i / 5) as f64).collect();
        let m = summarize(&many);
        assert!(m.ci_high - m.ci_low < s.ci_high - s.ci_low, "{m:?} vs {s:?}");
        // A constant gives a zero-width interval.
        let c = summarize(&[0.4; 5]);
        assert!((c.ci_low - 0.4).abs() < 1e-12 && (c.ci_high - 0.4).abs() < 1e-12, "{c:?}");
    }
}
