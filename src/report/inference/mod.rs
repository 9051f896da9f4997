//! Character inference: each inference run's accuracy and the chance baselines of the space it
//! searched ([`Trace`]'s methods), the L1 curves against iterations (`infer_l1.csv`), and how
//! many runs reached the convergence criterion and when (`infer_reach.csv`).

use std::collections::BTreeSet;
use std::path::Path;

use anyhow::Result;

use super::curves::CurvePoint;
use super::doc::Page;
use super::load::{Data, Trace};
use super::svg::{self, Pt, Series};
use super::{f, strings};
use crate::io::write_csv_atomic;
use crate::stats;

impl Trace {
    /// Inference accuracy in percent: `100 (1 - mean_k |c_hat_k - c_k| / |c_k|)` (the error of a
    /// component whose true value is 0 counts absolutely).
    pub fn accuracy(&self) -> f64 {
        accuracy_of(&self.truth, &self.last)
    }

    /// The centres of the searched boxes (the guesses that know nothing).
    pub fn centres(&self) -> Vec<Vec<f64>> {
        self.boxes
            .iter()
            .map(|(lo, hi)| lo.iter().zip(hi).map(|(a, b)| (a + b) / 2.0).collect())
            .collect()
    }

    /// The mean of `f` over the searched boxes (each box with probability 1 / their number: a
    /// union's boxes are the authors' equally likely draws, e.g. v* in driving/ring-eftm);
    /// `None` without a recorded box.
    fn over_boxes(&self, f: impl Fn(&[f64], &[f64]) -> f64) -> Option<f64> {
        (!self.boxes.is_empty()).then(|| {
            self.boxes.iter().map(|(lo, hi)| f(lo, hi)).sum::<f64>() / self.boxes.len() as f64
        })
    }

    /// Chance baseline: the accuracy of always answering the box centre, with the definition
    /// of [`Trace::accuracy`], on this trace's true character; for a union of boxes, the
    /// centre of a box drawn uniformly, in expectation.
    pub fn centre_accuracy(&self) -> Option<f64> {
        let cs = self.centres();
        (!cs.is_empty())
            .then(|| cs.iter().map(|c| accuracy_of(&self.truth, c)).sum::<f64>() / cs.len() as f64)
    }

    /// Chance baseline: the expected accuracy of a guess drawn uniformly from the box, exactly:
    /// per component `E|U - c| = ((c - a)^2 + (b - c)^2) / (2 (b - a))` for `c` in `[a, b]`
    /// (`|(a + b) / 2 - c|` outside it), relative to `|c|` as [`Trace::accuracy`] does;
    /// accuracy is linear in the errors, so its expectation is that of the errors. For a union
    /// of boxes: a box drawn uniformly, then a uniform guess in it.
    pub fn uniform_accuracy(&self) -> Option<f64> {
        self.over_boxes(|lo, hi| {
            let errs: Vec<f64> = self
                .truth
                .iter()
                .zip(lo.iter().zip(hi))
                .map(|(c, (a, b))| {
                    let e = expected_abs_uniform(*a, *b, *c);
                    if *c == 0.0 {
                        e
                    } else {
                        e / c.abs()
                    }
                })
                .collect();
            100.0 * (1.0 - stats::mean(&errs))
        })
    }

    /// Chance baseline in L1: the L1 distance of the box centre to the true character (for a
    /// union, of a box drawn uniformly, in expectation).
    pub fn centre_l1(&self) -> Option<f64> {
        self.over_boxes(|lo, hi| {
            self.truth
                .iter()
                .zip(lo.iter().zip(hi))
                .map(|(t, (a, b))| (t - (a + b) / 2.0).abs())
                .sum()
        })
    }

    /// Chance baseline in L1: the expected L1 distance of a uniform guess in the box (exact; for
    /// a union, a box drawn uniformly).
    pub fn uniform_l1(&self) -> Option<f64> {
        self.over_boxes(|lo, hi| {
            self.truth
                .iter()
                .zip(lo.iter().zip(hi))
                .map(|(c, (a, b))| expected_abs_uniform(*a, *b, *c))
                .sum()
        })
    }
}

/// [`Trace::accuracy`] of the guess `guess` for the true character `truth`.
pub fn accuracy_of(truth: &[f64], guess: &[f64]) -> f64 {
    let errs: Vec<f64> = truth
        .iter()
        .zip(guess)
        .map(|(c, h)| {
            let d = (h - c).abs();
            if *c == 0.0 {
                d
            } else {
                d / c.abs()
            }
        })
        .collect();
    100.0 * (1.0 - stats::mean(&errs))
}

/// `E|U - c|` for `U` uniform on `[a, b]` (`|a - c|` when the interval is a point).
pub fn expected_abs_uniform(a: f64, b: f64, c: f64) -> f64 {
    if b <= a {
        return (a - c).abs();
    }
    if c <= a {
        (a + b) / 2.0 - c
    } else if c >= b {
        c - (a + b) / 2.0
    } else {
        ((c - a).powi(2) + (b - c).powi(2)) / (2.0 * (b - a))
    }
}

/// A curve point's mean and interval as text: `mean ± half` when the interval is symmetric,
/// `mean [lo, hi]` where a bound cut it.
fn pt_text(p: &Pt, n: usize) -> String {
    let (below, above) = (p.y - p.lo, p.hi - p.y);
    if below.is_finite()
        && above.is_finite()
        && (below - above).abs() > 1e-12 * above.abs().max(1.0)
    {
        format!(
            "{} [{}, {}]",
            svg::fmt_num(p.y),
            svg::fmt_num(p.lo),
            svg::fmt_num(p.hi)
        )
    } else {
        stats::mean_pm(p.y, above, n, svg::fmt_num)
    }
}

/// Inference curves of one experiment: `(T, noise, points)`.
pub type L1Curves = Vec<(u64, f64, Vec<CurvePoint>)>;

/// Inference: mean L1 against iterations, per trajectory length T (at the lowest noise level).
pub fn l1_curves(data: &Data, experiment: &str) -> L1Curves {
    let ts: Vec<&Trace> = data
        .traces
        .iter()
        .filter(|t| t.experiment == experiment)
        .collect();
    let keys: BTreeSet<(u64, u64)> = ts.iter().map(|t| (t.steps, t.noise.to_bits())).collect();
    let mut out = Vec::new();
    for (steps, nb) in keys {
        let noise = f64::from_bits(nb);
        let group: Vec<&&Trace> = ts
            .iter()
            .filter(|t| t.steps == steps && t.noise == noise)
            .collect();
        let len = group.iter().map(|t| t.l1.len()).min().unwrap_or(0);
        let stride = (len / 100).max(1);
        let mut pts = Vec::new();
        let mut i = 0;
        while i < len {
            let xs: Vec<f64> = group.iter().map(|t| t.l1[i].1).collect();
            let s = stats::t_interval_within(&xs, 0.95, 0.0, f64::INFINITY);
            pts.push((
                group[0].l1[i].0,
                Pt {
                    x: group[0].l1[i].0 as f64,
                    y: s.mean,
                    lo: s.low(),
                    hi: s.high(),
                },
                xs.len(),
            ));
            if i + 1 == len {
                break;
            }
            i = (i + stride).min(len - 1);
        }
        out.push((steps, noise, pts));
    }
    out
}

pub use crate::eft::infer::{CONVERGE_L1, REACH_L1};

/// Per (T, noise): how many inference runs reached L1 <= the experiment's criterion
/// ([`Data::converge_l1`], default [`CONVERGE_L1`]) and, beside it, ours ([`REACH_L1`]), with
/// the mean first iteration that did (the paper's iterations-against-T study), and the chance
/// baselines in L1 (the box centre's L1 and a uniform guess's expected L1, exact).
pub struct Reach {
    /// Trajectory length T of the group.
    pub steps: u64,
    /// Observation-noise level of the group.
    pub noise: f64,
    /// Inference runs in the group.
    pub runs: usize,
    /// The criterion of `reached` and `first`.
    pub threshold: f64,
    /// Runs whose L1 passed the criterion at some iteration (it may have risen again).
    pub reached: usize,
    /// The share of runs that passed, with its Wilson interval.
    pub reached_share: Option<stats::Proportion>,
    /// Runs whose final L1 meets the criterion.
    pub ended_below: usize,
    /// `ended_below` as a share of the runs, with its Wilson 95% interval.
    pub ended_share: Option<stats::Proportion>,
    /// The first iteration that passed, over the runs that did (at least 1).
    pub first: Option<stats::Summary>,
    /// Runs that passed L1 < [`REACH_L1`] (ours) at some iteration, and that ended below it.
    pub ours_reached: usize,
    /// Runs whose final L1 is below [`REACH_L1`].
    pub ours_ended_below: usize,
    /// The first iteration with L1 < [`REACH_L1`], over the runs that reached it.
    pub ours_first: Option<stats::Summary>,
    /// Mean over the group's true characters of the box centre's L1.
    pub centre_l1: Option<f64>,
    /// Mean over the group's true characters of a uniform guess's expected L1.
    pub uniform_l1: Option<f64>,
}

/// The convergence criterion of `experiment` ([`Data::converge_l1`], else [`CONVERGE_L1`]).
pub fn converge_l1(data: &Data, experiment: &str) -> f64 {
    data.converge_l1
        .get(experiment)
        .copied()
        .unwrap_or(CONVERGE_L1)
}

/// Mean of `f` over `traces` when every trace has it.
pub(super) fn mean_where_all<T>(traces: &[T], f: impl Fn(&T) -> Option<f64>) -> Option<f64> {
    let xs: Option<Vec<f64>> = traces.iter().map(f).collect();
    xs.filter(|v| !v.is_empty()).map(|v| stats::mean(&v))
}

/// Per (T, noise) of `experiment`: see [`Reach`].
pub fn reach(data: &Data, experiment: &str) -> Vec<Reach> {
    let threshold = converge_l1(data, experiment);
    let ts: Vec<&Trace> = data
        .traces
        .iter()
        .filter(|t| t.experiment == experiment)
        .collect();
    let keys: BTreeSet<(u64, u64)> = ts.iter().map(|t| (t.steps, t.noise.to_bits())).collect();
    keys.into_iter()
        .map(|(steps, nb)| {
            let noise = f64::from_bits(nb);
            let group: Vec<&&Trace> = ts
                .iter()
                .filter(|t| t.steps == steps && t.noise == noise)
                .collect();
            // The paper's criterion is L1 <= x; ours stays L1 < 0.05, as it always was.
            let firsts_at = |hit: &dyn Fn(f64) -> bool| -> Vec<f64> {
                group
                    .iter()
                    .filter_map(|t| t.l1.iter().find(|l| hit(l.1)).map(|l| l.0 as f64))
                    .collect()
            };
            let ended_at = |hit: &dyn Fn(f64) -> bool| -> usize {
                group
                    .iter()
                    .filter(|t| t.l1.last().is_some_and(|l| hit(l.1)))
                    .count()
            };
            let firsts = firsts_at(&|l| l <= threshold);
            let ours = firsts_at(&|l| l < REACH_L1);
            let ended_below = ended_at(&|l| l <= threshold);
            // An iteration count is at least 1.
            let first = |xs: &[f64]| {
                (!xs.is_empty()).then(|| stats::t_interval_within(xs, 0.95, 1.0, f64::INFINITY))
            };
            Reach {
                steps,
                noise,
                runs: group.len(),
                threshold,
                reached: firsts.len(),
                reached_share: stats::wilson(firsts.len(), group.len(), 0.95),
                ended_below,
                ended_share: stats::wilson(ended_below, group.len(), 0.95),
                first: first(&firsts),
                ours_reached: ours.len(),
                ours_ended_below: ended_at(&|l| l < REACH_L1),
                ours_first: first(&ours),
                centre_l1: mean_where_all(&group, |t| t.centre_l1()),
                uniform_l1: mean_where_all(&group, |t| t.uniform_l1()),
            }
        })
        .collect()
}

/// `infer_l1.csv`: per experiment, T and noise level, the mean L1 against iterations with its
/// 95% t interval (cut at 0) and the number of runs.
pub fn write_l1_csv(path: &Path, l1_data: &[(String, L1Curves)]) -> Result<()> {
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "steps",
            "noise",
            "iteration",
            "mean_l1",
            "ci95_low",
            "ci95_high",
            "runs",
        ]),
        l1_data.iter().flat_map(|(e, groups)| {
            groups.iter().flat_map(move |(t, x, pts)| {
                pts.iter().map(move |(it, p, n)| {
                    vec![
                        e.clone(),
                        t.to_string(),
                        f(*x),
                        it.to_string(),
                        f(p.y),
                        f(p.lo),
                        f(p.hi),
                        n.to_string(),
                    ]
                })
            })
        }),
    )
}

/// `infer_reach.csv`: one row per [`Reach`].
pub fn write_reach_csv(path: &Path, reach_data: &[(String, Vec<Reach>)]) -> Result<()> {
    let opt = |v: Option<f64>| v.map_or(String::new(), f);
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "steps",
            "noise",
            "threshold_l1",
            "runs",
            "reached",
            "first_iteration_mean",
            "first_iteration_ci95_low",
            "first_iteration_ci95_high",
            "ours_threshold_l1",
            "ours_reached",
            "ours_first_iteration_mean",
            "ours_first_iteration_ci95_low",
            "ours_first_iteration_ci95_high",
            "chance_centre_l1",
            "chance_uniform_l1",
            "reached_share_ci95_low",
            "reached_share_ci95_high",
            "ended_below",
            "ended_below_share_ci95_low",
            "ended_below_share_ci95_high",
            "ours_ended_below",
        ]),
        reach_data.iter().flat_map(|(e, rows)| {
            rows.iter().map(move |r| {
                vec![
                    e.clone(),
                    r.steps.to_string(),
                    f(r.noise),
                    f(r.threshold),
                    r.runs.to_string(),
                    r.reached.to_string(),
                    opt(r.first.map(|s| s.mean)),
                    opt(r.first.map(|s| s.low())),
                    opt(r.first.map(|s| s.high())),
                    f(REACH_L1),
                    r.ours_reached.to_string(),
                    opt(r.ours_first.map(|s| s.mean)),
                    opt(r.ours_first.map(|s| s.low())),
                    opt(r.ours_first.map(|s| s.high())),
                    opt(r.centre_l1),
                    opt(r.uniform_l1),
                    opt(r.reached_share.map(|p| p.low)),
                    opt(r.reached_share.map(|p| p.high)),
                    r.ended_below.to_string(),
                    opt(r.ended_share.map(|p| p.low)),
                    opt(r.ended_share.map(|p| p.high)),
                    r.ours_ended_below.to_string(),
                ]
            })
        }),
    )
}

/// The inference section of experiment `e`: one L1 plot per noise level (a line per T) and the
/// table of final L1, convergence and chance baselines per (T, noise).
pub fn section(page: &mut Page, e: &str, l1: &L1Curves, reach_rows: &[Reach], thr: f64) {
    if l1.is_empty() {
        return;
    }
    let mut noises: Vec<f64> = l1.iter().map(|g| g.1).collect();
    noises.sort_by(f64::total_cmp);
    noises.dedup();
    for noise in noises {
        let series: Vec<Series> = l1
            .iter()
            .filter(|g| g.1 == noise)
            .map(|(t, _, pts)| Series {
                name: format!("T = {t}"),
                points: pts.iter().map(|p| p.1).collect(),
            })
            .collect();
        page.plot(svg::line_chart(
            &format!("{e}: inference L1 (noise {noise})"),
            "iteration",
            "L1(c_hat, c)",
            &series,
        ));
    }
    let intro = format!(
        "Character inference: final L1 (`infer_l1.csv`, mean and 95% t interval, cut at \
         0); of the runs, those whose L1 passed the convergence criterion L1 <= {thr} \
         (the paper's is 5e-4, tex line 312) at some iteration (with the 95% Wilson \
         interval of the share) and those that ended below it (a run may pass and rise \
         again), with the first iteration that passed; the same for ours, L1 < \
         {REACH_L1}; chance baselines in L1 on the same true characters: the box \
         centre's L1 and a uniform guess's expected L1 (exact) (`infer_reach.csv`):"
    );
    let head = vec![
        "T".to_string(),
        "noise".into(),
        "final L1 (mean, 95%)".into(),
        "runs".into(),
        format!("passed L1 <= {thr} (share, 95%)"),
        format!("ended L1 <= {thr}"),
        "first iteration that passed (mean, 95%)".into(),
        format!("ours: passed L1 < {REACH_L1}"),
        "ours: ended below".into(),
        "ours: first iteration".into(),
        "L1 of the box centre".into(),
        "L1 of a uniform guess".into(),
    ];
    let rows = l1
        .iter()
        .filter_map(|(t, x, pts)| {
            let (_, p, n) = pts.last()?;
            let r = reach_rows.iter().find(|r| r.steps == *t && r.noise == *x);
            Some(reach_row(*t, *x, p, *n, r))
        })
        .collect();
    page.text_table(intro, head, rows);
}

/// One row of the inference table: T, noise, the final L1 point over `n` runs, and `r`.
fn reach_row(t: u64, x: f64, p: &Pt, n: usize, r: Option<&Reach>) -> Vec<String> {
    let ms = |s: Option<stats::Summary>| s.map_or("–".to_string(), |s| s.mean_pm(svg::fmt_num));
    let opt = |v: Option<f64>| v.map_or("–".to_string(), svg::fmt_num);
    let share = |k: usize, p: Option<stats::Proportion>| match p {
        Some(p) => format!("{k}/{n} ({}–{})", svg::fmt_num(p.low), svg::fmt_num(p.high)),
        None => format!("{k}/{n}"),
    };
    vec![
        t.to_string(),
        x.to_string(),
        pt_text(p, n),
        n.to_string(),
        share(r.map_or(0, |r| r.reached), r.and_then(|r| r.reached_share)),
        format!("{}/{n}", r.map_or(0, |r| r.ended_below)),
        ms(r.and_then(|r| r.first)),
        format!("{}/{n}", r.map_or(0, |r| r.ours_reached)),
        format!("{}/{n}", r.map_or(0, |r| r.ours_ended_below)),
        ms(r.and_then(|r| r.ours_first)),
        opt(r.and_then(|r| r.centre_l1)),
        opt(r.and_then(|r| r.uniform_l1)),
    ]
}

#[cfg(test)]
mod tests;
