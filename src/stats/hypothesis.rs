//! Hypothesis tests: Welch's and the paired t-test, the Wilcoxon signed-rank test (scipy's
//! exact, permutation and normal methods), the one-way ANOVA with eta^2, and Holm's
//! step-down adjustment of p-values.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor, Normal, StudentsT};

use super::{mean, std_dev};

/// Welch's unequal-variance t-test of `a` against `b`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Welch {
    /// The t statistic, `(mean(a) - mean(b)) / se`; positive when `a` is higher (paired: of the mean difference).
    pub t: f64,
    /// Degrees of freedom: Welch-Satterthwaite (fractional), or `k - 1` for the paired test.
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
    /// Which null distribution gave `p`: exact, permutation or normal.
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
}
