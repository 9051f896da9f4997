//! Learning curves: per learner, the training return smoothed over episodes with its interval
//! over training seeds, against frames (`curves.csv`).

use std::path::Path;

use anyhow::Result;

use super::doc::{Block, Page};
use super::load::{Curve, Data};
use super::svg::{self, Pt, Series};
use super::{f, ordered, strings};
use crate::io::write_csv_atomic;
use crate::stats;

/// One point of a curve: `(episode or iteration, the point, how many runs it averages)`.
pub type CurvePoint = (u64, Pt, usize);
/// Learning curves of one experiment: `(learner, points)`.
pub type Curves = Vec<(String, Vec<CurvePoint>)>;

/// Per learner, per episode: the mean over seeds (and its 95% interval) of the training return,
/// smoothed over a window of episodes, against frames.
pub fn curves(data: &Data, experiment: &str) -> Curves {
    let learners = ordered(
        data.curves
            .iter()
            .filter(|c| c.experiment == experiment)
            .map(|c| c.learner.clone()),
    );
    learners
        .into_iter()
        .map(|l| {
            let cs: Vec<&Curve> = data
                .curves
                .iter()
                .filter(|c| c.experiment == experiment && c.learner == l)
                .collect();
            let len = cs.iter().map(|c| c.rows.len()).min().unwrap_or(0);
            let window = (len / 20).max(1);
            let stride = (len / 100).max(1);
            let mut pts = Vec::new();
            let mut e = window - 1;
            while e < len {
                let per_seed: Vec<f64> = cs
                    .iter()
                    .map(|c| {
                        stats::mean(
                            &c.rows[e + 1 - window..=e]
                                .iter()
                                .map(|r| r.2)
                                .collect::<Vec<_>>(),
                        )
                    })
                    .collect();
                let frames =
                    stats::mean(&cs.iter().map(|c| c.rows[e].1 as f64).collect::<Vec<_>>());
                let s = stats::ci95(&per_seed);
                pts.push((
                    cs[0].rows[e].0,
                    Pt {
                        x: frames,
                        y: s.mean,
                        lo: s.low(),
                        hi: s.high(),
                    },
                    per_seed.len(),
                ));
                if e + 1 == len {
                    break;
                }
                e = (e + stride).min(len - 1);
            }
            (l, pts)
        })
        .collect()
}

/// Per learner, per evaluation during training (`train.eval_every`): the mean over seeds (and
/// its 95% interval) of the evaluation return, against frames (the seeds' mean). The k-th
/// point averages every seed's k-th evaluation, up to the fewest any seed has.
pub fn eval_curves(data: &Data, experiment: &str) -> Curves {
    let with_eval = |c: &&Curve| c.experiment == experiment && !c.eval.is_empty();
    let learners = ordered(
        data.curves
            .iter()
            .filter(with_eval)
            .map(|c| c.learner.clone()),
    );
    learners
        .into_iter()
        .map(|l| {
            let cs: Vec<&Curve> = data
                .curves
                .iter()
                .filter(with_eval)
                .filter(|c| c.learner == l)
                .collect();
            let len = cs.iter().map(|c| c.eval.len()).min().unwrap_or(0);
            let pts = (0..len)
                .map(|k| {
                    let ys: Vec<f64> = cs.iter().map(|c| c.eval[k].2).collect();
                    let frames =
                        stats::mean(&cs.iter().map(|c| c.eval[k].1 as f64).collect::<Vec<_>>());
                    let s = stats::ci95(&ys);
                    let pt = Pt {
                        x: frames,
                        y: s.mean,
                        lo: s.low(),
                        hi: s.high(),
                    };
                    (cs[0].eval[k].0, pt, ys.len())
                })
                .collect();
            (l, pts)
        })
        .collect()
}

/// `curves.csv` (training returns) or `eval_curves.csv` (evaluations during training): one row
/// per curve point.
pub fn write_csv(path: &Path, curve_data: &[(String, Curves)]) -> Result<()> {
    write_csv_atomic(
        path,
        &strings(&[
            "experiment",
            "learner",
            "episode",
            "frames",
            "mean_return",
            "ci95_low",
            "ci95_high",
            "runs",
        ]),
        curve_data.iter().flat_map(|(e, ls)| {
            ls.iter().flat_map(move |(l, pts)| {
                pts.iter().map(move |(ep, p, n)| {
                    vec![
                        e.clone(),
                        l.clone(),
                        ep.to_string(),
                        f(p.x),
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

/// Each learner's points as a series named with the frames it really ran (`mappo (300000
/// frames)`; the name's first word keeps the learner's colour).
fn budget_series(cv: &Curves) -> Vec<Series> {
    cv.iter()
        .map(|(l, pts)| Series {
            name: match pts.last() {
                Some((_, p, _)) => format!("{l} ({} frames)", svg::fmt_num(p.x)),
                None => l.clone(),
            },
            points: pts.iter().map(|p| p.1).collect(),
        })
        .collect()
}

/// The learning-curve section of experiment `e`: the plot of training returns on a common
/// x-axis of frames, each learner's final training return, and, where the suite evaluated
/// during training (`train.eval_every`), the plot and list of the evaluation returns.
pub fn section(page: &mut Page, e: &str, cv: &Curves, ev: &Curves) {
    if cv.is_empty() {
        return;
    }
    let series = budget_series(cv);
    page.plot(svg::line_chart(
        &format!("{e}: training return (95% CI over seeds)"),
        "frames",
        "mean return per agent (training)",
        &series,
    ));
    page.para(
        "Learning curves: `curves.csv` (training return, mean over agents, smoothed over \
         episodes, against frames).",
    );
    let items = cv
        .iter()
        .filter_map(|(l, pts)| {
            let (ep, p, n) = pts.last()?;
            Some(format!(
                "`{l}`: final training return {} (episode {ep}, {} frames, {n} training runs)",
                svg::fmt_num(p.y),
                p.x
            ))
        })
        .collect();
    page.blocks.push(Block::List(items));
    if ev.is_empty() {
        return;
    }
    page.plot(svg::line_chart(
        &format!("{e}: evaluation return during training (95% CI over seeds)"),
        "frames",
        "mean return per agent (deterministic policy)",
        &budget_series(ev),
    ));
    page.para(
        "Evaluation during training (`train.eval_every`): `eval_curves.csv` (the deterministic \
         policy's return, mean over agents and over the evaluation episodes, the same episodes \
         at every point; mean and 95% interval over training seeds, against frames).",
    );
    let items = ev
        .iter()
        .filter_map(|(l, pts)| {
            let (ep, p, n) = pts.last()?;
            Some(format!(
                "`{l}`: final evaluation return {} [{}, {}] (after episode {ep}, {} frames, \
                 {n} training runs)",
                svg::fmt_num(p.y),
                svg::fmt_num(p.lo),
                svg::fmt_num(p.hi),
                p.x
            ))
        })
        .collect();
    page.blocks.push(Block::List(items));
}
