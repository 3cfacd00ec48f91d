//! Reverb's rate limiter: sampling waits for `min_size_to_sample` rows, then inserts and samples
//! are held so that `inserts · samples_per_insert − samples` stays within
//! `offset ± error_buffer` (offset = `samples_per_insert · min_size_to_sample`). A learner
//! cannot re-sample a slow actor fleet's data more than the ratio allows, and actors run ahead of
//! a slow learner by at most the error buffer before inserts wait.
//!
//! Deadlock freedom: inserts are admitted in chunks of at most `⌊error_buffer / spi⌋` rows and a
//! sample may ask for at most `error_buffer` rows; then whichever side is blocked, the other can
//! move (see [`RateLimiter::sample_to_insert_ratio`]).

use crate::error::{ReplayError, Result};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateLimiter {
    samples_per_insert: f64,
    min_size_to_sample: u64,
    min_diff: f64,
    max_diff: f64,
}

impl RateLimiter {
    /// The limiter a `[replay]` table describes: a ratio when `samples_per_insert` > 0, else
    /// only the minimum size.
    pub fn from_config(c: &tgpo_proto::config::ReplayConfig) -> Result<Self> {
        if c.samples_per_insert == 0.0 {
            Ok(Self::min_size(c.min_size_to_sample))
        } else {
            Self::sample_to_insert_ratio(c.samples_per_insert, c.min_size_to_sample, c.error_buffer)
        }
    }

    /// No ratio: sampling starts once `min_size_to_sample` rows are in, inserts never wait.
    pub fn min_size(min_size_to_sample: u64) -> Self {
        Self {
            samples_per_insert: 1.0,
            min_size_to_sample,
            min_diff: f64::NEG_INFINITY,
            max_diff: f64::INFINITY,
        }
    }

    /// Holds `samples_per_insert` within `± error_buffer` sampled rows after `min_size_to_sample`.
    /// Refuses parameters that could deadlock: `error_buffer` must be at least
    /// `max(1, samples_per_insert)` (Reverb's rule: the band must fit one insert's worth).
    pub fn sample_to_insert_ratio(
        samples_per_insert: f64,
        min_size_to_sample: u64,
        error_buffer: f64,
    ) -> Result<Self> {
        if let Some(why) = tgpo_proto::config::ratio_problem(samples_per_insert, error_buffer) {
            return Err(ReplayError::Limiter(why));
        }
        let offset = samples_per_insert * min_size_to_sample as f64;
        Ok(Self {
            samples_per_insert,
            min_size_to_sample,
            min_diff: offset - error_buffer,
            max_diff: offset + error_buffer,
        })
    }

    pub fn samples_per_insert(&self) -> f64 {
        self.samples_per_insert
    }
    pub fn min_size_to_sample(&self) -> u64 {
        self.min_size_to_sample
    }
    pub fn min_diff(&self) -> f64 {
        self.min_diff
    }
    pub fn max_diff(&self) -> f64 {
        self.max_diff
    }

    fn error_buffer(&self) -> f64 {
        (self.max_diff - self.min_diff) / 2.0
    }

    /// The most rows one admission of an insert may carry.
    pub fn max_insert_chunk(&self) -> usize {
        if self.max_diff.is_infinite() {
            return usize::MAX;
        }
        ((self.error_buffer() / self.samples_per_insert).floor() as usize).max(1)
    }

    /// The most rows one sample call may ask for.
    pub fn max_sample_batch(&self) -> usize {
        if self.min_diff.is_infinite() {
            return usize::MAX;
        }
        self.error_buffer().floor() as usize
    }

    /// `inserts · spi − samples`.
    pub fn diff(&self, inserts: u64, samples: u64) -> f64 {
        inserts as f64 * self.samples_per_insert - samples as f64
    }

    /// May `n` more rows go in, given `inserts` (stored or being stored) and `samples` so far?
    pub fn can_insert(&self, inserts: u64, samples: u64, n: u64) -> bool {
        inserts + n <= self.min_size_to_sample || self.diff(inserts + n, samples) <= self.max_diff
    }

    /// May `n` rows be sampled, given `inserts` (stored) and `samples` so far?
    pub fn can_sample(&self, inserts: u64, samples: u64, n: u64) -> bool {
        inserts >= self.min_size_to_sample.max(1) && self.diff(inserts, samples + n) >= self.min_diff
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_deadlocking_parameters() {
        assert!(RateLimiter::sample_to_insert_ratio(256.0, 100, 255.0).is_err());
        assert!(RateLimiter::sample_to_insert_ratio(0.5, 100, 0.9).is_err());
        assert!(RateLimiter::sample_to_insert_ratio(0.0, 100, 10.0).is_err());
        assert!(RateLimiter::sample_to_insert_ratio(f64::NAN, 100, 10.0).is_err());
        let l = RateLimiter::sample_to_insert_ratio(256.0, 100, 2560.0).unwrap();
        assert_eq!((l.max_insert_chunk(), l.max_sample_batch()), (10, 2560));
    }

    #[test]
    fn admits_by_the_band() {
        // spi 2, min size 10, buffer 4: offset 20, band [16, 24].
        let l = RateLimiter::sample_to_insert_ratio(2.0, 10, 4.0).unwrap();
        assert!(!l.can_sample(9, 0, 1), "below min size");
        assert!(l.can_sample(10, 0, 4) && !l.can_sample(10, 0, 5));
        assert!(l.can_insert(10, 0, 2) && !l.can_insert(10, 0, 3));
        assert!(l.can_insert(0, 0, 10), "filling up to min size never waits");
        let m = RateLimiter::min_size(5);
        assert!(
            m.can_insert(1_000_000, 0, 1_000) && !m.can_sample(4, 0, 1) && m.can_sample(5, 1 << 40, 1 << 20)
        );
    }
}
