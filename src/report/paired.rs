//! Paired differences to the reference (`paired.csv`): each method minus the reference in the
//! same societies, with the training seed as the unit where there are several; a paired
//! t-test, a Wilcoxon signed-rank test and the median, Holm's correction for each.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use anyhow::Result;

use super::doc::Page;
use super::load::Data;
use super::scores::main_scores;
use super::svg;
use super::{f, ordered, strings};
use crate::io::write_csv_atomic;
use crate::stats;

/// The unit of a paired test: what one difference is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    /// Several training seeds: the unit is the training seed, its difference the mean over its
    /// evaluation societies (societies of one seed share its policy: they are not independent
    /// replicates of the method).
    TrainingSeed,
    /// One training seed: the unit is the evaluation society. Within-seed evidence only: it
    /// says how this one trained policy behaves, not how the method does across training.
    Society,
}

impl Unit {
    /// The name in `paired.csv` (`training_seed`, `society`).
    pub fn name(self) -> &'static str {
        match self {
            Unit::TrainingSeed => "training_seed",
            Unit::Society => "society",
        }
    }
}

/// One cell of the paired table: a method minus the reference at one n, paired by training seed
/// and evaluation society (both ran in the same societies: the EFT methods and
/// `without:<learner>` against an EFT-method reference).
#[derive(Clone, Debug)]
pub struct PairedCell {
    /// The experiment's name.
    pub experiment: String,
    /// The method compared with the reference.
    pub method: String,
    /// The society's diversity level n.
    pub n: u64,
    /// What one difference is: a training seed (the mean over its societies) where the cell
    /// has several, else an evaluation society.
    pub unit: Unit,
    /// (training seed, evaluation society) pairs the cell rests on.
    pub pairs: usize,
    /// The mean difference of each training seed (over its societies), by seed.
    pub seed_means: Vec<(u64, f64)>,
    /// The differences' mean and 95% t interval over the units.
    pub summary: stats::Summary,
    /// Paired t-test over the units (`df = units - 1`).
    pub test: Option<stats::Welch>,
    /// Holm's adjustment of the t-test p-values across the table (`None` without a test).
    pub p_holm: Option<f64>,
    /// Wilcoxon signed-rank test of the units' differences.
    pub wilcoxon: Option<stats::Wilcoxon>,
    /// Holm's adjustment of the Wilcoxon p-values across the table.
    pub wilcoxon_p_holm: Option<f64>,
    /// The median of the units' differences (plain median, not Hodges-Lehmann).
    pub median: f64,
    /// The paired t-test over every (seed, society) pair as if they were independent (what
    /// `p` was before the seed became the unit); for comparison only.
    pub pairs_test: Option<stats::Welch>,
}

impl PairedCell {
    /// Whether the paired t-test is significant at 5% after Holm's correction.
    pub fn significant(&self) -> bool {
        self.p_holm.is_some_and(|p| p < 0.05)
    }

    /// The mean of the training seeds' mean differences.
    pub fn seed_mean(&self) -> f64 {
        stats::mean(&self.seed_means.iter().map(|s| s.1).collect::<Vec<_>>())
    }
}

/// The paired differences to the reference (`paired.csv`): for each method that met the same
/// societies as the reference, per n, the focal agent's return minus the reference's in each
/// (training seed, evaluation society) pair. With several training seeds the unit is the
/// training seed: each seed's differences are averaged over its societies first, and the tests
/// run across seeds ([`Unit::TrainingSeed`]); with one, across its societies
/// ([`Unit::Society`]). Per cell a paired t-test, a Wilcoxon signed-rank test and the median of
/// the units' differences; Holm's correction across the table for each test. Empty when the
/// reference is not run in the EFT-policy society.
pub fn paired(data: &Data, experiment: &str) -> Vec<PairedCell> {
    let scores = main_scores(data, experiment);
    let reference = data.reference.get(experiment).cloned().unwrap_or_default();
    if !crate::suite::methods::runs_eft_society(&reference) {
        return Vec::new();
    }
    let methods = ordered(scores.iter().map(|s| s.method.clone()));
    let ns: BTreeSet<u64> = scores.iter().map(|s| s.n).collect();
    let find = |m: &str, n: u64, seed: u64| {
        scores
            .iter()
            .find(|s| s.method == m && s.n == n && s.seed == seed)
    };
    let mut cells = Vec::new();
    for m in methods
        .iter()
        .filter(|m| **m != reference && crate::suite::methods::runs_eft_society(m))
    {
        for &n in &ns {
            // Per training seed: (the method's returns, the reference's), society by society.
            let mut by_seed: BTreeMap<u64, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
            for s in scores.iter().filter(|s| &s.method == m && s.n == n) {
                if let Some(r) = find(&reference, n, s.seed) {
                    if r.per_seed.len() == s.per_seed.len() && !s.per_seed.is_empty() {
                        let e = by_seed.entry(s.seed).or_default();
                        e.0.extend(&s.per_seed);
                        e.1.extend(&r.per_seed);
                    }
                }
            }
            if by_seed.is_empty() {
                continue;
            }
            let pairs = by_seed.values().map(|v| v.0.len()).sum();
            let (all_x, all_r): (Vec<f64>, Vec<f64>) = by_seed
                .values()
                .flat_map(|(x, r)| x.iter().copied().zip(r.iter().copied()))
                .unzip();
            let pairs_test = stats::paired_t_test(&all_x, &all_r);
            let seed_means: Vec<(u64, f64)> = by_seed
                .iter()
                .map(|(seed, (x, r))| (*seed, stats::mean(x) - stats::mean(r)))
                .collect();
            let (unit, xs, rs) = if by_seed.len() > 1 {
                let x: Vec<f64> = by_seed.values().map(|v| stats::mean(&v.0)).collect();
                let r: Vec<f64> = by_seed.values().map(|v| stats::mean(&v.1)).collect();
                (Unit::TrainingSeed, x, r)
            } else {
                let (x, r) = by_seed.into_values().next().expect("one seed");
                (Unit::Society, x, r)
            };
            let d: Vec<f64> = xs.iter().zip(&rs).map(|(x, r)| x - r).collect();
            cells.push(PairedCell {
                experiment: experiment.to_string(),
                method: m.clone(),
                n,
                unit,
                pairs,
                seed_means,
                summary: stats::ci95(&d),
                test: stats::paired_t_test(&xs, &rs),
                p_holm: None,
                wilcoxon: stats::wilcoxon_signed_rank(&d),
                wilcoxon_p_holm: None,
                median: stats::median(&d),
                pairs_test,
            });
        }
    }
    let p: Vec<Option<f64>> = cells.iter().map(|c| c.test.map(|w| w.p)).collect();
    for (c, adj) in cells.iter_mut().zip(stats::holm_where_tested(&p)) {
        c.p_holm = adj;
    }
    let p: Vec<Option<f64>> = cells.iter().map(|c| c.wilcoxon.map(|w| w.p)).collect();
    for (c, adj) in cells.iter_mut().zip(stats::holm_where_tested(&p)) {
        c.wilcoxon_p_holm = adj;
    }
    cells
}

/// `paired.csv`: one row per [`PairedCell`], with the experiment's reference.
pub fn write_csv(path: &Path, data: &Data, tables: &[(String, Vec<PairedCell>)]) -> Result<()> {
    let opt = |v: Option<f64>| v.map_or(String::new(), f);
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "method",
            "n",
            "reference",
            "pairs",
            "mean_diff",
            "ci95_low",
            "ci95_high",
            "t",
            "p",
            "p_holm",
            "significant",
            "unit",
            "units",
            "df",
            "wilcoxon_statistic",
            "wilcoxon_p",
            "wilcoxon_method",
            "wilcoxon_p_holm",
            "median_diff",
            "seed_mean_diffs",
            "seeds",
            "seed_mean_diff",
            "pairs_t_p",
        ]),
        tables.iter().flat_map(|(e, cells)| {
            let reference = data.reference.get(e).cloned().unwrap_or_default();
            cells.iter().map(move |c| {
                vec![
                    c.experiment.clone(),
                    c.method.clone(),
                    c.n.to_string(),
                    reference.clone(),
                    c.pairs.to_string(),
                    f(c.summary.mean),
                    f(c.summary.low()),
                    f(c.summary.high()),
                    opt(c.test.map(|w| w.t)),
                    opt(c.test.map(|w| w.p)),
                    opt(c.p_holm),
                    c.significant().to_string(),
                    c.unit.name().to_string(),
                    c.summary.n.to_string(),
                    opt(c.test.map(|w| w.df)),
                    opt(c.wilcoxon.map(|w| w.statistic)),
                    opt(c.wilcoxon.map(|w| w.p)),
                    c.wilcoxon
                        .map_or(String::new(), |w| w.method.name().to_string()),
                    opt(c.wilcoxon_p_holm),
                    f(c.median),
                    c.seed_means
                        .iter()
                        .map(|(s, d)| format!("s{s}:{}", f(*d)))
                        .collect::<Vec<_>>()
                        .join(";"),
                    c.seed_means.len().to_string(),
                    f(c.seed_mean()),
                    opt(c.pairs_test.map(|w| w.p)),
                ]
            })
        }),
    )
}

/// `v` with its sign: `+1.5`, `-2`, `0`.
fn signed(v: f64) -> String {
    let sign = if v > 0.0 { "+" } else { "" };
    format!("{sign}{}", svg::fmt_num(v))
}

/// The paired section of one experiment: the method x n table of differences, the seed-level
/// means (with several training seeds), and every cell's tests.
pub fn section(page: &mut Page, reference: &str, ns: &[u64], cells: &[PairedCell]) {
    if cells.is_empty() {
        return;
    }
    let by_seed = cells.iter().any(|c| c.unit == Unit::TrainingSeed);
    page.para(intro(reference, cells, by_seed));
    let head = std::iter::once(format!("method − {reference}"))
        .chain(ns.iter().map(|n| format!("n = {n}")))
        .collect();
    let rows = ordered(cells.iter().map(|c| c.method.clone()))
        .into_iter()
        .map(|m| {
            let texts = ns.iter().map(|n| {
                cells
                    .iter()
                    .find(|c| c.method == m && c.n == *n)
                    .map_or("–".to_string(), cell_text)
            });
            std::iter::once(m.clone()).chain(texts).collect()
        })
        .collect();
    page.table(head, rows);
    if by_seed {
        seed_table(page, cells);
    }
    tests_table(page, cells);
}

/// The paragraph that says what the paired table's unit and cells are.
fn intro(reference: &str, cells: &[PairedCell], by_seed: bool) -> String {
    let pairs = cells.iter().map(|c| c.pairs).max().unwrap_or(0);
    let units = cells.iter().map(|c| c.summary.n).max().unwrap_or(0);
    let unit_text = if by_seed {
        format!(
            "the unit is the training seed: each seed's differences are averaged over its \
             evaluation societies first, then tested across the {units} seeds (the societies of \
             one seed share its trained policy, so they are not independent replicates). With \
             {units} units the t-test has {} degree(s) of freedom{}",
            units.saturating_sub(1),
            if units <= 5 {
                format!(
                    " and the smallest two-sided Wilcoxon p possible is {}",
                    svg::fmt_num((2.0 * 0.5f64.powi(units as i32)).min(1.0))
                )
            } else {
                String::new()
            }
        )
    } else {
        "one training seed: the unit is the evaluation society, so this is within-seed \
         evidence only (it says how this one trained policy behaves, not how the method does \
         across training runs)"
            .to_string()
    };
    format!(
        "Paired differences to `{reference}` (the same societies: training seed x evaluation \
         society, up to {pairs} pairs; {unit_text}). Cells: mean ± 95% t half-width over the \
         units; in brackets the median difference and the two-sided Wilcoxon signed-rank p \
         (scipy's defaults: exact distribution without ties or zeros, else sign flips for \
         n <= 13, else normal); † a paired t-test significant at 5% after Holm's correction \
         (`paired.csv`, which also has the seed-level means and Holm on the Wilcoxon p):"
    )
}

/// A paired cell as the table shows it.
fn cell_text(c: &PairedCell) -> String {
    let mark = if c.significant() { " †" } else { "" };
    let sign = if c.summary.mean > 0.0 { "+" } else { "" };
    let w = c.wilcoxon.map_or("–".to_string(), |w| svg::fmt_num(w.p));
    format!(
        "{sign}{}{mark} (median {}, W p {w})",
        c.summary.mean_pm(svg::fmt_num),
        signed(c.median)
    )
}

/// Each training seed's mean difference, per cell.
fn seed_table(page: &mut Page, cells: &[PairedCell]) {
    let seeds: Vec<u64> = cells
        .iter()
        .flat_map(|c| c.seed_means.iter().map(|s| s.0))
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let head = strings(&["method", "n"])
        .into_iter()
        .chain(seeds.iter().map(|s| format!("seed {s}")))
        .collect();
    let rows = cells
        .iter()
        .map(|c| {
            let per_seed = seeds.iter().map(|s| {
                c.seed_means
                    .iter()
                    .find(|x| x.0 == *s)
                    .map_or("–".to_string(), |x| signed(x.1))
            });
            [c.method.clone(), c.n.to_string()]
                .into_iter()
                .chain(per_seed)
                .collect()
        })
        .collect();
    page.text_table(
        "Seed-level mean differences (each training seed's mean over its societies):",
        head,
        rows,
    );
}

/// Every paired cell's tests.
fn tests_table(page: &mut Page, cells: &[PairedCell]) {
    let head = strings(&[
        "method",
        "n",
        "unit",
        "units",
        "pairs",
        "mean diff",
        "seed-level mean diff",
        "median diff",
        "t",
        "df",
        "t p",
        "t p (Holm)",
        "Wilcoxon W",
        "Wilcoxon p",
        "Wilcoxon method",
        "Wilcoxon p (Holm)",
        "t p over all pairs as if independent",
    ]);
    let opt = |v: Option<f64>| v.map_or("–".to_string(), svg::fmt_num);
    let rows = cells
        .iter()
        .map(|c| {
            vec![
                c.method.clone(),
                c.n.to_string(),
                c.unit.name().to_string(),
                c.summary.n.to_string(),
                c.pairs.to_string(),
                signed(c.summary.mean),
                signed(c.seed_mean()),
                signed(c.median),
                opt(c.test.map(|w| w.t)),
                opt(c.test.map(|w| w.df)),
                opt(c.test.map(|w| w.p)),
                opt(c.p_holm),
                opt(c.wilcoxon.map(|w| w.statistic)),
                opt(c.wilcoxon.map(|w| w.p)),
                c.wilcoxon
                    .map_or("–".to_string(), |w| w.method.name().to_string()),
                opt(c.wilcoxon_p_holm),
                opt(c.pairs_test.map(|w| w.p)),
            ]
        })
        .collect();
    page.text_table(
        "Every paired cell's tests (`paired.csv`): the paired t-test and the Wilcoxon \
         signed-rank test over the units, each with Holm's correction across the table; the \
         last column treats every (seed, society) pair as independent, as this report did \
         before the seed became the unit, and is shown for comparison only:",
        head,
        rows,
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::fixtures::{data, score};

    #[test]
    fn several_training_seeds_make_the_seed_the_unit() {
        // Seed 0: differences 1, 2, 3 (mean 2); seed 1: 10, 10, 40 (mean 20).
        let d = data(vec![
            score("without", 0, vec![0.0, 0.0, 0.0]),
            score("proposed", 0, vec![1.0, 2.0, 3.0]),
            score("without", 1, vec![5.0, 5.0, 5.0]),
            score("proposed", 1, vec![15.0, 15.0, 45.0]),
            score("without", 2, vec![1.0, 1.0, 1.0]),
            score("proposed", 2, vec![0.0, 0.0, -3.0]),
        ]);
        let cells = paired(&d, "e");
        assert_eq!(cells.len(), 1);
        let c = &cells[0];
        assert_eq!(c.unit, Unit::TrainingSeed);
        assert_eq!((c.pairs, c.summary.n), (9, 3), "9 pairs, 3 units");
        assert_eq!(c.seed_means, vec![(0, 2.0), (1, 20.0), (2, -2.0)]);
        assert!((c.summary.mean - 20.0 / 3.0).abs() < 1e-12);
        assert_eq!(c.median, 2.0);
        let t = c.test.unwrap();
        assert_eq!(t.df, 2.0, "df = seeds - 1, not pairs - 1");
        let want = stats::paired_t_test(&[2.0, 25.0, -1.0], &[0.0, 5.0, 1.0]).unwrap();
        assert!((t.p - want.p).abs() < 1e-12);
        let w = c.wilcoxon.unwrap();
        assert_eq!(w.n, 3);
        assert_eq!(
            w.p,
            stats::wilcoxon_signed_rank(&[2.0, 20.0, -2.0]).unwrap().p
        );
    }

    #[test]
    fn one_training_seed_makes_the_society_the_unit() {
        let d = data(vec![
            score("without", 4, vec![0.0, 0.0, 0.0, 0.0, 0.0]),
            score("proposed", 4, vec![1.0, -2.0, 3.0, 119.0, 0.5]),
        ]);
        let c = &paired(&d, "e")[0];
        assert_eq!(c.unit, Unit::Society);
        assert_eq!((c.pairs, c.summary.n), (5, 5));
        assert_eq!(c.median, 1.0, "the median ignores the 119");
        assert!((c.summary.mean - 24.3).abs() < 1e-12);
        assert_eq!(c.test.unwrap().df, 4.0);
        assert_eq!(c.wilcoxon.unwrap().method, stats::WilcoxonMethod::Exact);
    }
}
