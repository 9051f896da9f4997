//! Statistics for results: means with Student-t intervals, bootstrap intervals, IQM, paired
//! t and Wilcoxon signed-rank tests, medians.
//!
//! Every interval is computed from the samples it is given; nothing is looked up or assumed.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor, Normal, StudentsT};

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
    pub k: usize,
    pub n: usize,
    pub low: f64,
    pub high: f64,
}

impl Proportion {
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

/// Welch's unequal-variance t-test of `a` against `b`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Welch {
    pub t: f64,
    pub df: f64,
    /// Two-sided p-value.
    pub p: f64,
}

/// Welch's t-test (as `scipy.stats.ttest_ind(a, b, equal_var=False)`); `None` when either side
/// has fewer than two samples or both have no variance.
pub fn welch_t_test(a: &[f64], b: &[f64]) -> Option<Welch> {
    if a.len() < 2 || b.len() < 2 {
        return None;
    }
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (va, vb) = (std_dev(a).powi(2) / na, std_dev(b).powi(2) / nb);
    let se2 = va + vb;
    if se2 <= 0.0 || !se2.is_finite() {
        return None;
    }
    let t = (mean(a) - mean(b)) / se2.sqrt();
    let df = se2 * se2 / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    let p = (2.0 * dist.cdf(-t.abs())).min(1.0);
    Some(Welch { t, df, p })
}

/// The paired t-test of `a` against `b` (as `scipy.stats.ttest_rel(a, b)`): a one-sample t-test
/// of the differences `a[i] - b[i]`, `df = k - 1`. `None` with fewer than two pairs, unequal
/// lengths, or differences without variance.
pub fn paired_t_test(a: &[f64], b: &[f64]) -> Option<Welch> {
    if a.len() != b.len() || a.len() < 2 {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let k = d.len() as f64;
    let se = std_dev(&d) / k.sqrt();
    if se <= 0.0 || !se.is_finite() {
        return None;
    }
    let t = mean(&d) / se;
    let df = k - 1.0;
    let dist = StudentsT::new(0.0, 1.0, df).ok()?;
    let p = (2.0 * dist.cdf(-t.abs())).min(1.0);
    Some(Welch { t, df, p })
}

/// The median (numpy's: the mean of the two middle values for an even count); NaN when empty.
pub fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    quantile_sorted(&v, 0.5)
}

/// How [`wilcoxon_signed_rank`] computed its p-value (scipy's `method="auto"` choice).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WilcoxonMethod {
    /// The exact null distribution of the signed-rank statistic (n <= 50, no ties, no zeros).
    Exact,
    /// Every one of the 2^n sign flips of the observed differences, with their average ranks
    /// (n <= 13 with ties or zeros; scipy's exhaustive permutation test).
    Permutation,
    /// The normal approximation with the tie correction of the variance and no continuity
    /// correction (n > 50, or ties or zeros with n > 13).
    Normal,
}

impl WilcoxonMethod {
    /// The name written into the report (`exact`, `permutation`, `normal`).
    pub fn name(self) -> &'static str {
        match self {
            WilcoxonMethod::Exact => "exact",
            WilcoxonMethod::Permutation => "permutation",
            WilcoxonMethod::Normal => "normal",
        }
    }
}

/// The Wilcoxon signed-rank test of differences.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Wilcoxon {
    /// `min(R+, R-)`: the smaller of the rank sums of the positive and negative differences
    /// (scipy's statistic for the two-sided test).
    pub statistic: f64,
    /// Two-sided p-value.
    pub p: f64,
    /// Differences given (zeros included).
    pub n: usize,
    /// Zero differences, dropped before ranking (`zero_method="wilcox"`).
    pub zeros: usize,
    pub method: WilcoxonMethod,
}

/// The two-sided Wilcoxon signed-rank test of `d` (paired differences) against a median of 0,
/// as `scipy.stats.wilcoxon(d)` with its defaults (scipy 1.17: `zero_method="wilcox"`,
/// `correction=False`, `method="auto"`): zeros are dropped, the absolute values of the rest
/// ranked (ties get their average rank), `R+` is the rank sum of the positive ones. The
/// p-value, by the size `n` of `d` (zeros counted):
/// - n <= 50 without ties or zeros: the exact distribution of `R+`,
///   `p = 2 min(P(R+ <= r), P(R+ >= r))`, at most 1;
/// - n <= 13 with ties or zeros: the same over all 2^n sign flips of the observed ranks;
/// - otherwise: `z = (r - m(m+1)/4) / sqrt((m(m+1)(2m+1) - sum(t^3 - t)/2) / 24)` over the
///   m nonzero differences (t the sizes of the tie groups), `p = 2 Phi(-|z|)`.
///
/// `None` when `d` is empty, has no nonzero difference, or holds a non-finite value.
pub fn wilcoxon_signed_rank(d: &[f64]) -> Option<Wilcoxon> {
    if d.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let n = d.len();
    let mut nz: Vec<f64> = d.iter().copied().filter(|x| *x != 0.0).collect();
    let zeros = n - nz.len();
    let m = nz.len();
    if m == 0 {
        return None;
    }
    nz.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    // Average ranks, doubled so that they are integers; tie group sizes.
    let mut rank2 = vec![0u64; m];
    let mut ties = Vec::new();
    let mut i = 0;
    while i < m {
        let mut j = i;
        while j + 1 < m && nz[j + 1].abs() == nz[i].abs() {
            j += 1;
        }
        // ranks i+1 ..= j+1, average (i + j + 2) / 2, doubled: i + j + 2
        for r in rank2.iter_mut().take(j + 1).skip(i) {
            *r = (i + j + 2) as u64;
        }
        ties.push(j - i + 1);
        i = j + 1;
    }
    let has_ties = ties.iter().any(|&t| t > 1);
    let r_plus2: u64 = nz
        .iter()
        .zip(&rank2)
        .filter(|(x, _)| **x > 0.0)
        .map(|(_, r)| r)
        .sum();
    let total2: u64 = rank2.iter().sum();
    let r_plus = r_plus2 as f64 / 2.0;
    let statistic = r_plus.min((total2 - r_plus2) as f64 / 2.0);
    let method = if n > 50 {
        WilcoxonMethod::Normal
    } else if !has_ties && zeros == 0 {
        WilcoxonMethod::Exact
    } else if n <= 13 {
        WilcoxonMethod::Permutation
    } else {
        WilcoxonMethod::Normal
    };
    let p = match method {
        WilcoxonMethod::Exact | WilcoxonMethod::Permutation => {
            // Null distribution of 2 R+: each rank's sign is + or - with probability 1/2.
            let mut counts = vec![0f64; total2 as usize + 1];
            counts[0] = 1.0;
            let mut top = 0usize;
            for &r in &rank2 {
                let r = r as usize;
                for s in (0..=top).rev() {
                    if counts[s] != 0.0 {
                        counts[s + r] += counts[s];
                    }
                }
                top += r;
            }
            let all: f64 = counts.iter().sum();
            let obs = r_plus2 as usize;
            let le: f64 = counts[..=obs].iter().sum::<f64>() / all;
            let ge: f64 = counts[obs..].iter().sum::<f64>() / all;
            (2.0 * le.min(ge)).min(1.0)
        }
        WilcoxonMethod::Normal => {
            let mf = m as f64;
            let tie: f64 = ties.iter().map(|&t| (t * t * t - t) as f64).sum();
            let se = ((mf * (mf + 1.0) * (2.0 * mf + 1.0) - tie / 2.0) / 24.0).sqrt();
            let z = (r_plus - mf * (mf + 1.0) / 4.0) / se;
            let normal = Normal::new(0.0, 1.0).expect("standard normal");
            (2.0 * normal.cdf(-z.abs())).min(1.0)
        }
    };
    Some(Wilcoxon {
        statistic,
        p,
        n,
        zeros,
        method,
    })
}

/// A one-way analysis of variance over groups (e.g. one group per character, its samples the
/// placements): the between-group share of the variance and Fisher's F test.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Anova {
    /// `eta^2 = SS_between / SS_total` in `[0, 1]`; `NaN` when every sample is equal.
    pub eta2: f64,
    /// `F = (SS_between / df_between) / (SS_within / df_within)`; infinite when the groups
    /// differ but not within, `NaN` when nothing varies or a degree of freedom is 0.
    pub f: f64,
    /// `groups - 1`.
    pub df_between: usize,
    /// `samples - groups`.
    pub df_within: usize,
    /// `P(F' >= F)` under the null of equal group means (as `scipy.stats.f_oneway`); `NaN`
    /// where `F` is.
    pub p: f64,
}

/// One-way ANOVA of `groups` (each a list of samples; empty groups are skipped).
pub fn one_way_anova(groups: &[Vec<f64>]) -> Anova {
    let groups: Vec<&Vec<f64>> = groups.iter().filter(|g| !g.is_empty()).collect();
    let all: Vec<f64> = groups.iter().flat_map(|g| g.iter().copied()).collect();
    let grand = mean(&all);
    let ss_total: f64 = all.iter().map(|x| (x - grand).powi(2)).sum();
    let ss_between: f64 = groups
        .iter()
        .map(|g| g.len() as f64 * (mean(g) - grand).powi(2))
        .sum();
    let ss_within: f64 = groups
        .iter()
        .map(|g| {
            let m = mean(g);
            g.iter().map(|x| (x - m).powi(2)).sum::<f64>()
        })
        .sum();
    let df_between = groups.len().saturating_sub(1);
    let df_within = all.len().saturating_sub(groups.len());
    let eta2 = if ss_total > 0.0 {
        (ss_between / ss_total).clamp(0.0, 1.0)
    } else {
        f64::NAN
    };
    let (f, p) = if df_between == 0 || df_within == 0 || ss_total <= 0.0 {
        (f64::NAN, f64::NAN)
    } else if ss_within <= 0.0 {
        (f64::INFINITY, 0.0)
    } else {
        let f = (ss_between / df_between as f64) / (ss_within / df_within as f64);
        let p = FisherSnedecor::new(df_between as f64, df_within as f64)
            .map_or(f64::NAN, |d| (1.0 - d.cdf(f)).clamp(0.0, 1.0));
        (f, p)
    };
    Anova {
        eta2,
        f,
        df_between,
        df_within,
        p,
    }
}

/// Holm's step-down adjustment of `p` (family-wise error), in the input order
/// (as `statsmodels.stats.multitest.multipletests(p, method="holm")`).
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let mut out = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        let adj = ((m - rank) as f64 * p[i]).min(1.0);
        running = running.max(adj);
        out[i] = running;
    }
    out
}

/// Holm's adjustment over the entries that have a p-value (`None`: no test), in the input order.
pub fn holm_where_tested(p: &[Option<f64>]) -> Vec<Option<f64>> {
    let adj = holm(&p.iter().flatten().copied().collect::<Vec<_>>());
    let mut adj = adj.into_iter();
    p.iter().map(|x| x.and_then(|_| adj.next())).collect()
}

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
    pub point: f64,
    pub low: f64,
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
mod bounded_tests {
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
}

#[cfg(test)]
mod tests {
    #[test]
    fn one_way_anova_matches_scipy() {
        // SS_total 40, SS_between 24, F(2, 6) = (24 / 2) / (16 / 6) = 4.5; with 2 numerator
        // degrees of freedom P(F' >= f) = (1 + 2 f / 6)^-3 = 2.5^-3 = 0.064 exactly.
        let a = super::one_way_anova(&[
            vec![1.0, 2.0, 3.0],
            vec![2.0, 4.0, 6.0],
            vec![5.0, 5.0, 8.0],
        ]);
        assert!((a.f - 4.5).abs() < 1e-12, "{a:?}");
        assert!((a.p - 0.064).abs() < 1e-9, "{a:?}");
        assert!((a.eta2 - 0.6).abs() < 1e-12, "{a:?}");
        assert_eq!((a.df_between, a.df_within), (2, 6));
        let flat = super::one_way_anova(&[vec![1.0, 1.0], vec![1.0, 1.0]]);
        assert!(flat.eta2.is_nan() && flat.f.is_nan());
        let apart = super::one_way_anova(&[vec![1.0, 1.0], vec![2.0, 2.0]]);
        assert_eq!((apart.eta2, apart.f, apart.p), (1.0, f64::INFINITY, 0.0));
    }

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
    fn paired_t_test_matches_scipy() {
        // scipy.stats.ttest_rel([1.0, 2.5, 3.1, 4.7, 5.2], [0.8, 2.9, 2.2, 4.1, 4.0])
        let a = [1.0, 2.5, 3.1, 4.7, 5.2];
        let b = [0.8, 2.9, 2.2, 4.1, 4.0];
        let w = paired_t_test(&a, &b).unwrap();
        assert!((w.t - 1.790287185098583).abs() < 1e-12, "{}", w.t);
        assert!((w.p - 0.14790115775852858).abs() < 1e-9, "{}", w.p);
        assert_eq!(w.df, 4.0);
        assert!(paired_t_test(&a, &b[..4]).is_none());
        assert!(
            paired_t_test(&[1.0, 2.0], &[0.0, 1.0]).is_none(),
            "no variance"
        );
    }

    #[test]
    fn wilcoxon_matches_scipy() {
        // scipy.stats.wilcoxon(d) (scipy 1.17.1, defaults): (statistic, p)
        let cases: [(&[f64], f64, f64, WilcoxonMethod); 4] = [
            (
                &[1.5, -0.3, 2.2, 0.7, -1.1],
                4.0,
                0.4375,
                WilcoxonMethod::Exact,
            ),
            (
                &[1.0, 2.0, 3.0, 4.0, 5.0],
                0.0,
                0.0625,
                WilcoxonMethod::Exact,
            ),
            (&[-1.0, 2.0], 1.0, 1.0, WilcoxonMethod::Exact),
            // a tie (0.3, 0.3; |-0.2| = 0.2) and a zero: the 2^7 sign flips
            (
                &[0.2, -0.1, 0.3, 0.3, 0.0, 0.5, -0.2],
                3.5,
                0.1875,
                WilcoxonMethod::Permutation,
            ),
        ];
        for (d, stat, p, method) in cases {
            let w = wilcoxon_signed_rank(d).unwrap();
            assert_eq!(w.statistic, stat, "{d:?}");
            assert!((w.p - p).abs() < 1e-12, "{d:?}: {} vs {p}", w.p);
            assert_eq!(w.method, method, "{d:?}");
        }
        // n = 20 with ties and two zeros: the normal approximation
        let d = [
            0.8, 1.3, 0.8, -0.8, 1.4, 0.9, -0.0, 1.1, 0.9, 0.8, 0.5, 1.0, -0.2, 0.3, 0.0, 1.1, 0.5,
            0.2, -0.3, 0.2,
        ];
        let w = wilcoxon_signed_rank(&d).unwrap();
        assert_eq!((w.statistic, w.zeros, w.n), (16.0, 2, 20));
        assert_eq!(w.method, WilcoxonMethod::Normal);
        assert!((w.p - 0.002419521787322154).abs() < 1e-12, "{}", w.p);
        // symmetric in the sign of the differences
        let neg: Vec<f64> = d.iter().map(|x| -x).collect();
        assert_eq!(wilcoxon_signed_rank(&neg).unwrap().p, w.p);
        assert!(wilcoxon_signed_rank(&[]).is_none());
        assert!(wilcoxon_signed_rank(&[0.0, 0.0]).is_none());
        assert!(wilcoxon_signed_rank(&[1.0, f64::NAN]).is_none());
    }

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

    #[test]
    fn bootstrap_covers_mean() {
        let xs: Vec<f64> = (0..200).map(|i| (i % 17) as f64).collect();
        let (lo, hi) = bootstrap_interval(&xs, mean, 0.95, 2000, 1);
        let m = mean(&xs);
        assert!(lo < m && m < hi && hi - lo < 2.0, "{lo} {m} {hi}");
    }

    #[test]
    fn welch_and_holm() {
        let a = [1.0, 2.0, 3.0, 4.0, 5.0];
        let b = [2.0, 4.0, 6.0, 8.0, 10.0, 12.0];
        let w = welch_t_test(&a, &b).unwrap();
        assert!(w.t < 0.0 && w.p > 0.0 && w.p < 0.05, "{w:?}");
        assert!(w.df > 4.0 && w.df < 9.0);
        assert_eq!(welch_t_test(&a, &a).unwrap().p, 1.0);
        assert!(welch_t_test(&[1.0], &b).is_none());
        let adj = holm(&[0.01, 0.04, 0.03]);
        assert!((adj[0] - 0.03).abs() < 1e-12);
        assert!((adj[2] - 0.06).abs() < 1e-12);
        assert!((adj[1] - 0.06).abs() < 1e-12, "step-down keeps the order");
    }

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
