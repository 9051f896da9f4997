//! Aggregates over an experiment's n levels, as rliable computes them (`aggregate.csv`): IQM and
//! mean with stratified-bootstrap intervals, and the probability of improvement over the
//! reference.

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::Result;

use super::doc::Page;
use super::load::{Data, Score};
use super::scores::main_scores;
use super::svg::{self, Pt};
use super::{f, ordered, strings, REPS, SEED};
use crate::io::write_csv_atomic;
use crate::stats;

/// `runs x tasks` (tasks = the n levels) of one method, over the seeds every task has.
pub fn matrix(scores: &[Score], method: &str) -> (Vec<u64>, stats::ScoreMatrix) {
    let ns: Vec<u64> = scores
        .iter()
        .filter(|s| s.method == method)
        .map(|s| s.n)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    let seeds_of = |n: u64| -> BTreeSet<u64> {
        scores
            .iter()
            .filter(|s| s.method == method && s.n == n)
            .map(|s| s.seed)
            .collect()
    };
    let mut common: Option<BTreeSet<u64>> = None;
    for &n in &ns {
        let s = seeds_of(n);
        common = Some(match common {
            None => s,
            Some(c) => c.intersection(&s).copied().collect(),
        });
    }
    let common = common.unwrap_or_default();
    let m = common
        .iter()
        .map(|&seed| {
            ns.iter()
                .map(|&n| {
                    scores
                        .iter()
                        .find(|s| s.method == method && s.n == n && s.seed == seed)
                        .map_or(f64::NAN, |s| s.focal)
                })
                .collect()
        })
        .collect();
    (ns, m)
}

/// One aggregate row (`aggregate.csv`).
#[derive(Clone, Debug)]
pub struct Aggregate {
    /// The experiment's name.
    pub experiment: String,
    /// The method aggregated (`aggregate.csv` column `method`).
    pub method: String,
    /// Interquartile mean of the focal returns over runs x tasks, with its stratified-bootstrap 95% interval.
    pub iqm: stats::Estimate,
    /// Mean of the same matrix, with its stratified-bootstrap 95% interval.
    pub mean: stats::Estimate,
    /// Training seeds every n level has (the matrix's rows).
    pub runs: usize,
    /// n levels (the matrix's columns).
    pub tasks: usize,
    /// P(method > reference) with its interval; `None` for the reference itself.
    pub improvement: Option<stats::Estimate>,
}

/// The aggregates of each method of `experiment` over its n levels (the tasks), with the
/// probability of improvement over the reference where both have the same tasks.
pub fn aggregates(data: &Data, experiment: &str) -> Vec<Aggregate> {
    let scores = main_scores(data, experiment);
    let reference = data.reference.get(experiment).cloned().unwrap_or_default();
    let (ref_ns, ref_m) = matrix(&scores, &reference);
    ordered(scores.iter().map(|s| s.method.clone()))
        .into_iter()
        .filter_map(|m| {
            let (ns, mat) = matrix(&scores, &m);
            if mat.is_empty() {
                return None;
            }
            // Seeded by the data, not the method's position: identical scores, identical
            // intervals.
            let rows: Vec<&[f64]> = mat.iter().map(Vec::as_slice).collect();
            let seed = stats::data_seed(SEED, &rows);
            let improvement = (m != reference && ns == ref_ns && !ref_m.is_empty()).then(|| {
                let both: Vec<&[f64]> = rows
                    .iter()
                    .copied()
                    .chain(ref_m.iter().map(Vec::as_slice))
                    .collect();
                let seed = stats::data_seed(SEED ^ 3, &both);
                stats::probability_of_improvement_interval(&mat, &ref_m, 0.95, REPS, seed)
            });
            Some(Aggregate {
                experiment: experiment.to_string(),
                method: m,
                iqm: stats::stratified_bootstrap(&mat, stats::aggregate_iqm, 0.95, REPS, seed),
                mean: stats::stratified_bootstrap(
                    &mat,
                    stats::aggregate_mean,
                    0.95,
                    REPS,
                    seed ^ 1,
                ),
                runs: mat.len(),
                tasks: ns.len(),
                improvement,
            })
        })
        .collect()
}

/// `aggregate.csv`: one row per [`Aggregate`].
pub fn write_csv(path: &Path, data: &Data, aggs: &[(String, Vec<Aggregate>)]) -> Result<()> {
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "method",
            "runs",
            "tasks",
            "iqm",
            "iqm_low",
            "iqm_high",
            "mean",
            "mean_low",
            "mean_high",
            "reference",
            "p_improvement",
            "p_improvement_low",
            "p_improvement_high",
        ]),
        aggs.iter().flat_map(|(e, rows)| {
            let reference = data.reference.get(e).cloned().unwrap_or_default();
            rows.iter().map(move |a| {
                vec![
                    a.experiment.clone(),
                    a.method.clone(),
                    a.runs.to_string(),
                    a.tasks.to_string(),
                    f(a.iqm.point),
                    f(a.iqm.low),
                    f(a.iqm.high),
                    f(a.mean.point),
                    f(a.mean.low),
                    f(a.mean.high),
                    reference.clone(),
                    a.improvement.map_or(String::new(), |p| f(p.point)),
                    a.improvement.map_or(String::new(), |p| f(p.low)),
                    a.improvement.map_or(String::new(), |p| f(p.high)),
                ]
            })
        }),
    )
}

/// An estimate as text: `point [low, high]`.
fn est(x: &stats::Estimate) -> String {
    format!(
        "{} [{}, {}]",
        svg::fmt_num(x.point),
        svg::fmt_num(x.low),
        svg::fmt_num(x.high)
    )
}

/// The aggregate section of experiment `e`: the table and the interval plots of the IQM and of
/// the probability of improvement.
pub fn section(page: &mut Page, e: &str, reference: &str, agg: &[Aggregate]) {
    if agg.is_empty() {
        return;
    }
    let head = [
        "method".to_string(),
        "runs x tasks".into(),
        "IQM".into(),
        "mean".into(),
        format!("P(method > {reference})"),
    ];
    let rows = agg
        .iter()
        .map(|a| {
            vec![
                a.method.clone(),
                format!("{} x {}", a.runs, a.tasks),
                est(&a.iqm),
                est(&a.mean),
                a.improvement.as_ref().map_or("–".to_string(), est),
            ]
        })
        .collect();
    page.text_table(
        format!(
            "Aggregates over the n levels (stratified bootstrap, {REPS} resamples, 95%; \
             `aggregate.csv`):"
        ),
        head.to_vec(),
        rows,
    );
    let interval = |x: &stats::Estimate| Pt {
        x: x.point,
        y: 0.0,
        lo: x.low,
        hi: x.high,
    };
    let rows: Vec<(String, Pt)> = agg
        .iter()
        .map(|a| (a.method.clone(), interval(&a.iqm)))
        .collect();
    page.plot(svg::interval_chart(
        &format!("{e}: IQM (95% stratified bootstrap CI)"),
        "IQM of return",
        &rows,
    ));
    let rows: Vec<(String, Pt)> = agg
        .iter()
        .filter_map(|a| a.improvement.map(|p| (a.method.clone(), interval(&p))))
        .collect();
    if !rows.is_empty() {
        page.plot(svg::interval_chart(
            &format!("{e}: P(method > {reference})"),
            "probability of improvement",
            &rows,
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::fixtures::{data, score};

    /// Identical scores give identical bootstrap intervals, whatever the method's position.
    #[test]
    fn identical_data_give_identical_intervals() {
        let mut scores = Vec::new();
        for seed in 0..4 {
            let x = seed as f64;
            scores.push(score("without", seed, vec![x, 2.0 * x]));
            scores.push(score("proposed", seed, vec![x * x, 1.0 - x]));
            scores.push(score("fce", seed, vec![x * x, 1.0 - x]));
        }
        let d = data(scores);
        let a = aggregates(&d, "e");
        let (p, f) = (&a[1], &a[2]);
        assert_eq!((p.method.as_str(), f.method.as_str()), ("proposed", "fce"));
        assert_eq!(p.iqm, f.iqm);
        assert_eq!(p.mean, f.mean);
        assert_eq!(p.improvement, f.improvement);
    }
}
