//! Intervals: [`Summary`] (a mean with its Student-t interval, optionally cut to the range the
//! quantity can take), Wilson's interval of a proportion, and the percentile bootstrap with
//! its seed drawn from the data.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};

use super::{mean, std_dev};

/// Mean and a two-sided confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Sample size (values given).
    pub n: usize,
    /// Sample mean; NaN for n = 0.
    pub mean: f64,
    /// Sample standard deviation (n - 1 in the denominator); 0 for n < 2.
    pub std: f64,
    /// Half-width of the interval (`mean +- half_width`); infinite for n < 2.
    pub half_width: f64,
    /// Confidence level in (0, 1), e.g. 0.95.
    pub level: f64,
    /// The values the quantity can take (an accuracy at most 100, an L1 at least 0): the
    /// interval is `mean +- half_width` intersected with it ([`t_interval_within`]).
    /// `(-inf, inf)` for an unbounded quantity.
    pub range: (f64, f64),
}

impl Summary {
    /// The interval's lower end; `-inf` where there is no interval (n < 2).
    pub fn low(&self) -> f64 {
        if self.half_width.is_finite() {
            (self.mean - self.half_width).max(self.range.0)
        } else {
            f64::NEG_INFINITY
        }
    }

    /// The interval's upper end; `inf` where there is no interval (n < 2).
    pub fn high(&self) -> f64 {
        if self.half_width.is_finite() {
            (self.mean + self.half_width).min(self.range.1)
        } else {
            f64::INFINITY
        }
    }

    /// Whether the range cut the interval (then it is not symmetric about the mean).
    pub fn clipped(&self) -> bool {
        self.half_width.is_finite()
            && (self.mean - self.half_width < self.range.0
                || self.mean + self.half_width > self.range.1)
    }

    /// Whether `x` lies within the interval.
    pub fn contains(&self, x: f64) -> bool {
        x >= self.low() && x <= self.high()
    }

    /// `mean ± half-width` with `num` formatting each number; with fewer than two samples
    /// there is no interval, and the text says so (`mean (n = 1, no interval)`), never `± inf`.
    /// A clipped interval prints its ends instead: `mean [low, high]`.
    pub fn mean_pm(&self, num: impl Fn(f64) -> String) -> String {
        if self.clipped() {
            format!(
                "{} [{}, {}]",
                num(self.mean),
                num(self.low()),
                num(self.high())
            )
        } else {
            mean_pm(self.mean, self.half_width, self.n, num)
        }
    }
}

/// `mean ± half_width` of `n` samples, or `mean (n = 1, no interval)` where the half-width is
/// infinite (fewer than two samples); see [`Summary::mean_pm`].
pub fn mean_pm(mean: f64, half_width: f64, n: usize, num: impl Fn(f64) -> String) -> String {
    if half_width.is_finite() {
        format!("{} ± {}", num(mean), num(half_width))
    } else {
        format!("{} (n = {n}, no interval)", num(mean))
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.n >= 2 && self.std == 0.0 {
            // A zero-width interval would claim certainty: the samples just did not vary.
            return write!(
                f,
                "{:.4} (all {} values equal: no interval)",
                self.mean, self.n
            );
        }
        let text = self.mean_pm(|v| format!("{v:.4}"));
        if self.half_width.is_finite() {
            write!(f, "{text} ({:.0}% CI, n = {})", self.level * 100.0, self.n)
        } else {
            write!(f, "{text}")
        }
    }
}

/// Mean with a Student-t confidence interval at `level` (e.g. 0.95).
pub fn t_interval(xs: &[f64], level: f64) -> Summary {
    let n = xs.len();
    let m = mean(xs);
    let s = std_dev(xs);
    let half_width = if n < 2 {
        f64::INFINITY
    } else {
        let t = StudentsT::new(0.0, 1.0, (n - 1) as f64)
            .expect("degrees of freedom are positive")
            .inverse_cdf(0.5 + level / 2.0);
        t * s / (n as f64).sqrt()
    };
    Summary {
        n,
        mean: m,
        std: s,
        half_width,
        level,
        range: (f64::NEG_INFINITY, f64::INFINITY),
    }
}

/// The Student-t interval of the mean of a quantity that only takes values in `[lo, hi]`,
/// intersected with that range. The intersection keeps the interval's coverage (the true mean
/// is always inside the range) and never reports an accuracy above 100 % or an L1 below 0.
pub fn t_interval_within(xs: &[f64], level: f64, lo: f64, hi: f64) -> Summary {
    Summary {
        range: (lo, hi),
        ..t_interval(xs, level)
    }
}

/// A proportion `k` of `n` with its Wilson score interval at `level`: inside `[0, 1]`, never of
/// zero width at `k = 0` or `k = n` (unlike the normal approximation), defined for any `n >= 1`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Proportion {
    /// Successes.
    pub k: usize,
    /// Trials, at least 1.
    pub n: usize,
    /// Low end of the Wilson interval, in [0, 1].
    pub low: f64,
    /// High end of the Wilson interval, in [0, 1].
    pub high: f64,
}

impl Proportion {
    /// `k / n`.
    pub fn point(&self) -> f64 {
        self.k as f64 / self.n as f64
    }
}

/// [`Proportion`] with the Wilson score interval; `None` for `n = 0`.
pub fn wilson(k: usize, n: usize, level: f64) -> Option<Proportion> {
    if n == 0 || k > n {
        return None;
    }
    let z = Normal::new(0.0, 1.0)
        .expect("standard normal")
        .inverse_cdf(0.5 + level / 2.0);
    let (nf, p) = (n as f64, k as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * nf)) / (1.0 + z2 / nf);
    let half = z / (1.0 + z2 / nf) * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt();
    Some(Proportion {
        k,
        n,
        low: (centre - half).max(0.0),
        high: (centre + half).min(1.0),
    })
}

/// A seed for a bootstrap drawn from the data it resamples (every value's bits, in order),
/// so identical data give identical intervals whichever method or position they belong to.
pub fn data_seed(base: u64, rows: &[&[f64]]) -> u64 {
    let mut h = crate::seed::FNV_OFFSET ^ base;
    for r in rows {
        for v in r.iter() {
            h = crate::seed::fnv1a_extend(h, &v.to_bits().to_le_bytes());
        }
        // A row separator, so [a][b] and [a, b] differ.
        h = crate::seed::fnv1a_extend(h, &[0xff]);
    }
    h
}

/// 95% Student-t interval, the default for printed summaries.
pub fn ci95(xs: &[f64]) -> Summary {
    t_interval(xs, 0.95)
}

/// Percentile bootstrap interval of `statistic` at `level`, with `resamples` draws from `seed`.
pub fn bootstrap_interval(
    xs: &[f64],
    statistic: fn(&[f64]) -> f64,
    level: f64,
    resamples: usize,
    seed: u64,
) -> (f64, f64) {
    if xs.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut buf = vec![0.0; xs.len()];
    let mut stats: Vec<f64> = (0..resamples)
        .map(|_| {
            for b in buf.iter_mut() {
                *b = xs[rng.gen_range(0..xs.len())];
            }
            statistic(&buf)
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let q = |p: f64| stats[((p * (resamples - 1) as f64).round() as usize).min(resamples - 1)];
    (q((1.0 - level) / 2.0), q(0.5 + level / 2.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Intervals stay inside what the quantity allows, and say so in their text.
    #[test]
    fn bounded_intervals_stay_in_range() {
        let acc = [99.0, 100.0, 80.0];
        let s = t_interval_within(&acc, 0.95, f64::NEG_INFINITY, 100.0);
        let t = t_interval(&acc, 0.95);
        assert!(t.high() > 100.0, "the plain t interval leaves the range");
        assert_eq!((s.low(), s.high()), (t.low(), 100.0));
        assert!(s.clipped());
        assert_eq!(
            s.mean_pm(|v| format!("{v:.1}")),
            format!("93.0 [{:.1}, 100.0]", t.low())
        );
        let l1 = [0.01, 0.4];
        let s = t_interval_within(&l1, 0.95, 0.0, f64::INFINITY);
        assert_eq!(s.low(), 0.0);
        // One sample: no interval at all, not a one-sided one.
        let one = t_interval_within(&[3.0], 0.95, 1.0, f64::INFINITY);
        assert_eq!((one.low(), one.high()), (f64::NEG_INFINITY, f64::INFINITY));
        assert_eq!(one.mean_pm(|v| format!("{v}")), "3 (n = 1, no interval)");
    }

    /// Wilson's interval: inside [0, 1], not of zero width at 0 of n or n of n; the textbook
    /// value at 0 of 6 (z = 1.96: z^2 / (n + z^2) = 0.3903).
    #[test]
    fn wilson_intervals() {
        let p = wilson(0, 6, 0.95).unwrap();
        assert_eq!(p.low, 0.0);
        assert!((p.high - 0.390334).abs() < 1e-5, "{}", p.high);
        let q = wilson(6, 6, 0.95).unwrap();
        assert!((q.low - (1.0 - 0.390334)).abs() < 1e-5 && q.high == 1.0);
        let r = wilson(3, 10, 0.95).unwrap();
        assert!(
            (r.low - 0.10779).abs() < 1e-4 && (r.high - 0.60322).abs() < 1e-4,
            "{r:?}"
        );
        assert!(wilson(0, 0, 0.95).is_none());
    }

    /// The bootstrap seed comes from the data: equal data, equal seeds; other data, others.
    #[test]
    fn data_seeds_follow_the_data() {
        let a = [1.0, 2.0];
        let b = [1.0, 2.0];
        assert_eq!(data_seed(7, &[&a]), data_seed(7, &[&b]));
        assert_ne!(data_seed(7, &[&a]), data_seed(7, &[&[2.0, 1.0]]));
        assert_ne!(data_seed(7, &[&a[..1], &a[1..]]), data_seed(7, &[&a]));
    }

    #[test]
    fn t_interval_matches_table() {
        // n = 10, t_{0.975, 9} = 2.262157
        let xs: Vec<f64> = (1..=10).map(f64::from).collect();
        let s = ci95(&xs);
        assert!((s.mean - 5.5).abs() < 1e-12);
        let expect = 2.262157 * std_dev(&xs) / 10f64.sqrt();
        assert!((s.half_width - expect).abs() < 1e-5, "{}", s.half_width);
        assert!(s.contains(5.0) && !s.contains(8.0));
        assert!(ci95(&[1.0]).half_width.is_infinite());
    }

    #[test]
    fn one_sample_prints_no_interval_not_infinity() {
        let one = ci95(&[2.5]).to_string();
        assert_eq!(one, "2.5000 (n = 1, no interval)");
        assert!(!one.contains("inf") && !one.contains('±'), "{one}");
        let two = ci95(&[1.0, 3.0]).to_string();
        assert!(
            two.starts_with("2.0000 ± ") && two.ends_with("(95% CI, n = 2)"),
            "{two}"
        );
    }

    #[test]
    fn bootstrap_covers_mean() {
        let xs: Vec<f64> = (0..200).map(|i| (i % 17) as f64).collect();
        let (lo, hi) = bootstrap_interval(&xs, mean, 0.95, 2000, 1);
        let m = mean(&xs);
        assert!(lo < m && m < hi && hi - lo < 2.0, "{lo} {m} {hi}");
    }
}
