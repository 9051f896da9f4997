//! The noise study (`noise.csv`): inference accuracy at the largest T, with its chance
//! baselines, and the proposed method's return, against the observation-noise level.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use anyhow::Result;

use super::doc::Page;
use super::inference::mean_where_all;
use super::load::{Data, Score, Trace};
use super::svg::{self, Pt, Series};
use super::{f, strings};
use crate::io::write_csv_atomic;
use crate::stats;

/// Inference accuracy ([`Trace::accuracy`], at the largest T) and the proposed method's return
/// against the noise level.
pub struct NoiseRow {
    /// The observation-noise level of the row.
    pub noise: f64,
    /// Inference accuracy (%, at the largest T) over the traces, with its 95% t interval capped at 100.
    pub accuracy: Option<stats::Summary>,
    /// The `proposed` method's focal return (each seed's mean over the n levels), mean and 95% t interval.
    pub reward: Option<stats::Summary>,
    /// Chance baseline on the same traces: always answering the box centre
    /// ([`Trace::centre_accuracy`], mean over the traces).
    pub centre_accuracy: Option<f64>,
    /// Chance baseline on the same traces: a uniform guess in the box, expected accuracy
    /// ([`Trace::uniform_accuracy`], exact, mean over the traces).
    pub uniform_accuracy: Option<f64>,
    /// Each training seed's accuracy (the mean over its traces), by seed: with several seeds
    /// the seed is the unit, and [`NoiseRow::seed_accuracy`] is over these.
    pub seed_accuracies: Vec<(u64, f64)>,
    /// Mean and 95% t interval over the training seeds' accuracies.
    pub seed_accuracy: Option<stats::Summary>,
}

/// The noise study of `experiment`: one [`NoiseRow`] per noise level of its inference runs
/// and of its `proposed` evaluations.
pub fn noise_study(data: &Data, experiment: &str) -> Vec<NoiseRow> {
    let ts: Vec<&Trace> = data
        .traces
        .iter()
        .filter(|t| t.experiment == experiment)
        .collect();
    let tmax = ts.iter().map(|t| t.steps).max();
    let props: Vec<&Score> = data
        .scores
        .iter()
        .filter(|s| s.experiment == experiment && s.method == "proposed")
        .collect();
    let mut levels: Vec<f64> = ts
        .iter()
        .map(|t| t.noise)
        .chain(props.iter().map(|s| s.noise))
        .collect();
    levels.sort_by(f64::total_cmp);
    levels.dedup();
    levels
        .into_iter()
        .map(|noise| {
            let used: Vec<&&Trace> = ts
                .iter()
                .filter(|t| Some(t.steps) == tmax && t.noise == noise)
                .filter(|t| !t.last.is_empty())
                .collect();
            let acc: Vec<f64> = used.iter().map(|t| t.accuracy()).collect();
            let mut by_seed: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
            for t in &used {
                by_seed.entry(t.seed).or_default().push(t.accuracy());
            }
            let seed_accuracies: Vec<(u64, f64)> = by_seed
                .into_iter()
                .map(|(s, a)| (s, stats::mean(&a)))
                .collect();
            // A seed's reward: its proposed score averaged over the n levels.
            let seeds: BTreeSet<u64> = props
                .iter()
                .filter(|s| s.noise == noise)
                .map(|s| s.seed)
                .collect();
            let rew: Vec<f64> = seeds
                .iter()
                .map(|&seed| {
                    stats::mean(
                        &props
                            .iter()
                            .filter(|s| s.noise == noise && s.seed == seed)
                            .map(|s| s.focal)
                            .collect::<Vec<_>>(),
                    )
                })
                .collect();
            // An accuracy is at most 100 %.
            let accuracy = |xs: &[f64]| {
                (!xs.is_empty())
                    .then(|| stats::t_interval_within(xs, 0.95, f64::NEG_INFINITY, 100.0))
            };
            NoiseRow {
                noise,
                accuracy: accuracy(&acc),
                reward: (!rew.is_empty()).then(|| stats::ci95(&rew)),
                centre_accuracy: mean_where_all(&used, |t| t.centre_accuracy()),
                uniform_accuracy: mean_where_all(&used, |t| t.uniform_accuracy()),
                seed_accuracy: accuracy(&seed_accuracies.iter().map(|s| s.1).collect::<Vec<_>>()),
                seed_accuracies,
            }
        })
        .collect()
}

/// `noise.csv`: one row per [`NoiseRow`].
pub fn write_csv(path: &Path, noise_data: &[(String, Vec<NoiseRow>)]) -> Result<()> {
    let opt = |v: Option<f64>| v.map_or(String::new(), f);
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "noise",
            "accuracy_mean",
            "accuracy_ci95_low",
            "accuracy_ci95_high",
            "accuracy_runs",
            "proposed_return_mean",
            "proposed_return_ci95_low",
            "proposed_return_ci95_high",
            "return_runs",
            "chance_centre_accuracy",
            "chance_uniform_accuracy",
            "seeds",
            "seed_accuracy_mean",
            "seed_accuracy_ci95_low",
            "seed_accuracy_ci95_high",
            "seed_accuracies",
        ]),
        noise_data.iter().flat_map(|(e, rows)| {
            rows.iter().map(move |r| {
                let (a, w, s) = (r.accuracy, r.reward, r.seed_accuracy);
                vec![
                    e.clone(),
                    f(r.noise),
                    opt(a.map(|s| s.mean)),
                    opt(a.map(|s| s.low())),
                    opt(a.map(|s| s.high())),
                    a.map_or("0".into(), |s| s.n.to_string()),
                    opt(w.map(|s| s.mean)),
                    opt(w.map(|s| s.low())),
                    opt(w.map(|s| s.high())),
                    w.map_or("0".into(), |s| s.n.to_string()),
                    opt(r.centre_accuracy),
                    opt(r.uniform_accuracy),
                    r.seed_accuracies.len().to_string(),
                    opt(s.map(|s| s.mean)),
                    opt(s.map(|s| s.low())),
                    opt(s.map(|s| s.high())),
                    r.seed_accuracies
                        .iter()
                        .map(|(s, a)| format!("s{s}:{}", f(*a)))
                        .collect::<Vec<_>>()
                        .join(";"),
                ]
            })
        }),
    )
}

/// The noise section of experiment `e`: accuracy against noise and return against accuracy
/// (plots, where there are two levels or more), and the table.
pub fn section(page: &mut Page, e: &str, nz: &[NoiseRow]) {
    let with_acc: Vec<Pt> = nz
        .iter()
        .filter_map(|r| {
            let a = r.accuracy?;
            Some(Pt {
                x: r.noise,
                y: a.mean,
                lo: a.low(),
                hi: a.high(),
            })
        })
        .collect();
    if with_acc.len() > 1 {
        page.plot(svg::line_chart(
            &format!("{e}: inference accuracy vs noise"),
            "observation noise std",
            "accuracy % (1 - mean relative error)",
            &[Series {
                name: "accuracy".into(),
                points: with_acc,
            }],
        ));
    }
    let both: Vec<Pt> = nz
        .iter()
        .filter_map(|r| {
            let (a, w) = (r.accuracy?, r.reward?);
            Some(Pt {
                x: a.mean,
                y: w.mean,
                lo: w.low(),
                hi: w.high(),
            })
        })
        .collect();
    if both.len() > 1 {
        page.plot(svg::line_chart(
            &format!("{e}: proposed return vs inference accuracy"),
            "inference accuracy %",
            "return of the proposed agent",
            &[Series {
                name: "proposed".into(),
                points: both,
            }],
        ));
    }
    if nz.len() > 1 || nz.iter().any(|r| r.accuracy.is_some()) {
        table(page, nz);
    }
}

/// The noise table.
fn table(page: &mut Page, nz: &[NoiseRow]) {
    let intro = "Inference accuracy, 100 (1 - mean_k |c_hat_k - c_k| / |c_k|) at the \
                 largest T, with two chance baselines on the same true characters: \
                 always answering the centre of the searched box, and the expected \
                 accuracy of a guess drawn uniformly from the box (exact, not sampled; \
                 for a union of boxes, of a box drawn uniformly, each equally likely); \
                 the accuracy with the training seed as the unit (each seed's mean over \
                 its characters, then mean ± 95% over the seeds; `–` with one seed); \
                 and the proposed method's return (`noise.csv`):";
    let head = strings(&[
        "noise",
        "inference accuracy % (mean ± 95%)",
        "chance: box centre %",
        "chance: uniform guess %",
        "seed-level accuracy % (seeds)",
        "proposed return",
    ]);
    let opt = |v: Option<f64>| v.map_or("–".to_string(), svg::fmt_num);
    let rows = nz
        .iter()
        .map(|r| {
            vec![
                r.noise.to_string(),
                r.accuracy.map_or("–".into(), |s| s.mean_pm(svg::fmt_num)),
                opt(r.centre_accuracy),
                opt(r.uniform_accuracy),
                match r.seed_accuracy {
                    Some(s) if s.n > 1 => format!("{} ({})", s.mean_pm(svg::fmt_num), s.n),
                    _ => "–".into(),
                },
                r.reward.map_or("–".into(), |s| s.mean_pm(svg::fmt_num)),
            ]
        })
        .collect();
    page.text_table(intro, head, rows);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inference_accuracy_has_the_training_seed_as_its_unit() {
        // Seed 0: three characters at accuracy 100, 90, 80 (mean 90); seed 1: one at 50.
        let trace = |seed: u64, guess: f64| Trace {
            experiment: "e".into(),
            steps: 1000,
            noise: 0.0,
            seed,
            character: 0,
            truth: vec![1.0],
            last: vec![guess],
            l1: vec![],
            boxes: Vec::new(),
        };
        let d = Data {
            traces: vec![trace(0, 1.0), trace(0, 1.1), trace(0, 0.8), trace(1, 1.5)],
            ..Data::default()
        };
        let rows = noise_study(&d, "e");
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        let acc = r.accuracy.unwrap();
        assert_eq!(acc.n, 4, "pooled over the traces");
        assert!((acc.mean - 80.0).abs() < 1e-9, "{}", acc.mean);
        assert_eq!(r.seed_accuracies.len(), 2);
        assert_eq!(r.seed_accuracies[0].0, 0);
        assert!((r.seed_accuracies[0].1 - 90.0).abs() < 1e-9);
        assert_eq!(r.seed_accuracies[1], (1, 50.0));
        let s = r.seed_accuracy.unwrap();
        assert_eq!(s.n, 2, "two units, not four");
        assert!((s.mean - 70.0).abs() < 1e-9, "mean of the seed means");
        let want = stats::ci95(&[r.seed_accuracies[0].1, 50.0]);
        assert!((s.low() - want.low()).abs() < 1e-9);
        assert_eq!(
            r.centre_accuracy, None,
            "no box recorded: no chance baseline"
        );
    }
}
