//! Statistics for results: means with Student-t intervals, bootstrap intervals, IQM.
//!
//! Every interval is computed from the samples it is given; nothing is looked up or assumed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use statrs::distribution::{ContinuousCDF, StudentsT};

/// Mean and a two-sided confidence interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    pub n: usize,
    pub mean: f64,
    /// Sample standard deviation (n - 1 in the denominator); 0 for n < 2.
    pub std: f64,
    /// Half-width of the interval (`mean +- half_width`); infinite for n < 2.
    pub half_width: f64,
    pub level: f64,
}

impl Summary {
    pub fn low(&self) -> f64 {
        self.mean - self.half_width
    }

    pub fn high(&self) -> f64 {
        self.mean + self.half_width
    }

    /// Whether `x` lies within the interval.
    pub fn contains(&self, x: f64) -> bool {
        x >= self.low() && x <= self.high()
    }
}

impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.4} ± {:.4} ({:.0}% CI, n = {})",
            self.mean,
            self.half_width,
            self.level * 100.0,
            self.n
        )
    }
}

pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample standard deviation (n - 1); 0 for fewer than two samples.
pub fn std_dev(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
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
    }
}

/// 95% Student-t interval, the default for printed summaries.
pub fn ci95(xs: &[f64]) -> Summary {
    t_interval(xs, 0.95)
}

/// Interquartile mean: the mean of the middle 50% of the sorted samples (rliable's IQM), with
/// fractional weights at the cut points so it is defined for any n.
pub fn iqm(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len() as f64;
    let (lo, hi) = (0.25 * n, 0.75 * n);
    let mut acc = 0.0;
    for (i, x) in v.iter().enumerate() {
        let (a, b) = (i as f64, i as f64 + 1.0);
        let w = (b.min(hi) - a.max(lo)).max(0.0);
        acc += w * x;
    }
    acc / (hi - lo)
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
    fn iqm_of_known_samples() {
        assert_eq!(iqm(&[1.0, 2.0, 3.0, 4.0]), 2.5);
        // 8 samples: middle four are 3,4,5,6
        assert_eq!(iqm(&[8.0, 1.0, 2.0, 7.0, 3.0, 6.0, 5.0, 4.0]), 4.5);
        // outliers do not move it
        assert_eq!(iqm(&[-1e9, 3.0, 4.0, 5.0, 6.0, 4.0, 5.0, 1e9]), 4.5);
    }

    #[test]
    fn bootstrap_covers_mean() {
        let xs: Vec<f64> = (0..200).map(|i| (i % 17) as f64).collect();
        let (lo, hi) = bootstrap_interval(&xs, mean, 0.95, 2000, 1);
        let m = mean(&xs);
        assert!(lo < m && m < hi && hi - lo < 2.0, "{lo} {m} {hi}");
    }
}
