//! rliable's aggregates over a `runs x tasks` score matrix ([`ScoreMatrix`]): the aggregate
//! IQM and mean, stratified bootstrap intervals, the probability of improvement and
//! performance profiles.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{iqm, mean, quantile_sorted};

/// Scores of one method: `runs x tasks` (rliable's layout); every task has the same runs count.
pub type ScoreMatrix = Vec<Vec<f64>>;

fn flatten(m: &[Vec<f64>]) -> Vec<f64> {
    m.iter().flatten().copied().collect()
}

/// rliable's aggregate IQM over all runs and tasks.
pub fn aggregate_iqm(scores: &[Vec<f64>]) -> f64 {
    iqm(&flatten(scores))
}

/// rliable's aggregate mean: the mean over tasks of the mean over runs.
pub fn aggregate_mean(scores: &[Vec<f64>]) -> f64 {
    let tasks = scores.first().map_or(0, Vec::len);
    let per_task: Vec<f64> = (0..tasks)
        .map(|t| mean(&scores.iter().map(|r| r[t]).collect::<Vec<_>>()))
        .collect();
    mean(&per_task)
}

/// One stratified resample: runs drawn with replacement within each task.
fn stratified_resample(scores: &[Vec<f64>], rng: &mut ChaCha8Rng) -> ScoreMatrix {
    let runs = scores.len();
    let tasks = scores.first().map_or(0, Vec::len);
    let mut out = vec![vec![0.0; tasks]; runs];
    for t in 0..tasks {
        for row in out.iter_mut() {
            row[t] = scores[rng.gen_range(0..runs)][t];
        }
    }
    out
}

/// Percentile interval of a sorted bootstrap distribution at `level`.
fn percentile_interval(mut stats: Vec<f64>, level: f64) -> (f64, f64) {
    stats.sort_by(f64::total_cmp);
    let a = (1.0 - level) / 2.0;
    (quantile_sorted(&stats, a), quantile_sorted(&stats, 1.0 - a))
}

/// A point estimate with a stratified bootstrap interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// The statistic of the scores themselves.
    pub point: f64,
    /// Low end of the percentile interval; NaN without scores or resamples.
    pub low: f64,
    /// High end of the percentile interval; NaN without scores or resamples.
    pub high: f64,
}

/// `statistic` of `scores` with a stratified percentile bootstrap interval (rliable's
/// `get_interval_estimates`), `reps` resamples from `seed`.
pub fn stratified_bootstrap(
    scores: &[Vec<f64>],
    statistic: fn(&[Vec<f64>]) -> f64,
    level: f64,
    reps: usize,
    seed: u64,
) -> Estimate {
    let point = statistic(scores);
    if scores.is_empty() || reps == 0 {
        return Estimate {
            point,
            low: f64::NAN,
            high: f64::NAN,
        };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let stats: Vec<f64> = (0..reps)
        .map(|_| statistic(&stratified_resample(scores, &mut rng)))
        .collect();
    let (low, high) = percentile_interval(stats, level);
    Estimate { point, low, high }
}

/// rliable's probability of improvement P(X > Y): per task the Mann-Whitney U statistic of X
/// over Y divided by the number of pairs (ties count half; identical columns 0.5), averaged over
/// tasks. `x` and `y` are `runs x tasks` with the same tasks.
pub fn probability_of_improvement(x: &[Vec<f64>], y: &[Vec<f64>]) -> f64 {
    let tasks = x.first().map_or(0, Vec::len);
    let per_task: Vec<f64> = (0..tasks)
        .map(|t| {
            let xs: Vec<f64> = x.iter().map(|r| r[t]).collect();
            let ys: Vec<f64> = y.iter().map(|r| r[t]).collect();
            if xs == ys {
                return 0.5;
            }
            let mut u = 0.0;
            for a in &xs {
                for b in &ys {
                    if a > b {
                        u += 1.0;
                    } else if a == b {
                        u += 0.5;
                    }
                }
            }
            u / (xs.len() * ys.len()) as f64
        })
        .collect();
    mean(&per_task)
}

/// Probability of improvement with a stratified bootstrap interval: X's and Y's runs are
/// resampled independently within each task (rliable's `StratifiedIndependentBootstrap`).
pub fn probability_of_improvement_interval(
    x: &[Vec<f64>],
    y: &[Vec<f64>],
    level: f64,
    reps: usize,
    seed: u64,
) -> Estimate {
    let point = probability_of_improvement(x, y);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let stats: Vec<f64> = (0..reps)
        .map(|_| {
            let xs = stratified_resample(x, &mut rng);
            let ys = stratified_resample(y, &mut rng);
            probability_of_improvement(&xs, &ys)
        })
        .collect();
    let (low, high) = percentile_interval(stats, level);
    Estimate { point, low, high }
}

/// rliable's performance profile (score distribution): for each `tau`, the fraction of all
/// runs and tasks whose score is above `tau`.
pub fn performance_profile(scores: &[Vec<f64>], taus: &[f64]) -> Vec<f64> {
    let all = flatten(scores);
    taus.iter()
        .map(|&tau| all.iter().filter(|&&s| s > tau).count() as f64 / all.len().max(1) as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn improvement_and_profiles() {
        let x = vec![vec![3.0, 1.0], vec![4.0, 1.0]];
        let y = vec![vec![1.0, 1.0], vec![2.0, 1.0]];
        // task 0: X always above Y (1.0); task 1: identical columns (0.5)
        assert_eq!(probability_of_improvement(&x, &y), 0.75);
        assert_eq!(probability_of_improvement(&y, &x), 0.25);
        assert_eq!(
            performance_profile(&x, &[0.0, 2.0, 5.0]),
            vec![1.0, 0.5, 0.0]
        );
        let e = stratified_bootstrap(&x, aggregate_iqm, 0.95, 500, 3);
        assert!(e.low <= e.point && e.point <= e.high);
        assert_eq!(
            e,
            stratified_bootstrap(&x, aggregate_iqm, 0.95, 500, 3),
            "seeded"
        );
    }
}
