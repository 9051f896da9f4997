//! Statistics for results: means with Student-t intervals, bootstrap intervals, IQM, paired
//! t and Wilcoxon signed-rank tests, medians.
//!
//! Every interval is computed from the samples it is given; nothing is looked up or assumed.
//!
//! This module holds the descriptive statistics (mean, standard deviation, median, quantiles,
//! IQM); the rest is in
//! * [`intervals`]: [`Summary`] and the Student-t intervals, Wilson's interval of a proportion,
//!   the percentile bootstrap and its data-derived seed;
//! * [`hypothesis`]: Welch's and the paired t-test, the Wilcoxon signed-rank test, the one-way
//!   ANOVA, Holm's adjustment;
//! * [`aggregates`]: rliable's aggregates over runs x tasks (IQM, mean, stratified bootstrap,
//!   probability of improvement, performance profiles).
//!
//! Every item is re-exported here: `stats::X` names them all.

pub mod aggregates;
pub mod hypothesis;
pub mod intervals;

pub use aggregates::{
    aggregate_iqm, aggregate_mean, performance_profile, probability_of_improvement,
    probability_of_improvement_interval, stratified_bootstrap, Estimate, ScoreMatrix,
};
pub use hypothesis::{
    holm, holm_where_tested, one_way_anova, paired_t_test, welch_t_test, wilcoxon_signed_rank,
    Anova, Welch, Wilcoxon, WilcoxonMethod,
};
pub use intervals::{
    bootstrap_interval, ci95, data_seed, mean_pm, t_interval, t_interval_within, wilson,
    Proportion, Summary,
};

/// The arithmetic mean; `NaN` when empty.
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

/// Interquartile mean as rliable computes it (`scipy.stats.trim_mean(x, 0.25)`): sort, drop
/// `floor(n / 4)` samples at each end, average the rest.
pub fn iqm(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let cut = v.len() / 4;
    mean(&v[cut..v.len() - cut])
}

/// The `p`-quantile of sorted samples with linear interpolation (numpy's default).
pub fn quantile_sorted(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let h = p.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = h.ceil() as usize;
    v[lo] + (h - lo as f64) * (v[hi] - v[lo])
}

/// The median (numpy's: the mean of the two middle values for an even count); NaN when empty.
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    quantile_sorted(&v, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, -1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[-113.0, 1.0, 2.0, 119.0, 0.5]), 1.0);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn iqm_of_known_samples() {
        assert_eq!(iqm(&[1.0, 2.0, 3.0, 4.0]), 2.5);
        // 8 samples: middle four are 3,4,5,6
        assert_eq!(iqm(&[8.0, 1.0, 2.0, 7.0, 3.0, 6.0, 5.0, 4.0]), 4.5);
        // outliers do not move it
        assert_eq!(iqm(&[-1e9, 3.0, 4.0, 5.0, 6.0, 4.0, 5.0, 1e9]), 4.5);
    }
}
