//! `eftb report`: statistics over a suite folder's finished runs, written as CSVs (every number
//! in the report comes from one of them), `report.md`, a self-contained `report.html` with
//! inline SVG plots, and optionally marl-eval's JSON layout.
//!
//! The unit of every statistic is a training seed (a run): an evaluation run's score is the mean
//! return of the thinking agent (agent 0, or all agents with `thinkers = "all"`) over its
//! evaluation societies.

pub mod marl_eval;
pub mod svg;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::io::{write_atomic, write_csv_atomic};
use crate::stats;
use crate::suite::plan::{Job, Run};
use crate::suite::runner::{check_records, load_plan, runs_dir, state_on_disk, State};
use svg::{esc, Pt, Series};

/// Bootstrap resamples of the aggregate intervals.
pub const REPS: usize = 5000;
/// Seed of every bootstrap in the report.
pub const SEED: u64 = 0x5EED;

/// One evaluation run's score.
#[derive(Clone, Debug)]
pub struct Score {
    pub experiment: String,
    pub env: String,
    pub method: String,
    pub n: u64,
    pub noise: f64,
    pub seed: u64,
    /// Mean return of the thinking agent(s) over the evaluation seeds.
    pub focal: f64,
    /// Mean return of all agents.
    pub all: f64,
    /// The thinking agent's return per evaluation seed.
    pub per_seed: Vec<f64>,
    pub run: String,
    /// Frames the evaluated policy was trained for.
    pub frames: u64,
}

/// One training run's curve.
#[derive(Clone, Debug)]
pub struct Curve {
    pub experiment: String,
    pub learner: String,
    pub seed: u64,
    /// `(episode, frames, mean_return)`.
    pub rows: Vec<(u64, u64, f64)>,
}

/// One inference run's trace.
#[derive(Clone, Debug)]
pub struct Trace {
    pub experiment: String,
    pub steps: u64,
    pub noise: f64,
    pub seed: u64,
    pub character: usize,
    /// The true character.
    pub truth: Vec<f64>,
    /// The inferred character after the last iteration.
    pub last: Vec<f64>,
    /// `(iteration, l1)`.
    pub l1: Vec<(u64, f64)>,
    /// The boxes of the space inference searched, `(low, high)` each (`infer.space`, else the
    /// training run's space): one for a box, several for a union of boxes; empty for a finite
    /// set or when not recorded (no chance baseline then).
    pub boxes: Vec<(Vec<f64>, Vec<f64>)>,
}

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

/// The box of a character-space JSON text (`{"kind": "box", "low": [..], "high": [..]}`), in
/// f64 as written; `None` for any other space.
pub fn box_of(space_json: &str) -> Option<(Vec<f64>, Vec<f64>)> {
    let v: serde_json::Value = serde_json::from_str(space_json).ok()?;
    if v.get("kind")?.as_str()? != "box" {
        return None;
    }
    bounds_of(&v)
}

/// The boxes of a character-space JSON text: one for a box, each of a union's (`{"kind":
/// "union", "boxes": [{"low": .., "high": ..}, ..]}`); empty for any other space.
pub fn boxes_of(space_json: &str) -> Vec<(Vec<f64>, Vec<f64>)> {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(space_json) else {
        return Vec::new();
    };
    match v.get("kind").and_then(|k| k.as_str()) {
        Some("box") => bounds_of(&v).into_iter().collect(),
        Some("union") => v
            .get("boxes")
            .and_then(|b| b.as_array())
            .and_then(|bs| bs.iter().map(bounds_of).collect::<Option<Vec<_>>>())
            .unwrap_or_default(),
        _ => Vec::new(),
    }
}

fn bounds_of(v: &serde_json::Value) -> Option<(Vec<f64>, Vec<f64>)> {
    let nums = |k: &str| -> Option<Vec<f64>> {
        v.get(k)?.as_array()?.iter().map(|x| x.as_f64()).collect()
    };
    let (lo, hi) = (nums("low")?, nums("high")?);
    (lo.len() == hi.len()).then_some((lo, hi))
}

/// One `eftb diversity` run's headline figures (`[experiment.diversity]`).
#[derive(Clone, Debug)]
pub struct DiversityRow {
    pub experiment: String,
    pub seed: u64,
    pub run: String,
    /// `(quantity, eta^2)` in `eta2.csv`'s order (`NaN` where the quantity is constant).
    pub eta2: Vec<(String, f64)>,
    /// The swap-regret rows whose own character is best by more than the interval, of those
    /// with a verdict.
    pub own_best: (usize, usize),
    /// Mean headroom over the mean ceiling, over the characters (`None` without a ceiling).
    pub headroom_share: Option<f64>,
    /// `(n, oracle − fce mean)`.
    pub oracle_fce: Vec<(u64, f64)>,
}

/// Everything read from a suite folder.
#[derive(Clone, Debug, Default)]
pub struct Data {
    pub suite: String,
    pub runs: Vec<Run>,
    pub done: usize,
    /// Finished runs whose record predates the recording of inputs
    /// ([`crate::suite::runner::Records::legacy`]); counted in `done`.
    pub legacy: usize,
    /// Runs with a record of another configuration or other inputs than the plan's, left out.
    pub outdated: usize,
    pub scores: Vec<Score>,
    pub curves: Vec<Curve>,
    pub traces: Vec<Trace>,
    pub diversity: Vec<DiversityRow>,
    /// Experiment -> reference method.
    pub reference: BTreeMap<String, String>,
    /// Experiment -> the L1 at or below which an inference counts as converged
    /// (`infer.converge_l1`; default [`CONVERGE_L1`], the paper's).
    pub converge_l1: BTreeMap<String, f64>,
    /// The suite folders read.
    pub dirs: Vec<PathBuf>,
}

fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let header: Vec<String> = r.headers()?.iter().map(str::to_string).collect();
    let mut rows = Vec::new();
    for rec in r.records() {
        rows.push(rec?.iter().map(str::to_string).collect());
    }
    Ok((header, rows))
}

fn col(header: &[String], name: &str, path: &Path) -> Result<usize> {
    header
        .iter()
        .position(|h| h == name)
        .with_context(|| format!("{}: no column `{name}`", path.display()))
}

fn num(s: &str, path: &Path) -> Result<f64> {
    s.parse::<f64>()
        .with_context(|| format!("{}: `{s}` is not a number", path.display()))
}

/// Read the finished runs of `dir`. Refused: a folder where a run's record names an input
/// (the checkpoint it evaluated) that the input's own record no longer has. Runs outdated by a
/// changed configuration are left out and counted; runs recorded before inputs were recorded
/// are read and counted as such.
pub fn load(dir: &Path) -> Result<Data> {
    let plan = load_plan(dir)?
        .with_context(|| format!("{}: no plan.json (not a suite folder)", dir.display()))?;
    let records = check_records(dir, &plan.runs);
    if !records.disagree.is_empty() {
        let shown: Vec<&str> = records
            .disagree
            .iter()
            .take(5)
            .map(String::as_str)
            .collect();
        anyhow::bail!(
            "{}: {} run(s) were made from another version of their inputs than the folder \
             holds: {}{}; run `eftb suite run` on the folder to redo them",
            dir.display(),
            records.disagree.len(),
            shown.join(", "),
            if records.disagree.len() > shown.len() {
                ", ..."
            } else {
                ""
            }
        );
    }
    let fps = crate::suite::plan::fingerprints(&plan.runs);
    let legacy: BTreeSet<&str> = records.legacy.iter().map(String::as_str).collect();
    let suite_text = std::fs::read_to_string(dir.join("suite.toml")).ok();
    let mut data = Data {
        suite: plan.suite.clone(),
        runs: plan.runs.clone(),
        legacy: records.legacy.len(),
        outdated: records.outdated.len(),
        dirs: vec![dir.to_path_buf()],
        ..Data::default()
    };
    if let Some(t) = suite_text {
        if let Ok(s) = crate::suite::Suite::parse(&dir.join("suite.toml"), &t) {
            for e in &s.file.experiments {
                let e = e.get_ref();
                let methods = crate::suite::file::method_names(e);
                let r = e
                    .reference
                    .as_ref()
                    .map(|r| r.get_ref().clone())
                    .or_else(|| methods.iter().find(|m| *m == "without").cloned())
                    .or_else(|| methods.first().cloned());
                if let Some(r) = r {
                    data.reference.insert(e.name.get_ref().clone(), r);
                }
                if let Some(c) = e.infer.as_ref().and_then(|i| i.converge_l1.as_ref()) {
                    data.converge_l1
                        .insert(e.name.get_ref().clone(), *c.get_ref());
                }
            }
        }
    }
    let by_id: BTreeMap<&str, &Run> = plan.runs.iter().map(|r| (r.id.as_str(), r)).collect();
    let train_frames = |id: &Option<String>| -> u64 {
        id.as_deref()
            .and_then(|i| by_id.get(i))
            .map_or(0, |r| r.cost)
    };
    for run in &plan.runs {
        if state_on_disk(dir, run, &fps).0 != State::Done && !legacy.contains(run.id.as_str()) {
            continue;
        }
        data.done += 1;
        let rd = runs_dir(dir).join(&run.id);
        match &run.job {
            Job::Train { algo, .. } => {
                let p = rd.join("train.csv");
                let (h, rows) = read_csv(&p)?;
                let (ce, cf, cr) = (
                    col(&h, "episode", &p)?,
                    col(&h, "env_steps", &p)?,
                    col(&h, "mean_return", &p)?,
                );
                let mut out = Vec::new();
                for r in rows {
                    out.push((
                        num(&r[ce], &p)? as u64,
                        num(&r[cf], &p)? as u64,
                        num(&r[cr], &p)?,
                    ));
                }
                data.curves.push(Curve {
                    experiment: run.experiment.clone(),
                    learner: algo.clone(),
                    seed: run.seed,
                    rows: out,
                });
            }
            Job::Eval {
                method,
                groups,
                noise,
                thinkers,
                policy,
                baseline,
                ..
            } => {
                let p = rd.join("eval.csv");
                let (h, rows) = read_csv(&p)?;
                let (cs, ca, cr) = (
                    col(&h, "seed", &p)?,
                    col(&h, "agent", &p)?,
                    col(&h, "return", &p)?,
                );
                let mut focal: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
                let mut all = Vec::new();
                for r in &rows {
                    let s = num(&r[cs], &p)? as u64;
                    let a = num(&r[ca], &p)? as u64;
                    let v = num(&r[cr], &p)?;
                    all.push(v);
                    if thinkers == "all" || a == 0 {
                        focal.entry(s).or_default().push(v);
                    }
                }
                let per_seed: Vec<f64> = focal.values().map(|v| stats::mean(v)).collect();
                let frames = if baseline.is_some() {
                    train_frames(baseline)
                } else {
                    train_frames(policy)
                };
                data.scores.push(Score {
                    experiment: run.experiment.clone(),
                    env: run.env.clone(),
                    method: method.clone(),
                    n: *groups,
                    noise: *noise,
                    seed: run.seed,
                    focal: stats::mean(&per_seed),
                    all: stats::mean(&all),
                    per_seed,
                    run: run.id.clone(),
                    frames,
                });
            }
            Job::Infer {
                steps,
                noise,
                character,
                character_index,
                policy,
                space,
                ..
            } => {
                let searched = match space {
                    Some(s) => boxes_of(s),
                    None => by_id
                        .get(policy.as_str())
                        .map(|r| match &r.job {
                            Job::Train { space: Some(s), .. } => boxes_of(s),
                            _ => Vec::new(),
                        })
                        .unwrap_or_default(),
                };
                let p = rd.join("infer.csv");
                let (h, rows) = read_csv(&p)?;
                let (ci, cl) = (col(&h, "iteration", &p)?, col(&h, "l1", &p)?);
                let cc: Vec<usize> = (1..=character.len())
                    .map(|k| col(&h, &format!("c_{k}"), &p))
                    .collect::<Result<_>>()?;
                let mut l1 = Vec::new();
                let mut last = Vec::new();
                for r in &rows {
                    l1.push((num(&r[ci], &p)? as u64, num(&r[cl], &p)?));
                    last = cc.iter().map(|&c| num(&r[c], &p)).collect::<Result<_>>()?;
                }
                data.traces.push(Trace {
                    experiment: run.experiment.clone(),
                    steps: *steps,
                    noise: *noise,
                    seed: run.seed,
                    character: *character_index,
                    truth: character.clone(),
                    last,
                    l1,
                    boxes: searched,
                });
            }
            Job::Diversity { .. } => data.diversity.push(load_diversity(&rd, run)?),
        }
    }
    Ok(data)
}

/// The methods of experiment `e` whose scores equal another method's bit for bit in every run
/// (the same n and training seed, `proposed` at noise 0; each evaluation society's return),
/// grouped, in the table's order. Groups of two or more only.
pub fn identical_methods(scores: &[Score], e: &str) -> Vec<Vec<String>> {
    type Runs = BTreeMap<(u64, u64), Vec<u64>>;
    let mut by_method: Vec<(String, Runs)> = Vec::new();
    for s in scores
        .iter()
        .filter(|s| s.experiment == e && (s.method != "proposed" || s.noise == 0.0))
    {
        let bits = s.per_seed.iter().map(|v| v.to_bits()).collect();
        match by_method.iter_mut().find(|(m, _)| *m == s.method) {
            Some((_, runs)) => {
                runs.insert((s.n, s.seed), bits);
            }
            None => by_method.push((s.method.clone(), BTreeMap::from([((s.n, s.seed), bits)]))),
        }
    }
    let mut groups: Vec<(Runs, Vec<String>)> = Vec::new();
    for (m, runs) in by_method {
        match groups.iter_mut().find(|(r, _)| *r == runs) {
            Some((_, g)) => g.push(m),
            None => groups.push((runs, vec![m])),
        }
    }
    groups
        .into_iter()
        .filter(|(_, g)| g.len() > 1)
        .map(|(_, g)| g)
        .collect()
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

/// What the header says of runs left out as outdated and of runs whose inputs could not be
/// checked, if any.
fn records_note(data: &Data) -> Option<String> {
    let mut parts = Vec::new();
    if data.outdated > 0 {
        parts.push(format!(
            "{} run(s) are left out as outdated: their configuration or an input (a training run \
             they evaluate) changed since they ran; `eftb suite run` redoes them.",
            data.outdated
        ));
    }
    if data.legacy > 0 {
        parts.push(format!(
            "{} finished run(s) were recorded before eftb kept their inputs' fingerprints: their \
             own configuration is the plan's, but that they were made from the training runs \
             in this folder cannot be checked; `eftb suite run` redoes them with the record.",
            data.legacy
        ));
    }
    (!parts.is_empty()).then(|| parts.join(" "))
}

/// Read the finished runs of several suite folders as one (e.g. one folder per training seed):
/// their runs, scores, curves and traces side by side. Refused: a run id in two folders (join
/// shards of one suite with `eftb suite merge` instead), or one experiment with two reference
/// methods.
pub fn load_many(dirs: &[&Path]) -> Result<Data> {
    let mut out: Option<Data> = None;
    for d in dirs {
        let data = load(d)?;
        let Some(acc) = out.as_mut() else {
            out = Some(data);
            continue;
        };
        let ids: BTreeSet<&str> = acc.runs.iter().map(|r| r.id.as_str()).collect();
        if let Some(r) = data.runs.iter().find(|r| ids.contains(r.id.as_str())) {
            anyhow::bail!(
                "run {} is in {} and in an earlier folder: give folders of different training \
                 seeds (shards of one suite: `eftb suite merge`)",
                r.id,
                d.display()
            );
        }
        for (e, r) in &data.reference {
            if let Some(q) = acc.reference.get(e) {
                if q != r {
                    anyhow::bail!(
                        "experiment {e}: reference `{q}` in one folder, `{r}` in {}",
                        d.display()
                    );
                }
            }
        }
        acc.suite = format!("{} + {}", acc.suite, data.suite);
        acc.runs.extend(data.runs);
        acc.done += data.done;
        acc.legacy += data.legacy;
        acc.outdated += data.outdated;
        acc.scores.extend(data.scores);
        acc.curves.extend(data.curves);
        acc.traces.extend(data.traces);
        acc.diversity.extend(data.diversity);
        acc.reference.extend(data.reference);
        for (e, c) in data.converge_l1 {
            acc.converge_l1.entry(e).or_insert(c);
        }
        acc.dirs.extend(data.dirs);
    }
    out.context("report: give at least one suite folder")
}

/// A number cell that may be empty (`NaN`).
fn num_or_nan(s: &str, path: &Path) -> Result<f64> {
    if s.is_empty() {
        Ok(f64::NAN)
    } else {
        num(s, path)
    }
}

/// The headline figures of a finished `eftb diversity` run in `rd`.
fn load_diversity(rd: &Path, run: &Run) -> Result<DiversityRow> {
    let p = rd.join("eta2.csv");
    let (h, rows) = read_csv(&p)?;
    let (cq, ce) = (col(&h, "quantity", &p)?, col(&h, "eta2", &p)?);
    let eta2 = rows
        .iter()
        .map(|r| Ok((r[cq].clone(), num_or_nan(&r[ce], &p)?)))
        .collect::<Result<_>>()?;
    let p = rd.join("swap_regret.csv");
    let (h, rows) = read_csv(&p)?;
    let co = col(&h, "own_best", &p)?;
    let verdicts: Vec<&str> = rows
        .iter()
        .map(|r| r[co].as_str())
        .filter(|v| !v.is_empty())
        .collect();
    let own_best = (
        verdicts.iter().filter(|v| **v == "true").count(),
        verdicts.len(),
    );
    let p = rd.join("headroom.csv");
    let (h, rows) = read_csv(&p)?;
    let (chm, ccm) = (col(&h, "headroom_mean", &p)?, col(&h, "ceiling_mean", &p)?);
    let mut sums = Some((0.0, 0.0));
    for r in &rows {
        let (hm, cm) = (num_or_nan(&r[chm], &p)?, num_or_nan(&r[ccm], &p)?);
        sums = sums
            .filter(|_| hm.is_finite() && cm.is_finite())
            .map(|(a, b)| (a + hm, b + cm));
    }
    let headroom_share = sums.filter(|_| !rows.is_empty()).map(|(a, b)| a / b);
    let p = rd.join("oracle_fce.csv");
    let oracle_fce = if p.is_file() {
        let (h, rows) = read_csv(&p)?;
        let (cn, cd) = (col(&h, "n", &p)?, col(&h, "diff_mean", &p)?);
        rows.iter()
            .map(|r| Ok((num(&r[cn], &p)? as u64, num_or_nan(&r[cd], &p)?)))
            .collect::<Result<_>>()?
    } else {
        Vec::new()
    };
    Ok(DiversityRow {
        experiment: run.experiment.clone(),
        seed: run.seed,
        run: run.id.clone(),
        eta2,
        own_best,
        headroom_share,
        oracle_fce,
    })
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn f(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// A method as the tables name it: `proposed` at the suite's lowest noise level is `proposed`;
/// other noise levels appear in the noise study only.
fn main_scores(data: &Data, experiment: &str) -> Vec<Score> {
    let min_noise = data
        .scores
        .iter()
        .filter(|s| s.experiment == experiment && s.method == "proposed")
        .map(|s| s.noise)
        .fold(f64::INFINITY, f64::min);
    data.scores
        .iter()
        .filter(|s| s.experiment == experiment && (s.method != "proposed" || s.noise == min_noise))
        .cloned()
        .collect()
}

/// One cell of a method x n table.
#[derive(Clone, Debug)]
pub struct Cell {
    pub experiment: String,
    pub method: String,
    pub n: u64,
    pub summary: stats::Summary,
    pub welch: Option<stats::Welch>,
    pub p_holm: Option<f64>,
    pub best: bool,
}

impl Cell {
    pub fn significant(&self) -> bool {
        self.p_holm.is_some_and(|p| p < 0.05)
    }
}

/// The method x n table of an experiment with Welch tests against the reference and Holm's
/// correction across the table's tests.
pub fn table(data: &Data, experiment: &str) -> Vec<Cell> {
    let scores = main_scores(data, experiment);
    let reference = data.reference.get(experiment).cloned().unwrap_or_default();
    let methods = ordered(scores.iter().map(|s| s.method.clone()));
    let ns: BTreeSet<u64> = scores.iter().map(|s| s.n).collect();
    let get = |m: &str, n: u64| -> Vec<f64> {
        scores
            .iter()
            .filter(|s| s.method == m && s.n == n)
            .map(|s| s.focal)
            .collect()
    };
    let mut cells = Vec::new();
    for m in &methods {
        for &n in &ns {
            let xs = get(m, n);
            if xs.is_empty() {
                continue;
            }
            let welch = (*m != reference)
                .then(|| stats::welch_t_test(&xs, &get(&reference, n)))
                .flatten();
            cells.push(Cell {
                experiment: experiment.to_string(),
                method: m.clone(),
                n,
                summary: stats::ci95(&xs),
                welch,
                p_holm: None,
                best: false,
            });
        }
    }
    let p: Vec<Option<f64>> = cells.iter().map(|c| c.welch.map(|w| w.p)).collect();
    for (c, adj) in cells.iter_mut().zip(stats::holm_where_tested(&p)) {
        c.p_holm = adj;
    }
    for &n in &ns {
        let best = cells
            .iter()
            .filter(|c| c.n == n)
            .map(|c| c.summary.mean)
            .fold(f64::NEG_INFINITY, f64::max);
        for c in cells.iter_mut().filter(|c| c.n == n) {
            c.best = c.summary.mean == best;
        }
    }
    cells
}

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
    pub experiment: String,
    pub method: String,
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
    pub fn significant(&self) -> bool {
        self.p_holm.is_some_and(|p| p < 0.05)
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
    if !crate::suite::job::runs_eft_society(&reference) {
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
        .filter(|m| **m != reference && crate::suite::job::runs_eft_society(m))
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

/// Keep first-seen order, drop repeats.
fn ordered(it: impl Iterator<Item = String>) -> Vec<String> {
    let mut seen = BTreeSet::new();
    it.filter(|m| seen.insert(m.clone())).collect()
}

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
    pub experiment: String,
    pub method: String,
    pub iqm: stats::Estimate,
    pub mean: stats::Estimate,
    pub runs: usize,
    pub tasks: usize,
    /// P(method > reference) with its interval; `None` for the reference itself.
    pub improvement: Option<stats::Estimate>,
}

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

/// One point of a curve: `(episode or iteration, the point, how many runs it averages)`.
pub type CurvePoint = (u64, Pt, usize);
/// Learning curves of one experiment: `(learner, points)`.
pub type Curves = Vec<(String, Vec<CurvePoint>)>;
/// Inference curves of one experiment: `(T, noise, points)`.
pub type L1Curves = Vec<(u64, f64, Vec<CurvePoint>)>;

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

/// The paper's convergence criterion (tex line 312): L1 <= 5e-4. The default of
/// `infer.converge_l1` and `eftb report --converge-l1`.
pub const CONVERGE_L1: f64 = 5e-4;

/// Our own, looser criterion (L1 < 0.05), reported beside the paper's and labelled as ours
/// (`ours_*` columns of `infer_reach.csv`). It was the only criterion before.
pub const REACH_L1: f64 = 0.05;

/// Per (T, noise): how many inference runs reached L1 <= the experiment's criterion
/// ([`Data::converge_l1`], default [`CONVERGE_L1`]) and, beside it, ours ([`REACH_L1`]), with
/// the mean first iteration that did (the paper's iterations-against-T study), and the chance
/// baselines in L1 (the box centre's L1 and a uniform guess's expected L1, exact).
pub struct Reach {
    pub steps: u64,
    pub noise: f64,
    pub runs: usize,
    /// The criterion of `reached` and `first`.
    pub threshold: f64,
    /// Runs whose L1 passed the criterion at some iteration (it may have risen again).
    pub reached: usize,
    /// The share of runs that passed, with its Wilson interval.
    pub reached_share: Option<stats::Proportion>,
    /// Runs whose final L1 meets the criterion.
    pub ended_below: usize,
    pub ended_share: Option<stats::Proportion>,
    /// The first iteration that passed, over the runs that did (at least 1).
    pub first: Option<stats::Summary>,
    /// Runs that passed L1 < [`REACH_L1`] (ours) at some iteration, and that ended below it.
    pub ours_reached: usize,
    pub ours_ended_below: usize,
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
fn mean_where_all<T>(traces: &[T], f: impl Fn(&T) -> Option<f64>) -> Option<f64> {
    let xs: Option<Vec<f64>> = traces.iter().map(f).collect();
    xs.filter(|v| !v.is_empty()).map(|v| stats::mean(&v))
}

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

/// Inference accuracy ([`Trace::accuracy`], at the largest T) and the proposed method's return
/// against the noise level.
pub struct NoiseRow {
    pub noise: f64,
    pub accuracy: Option<stats::Summary>,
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

fn experiments(data: &Data) -> Vec<String> {
    ordered(data.runs.iter().map(|r| r.experiment.clone()))
}

/// The paired-differences table of one experiment (`paired.csv`), in Markdown and HTML.
fn paired_section(
    md: &mut String,
    html: &mut String,
    reference: &str,
    ns: &[u64],
    cells: &[PairedCell],
) {
    if cells.is_empty() {
        return;
    }
    let pairs = cells.iter().map(|c| c.pairs).max().unwrap_or(0);
    let units = cells.iter().map(|c| c.summary.n).max().unwrap_or(0);
    let by_seed = cells.iter().any(|c| c.unit == Unit::TrainingSeed);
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
    let intro = format!(
        "Paired differences to `{reference}` (the same societies: training seed x evaluation \
         society, up to {pairs} pairs; {unit_text}). Cells: mean ± 95% t half-width over the \
         units; in brackets the median difference and the two-sided Wilcoxon signed-rank p \
         (scipy's defaults: exact distribution without ties or zeros, else sign flips for \
         n <= 13, else normal); † a paired t-test significant at 5% after Holm's correction \
         (`paired.csv`, which also has the seed-level means and Holm on the Wilcoxon p):"
    );
    let _ = writeln!(md, "{intro}\n");
    let _ = write!(md, "| method − {reference} |");
    let _ = write!(
        html,
        "<p>{}</p><table><tr><th>method − {}</th>",
        esc(&intro),
        esc(reference)
    );
    for n in ns {
        let _ = write!(md, " n = {n} |");
        let _ = write!(html, "<th>n = {n}</th>");
    }
    let _ = writeln!(md, "\n|---|{}", "---|".repeat(ns.len()));
    html.push_str("</tr>");
    let signed = |v: f64| {
        let sign = if v > 0.0 { "+" } else { "" };
        format!("{sign}{}", svg::fmt_num(v))
    };
    for m in ordered(cells.iter().map(|c| c.method.clone())) {
        let _ = write!(md, "| {m} |");
        let _ = write!(html, "<tr><td>{}</td>", esc(&m));
        for n in ns {
            let text =
                cells
                    .iter()
                    .find(|c| c.method == m && c.n == *n)
                    .map_or("–".to_string(), |c| {
                        let mark = if c.significant() { " †" } else { "" };
                        let sign = if c.summary.mean > 0.0 { "+" } else { "" };
                        let w = c.wilcoxon.map_or("–".to_string(), |w| svg::fmt_num(w.p));
                        format!(
                            "{sign}{}{mark} (median {}, W p {w})",
                            c.summary.mean_pm(svg::fmt_num),
                            signed(c.median)
                        )
                    });
            let _ = write!(md, " {text} |");
            let _ = write!(html, "<td>{}</td>", esc(&text));
        }
        md.push('\n');
        html.push_str("</tr>");
    }
    md.push('\n');
    html.push_str("</table>");
    if by_seed {
        let seeds: Vec<u64> = cells
            .iter()
            .flat_map(|c| c.seed_means.iter().map(|s| s.0))
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let _ = writeln!(
            md,
            "Seed-level mean differences (each training seed's mean over its societies):\n"
        );
        let _ = write!(
            html,
            "<p>Seed-level mean differences (each training seed's mean over its societies)</p>\
             <table><tr><th>method</th><th>n</th>"
        );
        let _ = write!(md, "| method | n |");
        for s in &seeds {
            let _ = write!(md, " seed {s} |");
            let _ = write!(html, "<th>seed {s}</th>");
        }
        let _ = writeln!(md, "\n|---|---|{}", "---|".repeat(seeds.len()));
        html.push_str("</tr>");
        for c in cells {
            let _ = write!(md, "| {} | {} |", c.method, c.n);
            let _ = write!(html, "<tr><td>{}</td><td>{}</td>", esc(&c.method), c.n);
            for s in &seeds {
                let v = c
                    .seed_means
                    .iter()
                    .find(|x| x.0 == *s)
                    .map_or("–".to_string(), |x| signed(x.1));
                let _ = write!(md, " {v} |");
                let _ = write!(html, "<td>{}</td>", esc(&v));
            }
            md.push('\n');
            html.push_str("</tr>");
        }
        md.push('\n');
        html.push_str("</table>");
    }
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
    let rows: Vec<Vec<String>> = cells
        .iter()
        .map(|c| {
            let seed_means: Vec<f64> = c.seed_means.iter().map(|s| s.1).collect();
            vec![
                c.method.clone(),
                c.n.to_string(),
                c.unit.name().to_string(),
                c.summary.n.to_string(),
                c.pairs.to_string(),
                signed(c.summary.mean),
                signed(stats::mean(&seed_means)),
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
    text_table(
        md,
        html,
        "Every paired cell's tests (`paired.csv`): the paired t-test and the Wilcoxon \
         signed-rank test over the units, each with Holm's correction across the table; the \
         last column treats every (seed, society) pair as independent, as this report did \
         before the seed became the unit, and is shown for comparison only:",
        &head,
        &rows,
    );
}

/// A plain table with an introduction, in Markdown and HTML.
fn text_table(
    md: &mut String,
    html: &mut String,
    intro: &str,
    head: &[String],
    rows: &[Vec<String>],
) {
    let _ = writeln!(md, "{intro}\n");
    let _ = writeln!(md, "| {} |", head.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(head.len()));
    let _ = write!(html, "<p>{}</p><table><tr>", esc(intro));
    for h in head {
        let _ = write!(html, "<th>{}</th>", esc(h));
    }
    html.push_str("</tr>");
    for r in rows {
        let _ = writeln!(md, "| {} |", r.join(" | "));
        html.push_str("<tr>");
        for c in r {
            let _ = write!(html, "<td>{}</td>", esc(c));
        }
        html.push_str("</tr>");
    }
    md.push('\n');
    html.push_str("</table>");
}

fn cell_text(c: &Cell, md: bool) -> String {
    let s = &c.summary;
    let mark = if c.significant() { " †" } else { "" };
    let body = format!("{}{mark}", s.mean_pm(svg::fmt_num));
    match (c.best, md) {
        (true, true) => format!("**{body}**"),
        (true, false) => format!("<b>{}</b>", esc(&body)),
        (false, true) => body,
        (false, false) => esc(&body),
    }
}

/// The Markdown section of an experiment's `eftb diversity` runs (one row per training seed).
fn diversity_section(md: &mut String, rows: &[&DiversityRow]) {
    use crate::diversity::{EXPECT_ETA2_SPEED, EXPECT_HEADROOM, EXPECT_OWN_BEST};
    let eta = |d: &DiversityRow, q: &str| -> String {
        d.eta2
            .iter()
            .find(|(n, _)| n == q)
            .map_or("–".into(), |(_, v)| {
                if v.is_nan() {
                    "–".into()
                } else {
                    format!("{v:.3}")
                }
            })
    };
    let _ = writeln!(
        md,
        "Character diversity (`eftb diversity`, `diversity.csv`; a task where characters matter: \
         eta² of mean speed >= {EXPECT_ETA2_SPEED}, own character best in >= {:.0} % of the \
         swap-regret rows, headroom >= {:.0} % of the ceiling; a character-blind policy has \
         eta² 0 and swap regret 0; the reward weights scale the return, so its eta² is near 1 \
         whenever they differ, and eta² of return / ceiling is what is left):\n\n\
         | training seed | eta² speed | eta² return | eta² return / ceiling | own best (swap regret) | headroom % | oracle − fce |\n\
         |---|---|---|---|---|---|---|",
        100.0 * EXPECT_OWN_BEST,
        100.0 * EXPECT_HEADROOM
    );
    for d in rows {
        let of: Vec<String> = d
            .oracle_fce
            .iter()
            .map(|(n, v)| format!("n = {n}: {}", f(*v)))
            .collect();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {}/{} | {} | {} |",
            d.seed,
            eta(d, "speed"),
            eta(d, "return"),
            eta(d, "return_share"),
            d.own_best.0,
            d.own_best.1,
            d.headroom_share
                .map_or("–".into(), |h| format!("{:.2}", 100.0 * h)),
            of.join(", ")
        );
    }
    md.push('\n');
}

/// Write the report's CSVs, `report.md`, `report.html` (and with `marl_eval`,
/// `marl_eval.json`) into `out`; returns `out`.
pub fn build(dir: &Path, out: &Path) -> Result<PathBuf> {
    build_with(dir, out, false)
}

/// As [`build`], with marl-eval's JSON when `marl`.
pub fn build_with(dir: &Path, out: &Path, marl: bool) -> Result<PathBuf> {
    build_from(
        &[dir],
        out,
        &Options {
            marl,
            ..Options::default()
        },
    )
}

/// How a report is made.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Also write `marl_eval.json`.
    pub marl: bool,
    /// The convergence criterion (L1 at or below it) for every experiment, overriding the
    /// suite's `infer.converge_l1` (whose default is [`CONVERGE_L1`], the paper's 5e-4).
    pub converge_l1: Option<f64>,
}

/// The report of one or several suite folders read as one ([`load_many`]: e.g. one folder per
/// training seed, so that the training seed becomes the unit of the paired tests).
pub fn build_from(dirs: &[&Path], out: &Path, opts: &Options) -> Result<PathBuf> {
    if let Some(c) = opts.converge_l1 {
        anyhow::ensure!(
            c.is_finite() && c > 0.0,
            "--converge-l1 {c}: allowed finite values > 0 (the paper's is 5e-4)"
        );
    }
    let mut data = load_many(dirs)?;
    if let Some(c) = opts.converge_l1 {
        for e in experiments(&data) {
            data.converge_l1.insert(e, c);
        }
    }
    let marl = opts.marl;
    let runs_dirs = data
        .dirs
        .iter()
        .map(|d| format!("`{}`", d.join("runs").display()))
        .collect::<Vec<_>>()
        .join(", ");
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let exps = experiments(&data);

    // scores.csv
    write_csv_atomic(
        &out.join("scores.csv"),
        &strings(&[
            "experiment",
            "env",
            "method",
            "n",
            "noise",
            "seed",
            "focal_return",
            "mean_return",
            "eval_seeds",
            "run",
        ]),
        data.scores.iter().map(|s| {
            vec![
                s.experiment.clone(),
                s.env.clone(),
                s.method.clone(),
                s.n.to_string(),
                f(s.noise),
                s.seed.to_string(),
                f(s.focal),
                f(s.all),
                s.per_seed.len().to_string(),
                s.run.clone(),
            ]
        }),
    )?;
    let tables: Vec<(String, Vec<Cell>)> =
        exps.iter().map(|e| (e.clone(), table(&data, e))).collect();
    write_csv_atomic(
        &out.join("table.csv"),
        &strings(&[
            "experiment",
            "method",
            "n",
            "runs",
            "mean",
            "std",
            "ci95_low",
            "ci95_high",
            "reference",
            "welch_t",
            "welch_df",
            "p",
            "p_holm",
            "significant",
            "best",
        ]),
        tables.iter().flat_map(|(e, cells)| {
            let reference = data.reference.get(e).cloned().unwrap_or_default();
            cells.iter().map(move |c| {
                vec![
                    c.experiment.clone(),
                    c.method.clone(),
                    c.n.to_string(),
                    c.summary.n.to_string(),
                    f(c.summary.mean),
                    f(c.summary.std),
                    f(c.summary.low()),
                    f(c.summary.high()),
                    reference.clone(),
                    c.welch.map_or(String::new(), |w| f(w.t)),
                    c.welch.map_or(String::new(), |w| f(w.df)),
                    c.welch.map_or(String::new(), |w| f(w.p)),
                    c.p_holm.map_or(String::new(), f),
                    c.significant().to_string(),
                    c.best.to_string(),
                ]
            })
        }),
    )?;
    let paired_tables: Vec<(String, Vec<PairedCell>)> =
        exps.iter().map(|e| (e.clone(), paired(&data, e))).collect();
    write_csv_atomic(
        &out.join("paired.csv"),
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
        paired_tables.iter().flat_map(|(e, cells)| {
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
                    c.test.map_or(String::new(), |w| f(w.t)),
                    c.test.map_or(String::new(), |w| f(w.p)),
                    c.p_holm.map_or(String::new(), f),
                    c.significant().to_string(),
                    c.unit.name().to_string(),
                    c.summary.n.to_string(),
                    c.test.map_or(String::new(), |w| f(w.df)),
                    c.wilcoxon.map_or(String::new(), |w| f(w.statistic)),
                    c.wilcoxon.map_or(String::new(), |w| f(w.p)),
                    c.wilcoxon
                        .map_or(String::new(), |w| w.method.name().to_string()),
                    c.wilcoxon_p_holm.map_or(String::new(), f),
                    f(c.median),
                    c.seed_means
                        .iter()
                        .map(|(s, d)| format!("s{s}:{}", f(*d)))
                        .collect::<Vec<_>>()
                        .join(";"),
                    c.seed_means.len().to_string(),
                    f(stats::mean(
                        &c.seed_means.iter().map(|s| s.1).collect::<Vec<_>>(),
                    )),
                    c.pairs_test.map_or(String::new(), |w| f(w.p)),
                ]
            })
        }),
    )?;
    let aggs: Vec<(String, Vec<Aggregate>)> = exps
        .iter()
        .map(|e| (e.clone(), aggregates(&data, e)))
        .collect();
    write_csv_atomic(
        &out.join("aggregate.csv"),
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
    )?;
    // Performance profiles over a shared tau grid per experiment.
    let mut profile_rows = Vec::new();
    let mut profiles: BTreeMap<String, Vec<Series>> = BTreeMap::new();
    for e in &exps {
        let scores = main_scores(&data, e);
        let all: Vec<f64> = scores
            .iter()
            .map(|s| s.focal)
            .filter(|v| v.is_finite())
            .collect();
        if all.is_empty() {
            continue;
        }
        let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let taus: Vec<f64> = (0..=40).map(|i| lo + (hi - lo) * i as f64 / 40.0).collect();
        for m in ordered(scores.iter().map(|s| s.method.clone())) {
            let (_, mat) = matrix(&scores, &m);
            let prof = stats::performance_profile(&mat, &taus);
            let mut pts = Vec::new();
            for (t, p) in taus.iter().zip(&prof) {
                profile_rows.push(vec![e.clone(), m.clone(), f(*t), f(*p)]);
                pts.push(Pt {
                    x: *t,
                    y: *p,
                    lo: f64::NAN,
                    hi: f64::NAN,
                });
            }
            profiles.entry(e.clone()).or_default().push(Series {
                name: m,
                points: pts,
            });
        }
    }
    write_csv_atomic(
        &out.join("profiles.csv"),
        &strings(&["experiment", "method", "tau", "fraction_above"]),
        profile_rows,
    )?;
    let curve_data: Vec<(String, Curves)> =
        exps.iter().map(|e| (e.clone(), curves(&data, e))).collect();
    write_csv_atomic(
        &out.join("curves.csv"),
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
    )?;
    let l1_data: Vec<(String, L1Curves)> = exps
        .iter()
        .map(|e| (e.clone(), l1_curves(&data, e)))
        .collect();
    write_csv_atomic(
        &out.join("infer_l1.csv"),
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
    )?;
    let reach_data: Vec<(String, Vec<Reach>)> =
        exps.iter().map(|e| (e.clone(), reach(&data, e))).collect();
    write_csv_atomic(
        &out.join("infer_reach.csv"),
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
                    r.first.map_or(String::new(), |s| f(s.mean)),
                    r.first.map_or(String::new(), |s| f(s.low())),
                    r.first.map_or(String::new(), |s| f(s.high())),
                    f(REACH_L1),
                    r.ours_reached.to_string(),
                    r.ours_first.map_or(String::new(), |s| f(s.mean)),
                    r.ours_first.map_or(String::new(), |s| f(s.low())),
                    r.ours_first.map_or(String::new(), |s| f(s.high())),
                    r.centre_l1.map_or(String::new(), f),
                    r.uniform_l1.map_or(String::new(), f),
                    r.reached_share.map_or(String::new(), |p| f(p.low)),
                    r.reached_share.map_or(String::new(), |p| f(p.high)),
                    r.ended_below.to_string(),
                    r.ended_share.map_or(String::new(), |p| f(p.low)),
                    r.ended_share.map_or(String::new(), |p| f(p.high)),
                    r.ours_ended_below.to_string(),
                ]
            })
        }),
    )?;
    let noise_data: Vec<(String, Vec<NoiseRow>)> = exps
        .iter()
        .map(|e| (e.clone(), noise_study(&data, e)))
        .collect();
    write_csv_atomic(
        &out.join("noise.csv"),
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
                let a = r.accuracy;
                let w = r.reward;
                vec![
                    e.clone(),
                    f(r.noise),
                    a.map_or(String::new(), |s| f(s.mean)),
                    a.map_or(String::new(), |s| f(s.low())),
                    a.map_or(String::new(), |s| f(s.high())),
                    a.map_or("0".into(), |s| s.n.to_string()),
                    w.map_or(String::new(), |s| f(s.mean)),
                    w.map_or(String::new(), |s| f(s.low())),
                    w.map_or(String::new(), |s| f(s.high())),
                    w.map_or("0".into(), |s| s.n.to_string()),
                    r.centre_accuracy.map_or(String::new(), f),
                    r.uniform_accuracy.map_or(String::new(), f),
                    r.seed_accuracies.len().to_string(),
                    r.seed_accuracy.map_or(String::new(), |s| f(s.mean)),
                    r.seed_accuracy.map_or(String::new(), |s| f(s.low())),
                    r.seed_accuracy.map_or(String::new(), |s| f(s.high())),
                    r.seed_accuracies
                        .iter()
                        .map(|(s, a)| format!("s{s}:{}", f(*a)))
                        .collect::<Vec<_>>()
                        .join(";"),
                ]
            })
        }),
    )?;

    write_csv_atomic(
        &out.join("diversity.csv"),
        &strings(&[
            "experiment",
            "seed",
            "quantity",
            "eta2",
            "own_best_rows",
            "verdict_rows",
            "headroom_share",
            "run",
        ]),
        data.diversity.iter().flat_map(|d| {
            d.eta2.iter().map(move |(q, v)| {
                vec![
                    d.experiment.clone(),
                    d.seed.to_string(),
                    q.clone(),
                    if v.is_nan() { String::new() } else { f(*v) },
                    d.own_best.0.to_string(),
                    d.own_best.1.to_string(),
                    d.headroom_share.map_or(String::new(), f),
                    d.run.clone(),
                ]
            })
        }),
    )?;
    // Markdown and HTML.
    let mut md = String::new();
    let mut html = String::new();
    let _ = writeln!(md, "# Suite `{}`\n", data.suite);
    let _ = writeln!(
        md,
        "{} of {} runs finished ({}). Every number below is in a CSV of this folder: \
         `scores.csv` (one row per evaluation run), `table.csv`, `paired.csv`, `aggregate.csv`, \
         `profiles.csv`, `curves.csv`, `infer_l1.csv`, `infer_reach.csv`, `noise.csv`.\n\n\
         Scores: the thinking agent's return (agent 0 unless `thinkers = \"all\"`), averaged over \
         the evaluation societies of a run; statistics are over training seeds. Cells: mean ± 95% \
         Student-t half-width; **bold** the best mean per n; † a Welch t-test against the \
         reference method significant at 5% after Holm's correction across the table.\n",
        data.done,
        data.runs.len(),
        runs_dirs
    );
    let records = records_note(&data);
    if let Some(n) = &records {
        let _ = writeln!(md, "{n}\n");
    }
    let _ = write!(
        html,
        "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>Suite {}</title><style>\
         body{{font-family:sans-serif;max-width:1180px;margin:24px auto;color:#222}}\
         table{{border-collapse:collapse;margin:8px 0 16px}}td,th{{border:1px solid #bbb;padding:3px 8px;text-align:right}}\
         th:first-child,td:first-child{{text-align:left}}.plots{{display:flex;flex-wrap:wrap;gap:10px}}\
         .note{{color:#555;font-size:90%}}</style></head><body><h1>Suite <code>{}</code></h1>\
         <p class=\"note\">{} of {} runs finished. Every number here is in a CSV beside this file \
         (scores.csv, table.csv, paired.csv, aggregate.csv, profiles.csv, curves.csv, infer_l1.csv, infer_reach.csv, noise.csv). \
         Scores: the thinking agent's return averaged over a run's evaluation societies; statistics \
         over training seeds. Cells: mean ± 95% Student-t half-width; <b>bold</b> the best per n; \
         † Welch t-test against the reference, significant at 5% after Holm's correction.</p>",
        esc(&data.suite),
        esc(&data.suite),
        data.done,
        data.runs.len()
    );
    if let Some(n) = &records {
        let _ = write!(html, "<p class=\"note\">{}</p>", esc(n));
    }
    for e in &exps {
        let env = data
            .runs
            .iter()
            .find(|r| &r.experiment == e)
            .map_or(String::new(), |r| r.env.clone());
        let reference = data.reference.get(e).cloned().unwrap_or_default();
        let _ = writeln!(md, "## {e} (`{env}`)\n");
        let _ = write!(html, "<h2>{} (<code>{}</code>)</h2>", esc(e), esc(&env));
        let cells = &tables
            .iter()
            .find(|(x, _)| x == e)
            .expect("table per experiment")
            .1;
        let mut plots = Vec::new();
        if !cells.is_empty() {
            let ns: Vec<u64> = cells
                .iter()
                .map(|c| c.n)
                .collect::<BTreeSet<_>>()
                .into_iter()
                .collect();
            let methods = ordered(cells.iter().map(|c| c.method.clone()));
            let runs = cells.iter().map(|c| c.summary.n).max().unwrap_or(0);
            let _ = writeln!(md, "Return per method and diversity level n (reference `{reference}`, up to {runs} training seeds; `table.csv`):\n");
            let _ = write!(md, "| method |");
            for n in &ns {
                let _ = write!(md, " n = {n} |");
            }
            let _ = writeln!(md, "\n|---|{}", "---|".repeat(ns.len()));
            let _ = write!(html, "<p>Return per method and n (reference <code>{}</code>; table.csv)</p><table><tr><th>method</th>", esc(&reference));
            for n in &ns {
                let _ = write!(html, "<th>n = {n}</th>");
            }
            html.push_str("</tr>");
            for m in &methods {
                let _ = write!(md, "| {m} |");
                let _ = write!(html, "<tr><td>{}</td>", esc(m));
                for n in &ns {
                    match cells.iter().find(|c| &c.method == m && c.n == *n) {
                        Some(c) => {
                            let _ = write!(md, " {} |", cell_text(c, true));
                            let _ = write!(html, "<td>{}</td>", cell_text(c, false));
                        }
                        None => {
                            md.push_str(" – |");
                            html.push_str("<td>–</td>");
                        }
                    }
                }
                md.push('\n');
                html.push_str("</tr>");
            }
            md.push('\n');
            html.push_str("</table>");
            for group in identical_methods(&data.scores, e) {
                let note = format!(
                    "Identical: {} returned bit-identical scores in every run (every n and \
                     training seed): on this task the thinking agent's actions did not depend on \
                     what these methods give it (an inferred, predicted or true character), so \
                     their comparison says nothing of the methods.",
                    group.join(" = ")
                );
                let _ = writeln!(md, "{note}\n");
                let _ = write!(html, "<p class=\"note\">{}</p>", esc(&note));
            }
            paired_section(
                &mut md,
                &mut html,
                &reference,
                &ns,
                paired_tables
                    .iter()
                    .find(|(x, _)| x == e)
                    .map_or(&[][..], |(_, c)| c),
            );
            let series: Vec<(String, Vec<Option<Pt>>)> = methods
                .iter()
                .map(|m| {
                    (
                        m.clone(),
                        ns.iter()
                            .map(|n| {
                                cells
                                    .iter()
                                    .find(|c| &c.method == m && c.n == *n)
                                    .map(|c| Pt {
                                        x: *n as f64,
                                        y: c.summary.mean,
                                        lo: c.summary.low(),
                                        hi: c.summary.high(),
                                    })
                            })
                            .collect(),
                    )
                })
                .collect();
            plots.push(svg::bar_chart(
                &format!("{e}: return per n (95% CI)"),
                "diversity level n",
                "return",
                &ns.iter().map(|n| format!("n = {n}")).collect::<Vec<_>>(),
                &series,
            ));
        }
        let agg = &aggs
            .iter()
            .find(|(x, _)| x == e)
            .expect("aggregates per experiment")
            .1;
        if !agg.is_empty() {
            let _ = writeln!(md, "Aggregates over the n levels (stratified bootstrap, {REPS} resamples, 95%; `aggregate.csv`):\n\n| method | runs x tasks | IQM | mean | P(method > {reference}) |\n|---|---|---|---|---|");
            let _ = write!(html, "<p>Aggregates over the n levels (stratified bootstrap, {REPS} resamples, 95%; aggregate.csv)</p><table><tr><th>method</th><th>runs x tasks</th><th>IQM</th><th>mean</th><th>P(method &gt; {})</th></tr>", esc(&reference));
            let est = |x: &stats::Estimate| {
                format!(
                    "{} [{}, {}]",
                    svg::fmt_num(x.point),
                    svg::fmt_num(x.low),
                    svg::fmt_num(x.high)
                )
            };
            for a in agg {
                let poi = a.improvement.as_ref().map_or("–".to_string(), est);
                let _ = writeln!(
                    md,
                    "| {} | {} x {} | {} | {} | {} |",
                    a.method,
                    a.runs,
                    a.tasks,
                    est(&a.iqm),
                    est(&a.mean),
                    poi
                );
                let _ = write!(
                    html,
                    "<tr><td>{}</td><td>{} x {}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                    esc(&a.method),
                    a.runs,
                    a.tasks,
                    est(&a.iqm),
                    est(&a.mean),
                    esc(&poi)
                );
            }
            md.push('\n');
            html.push_str("</table>");
            let rows: Vec<(String, Pt)> = agg
                .iter()
                .map(|a| {
                    (
                        a.method.clone(),
                        Pt {
                            x: a.iqm.point,
                            y: 0.0,
                            lo: a.iqm.low,
                            hi: a.iqm.high,
                        },
                    )
                })
                .collect();
            plots.push(svg::interval_chart(
                &format!("{e}: IQM (95% stratified bootstrap CI)"),
                "IQM of return",
                &rows,
            ));
            let rows: Vec<(String, Pt)> = agg
                .iter()
                .filter_map(|a| {
                    a.improvement.map(|p| {
                        (
                            a.method.clone(),
                            Pt {
                                x: p.point,
                                y: 0.0,
                                lo: p.low,
                                hi: p.high,
                            },
                        )
                    })
                })
                .collect();
            if !rows.is_empty() {
                plots.push(svg::interval_chart(
                    &format!("{e}: P(method > {reference})"),
                    "probability of improvement",
                    &rows,
                ));
            }
        }
        if let Some(p) = profiles.get(e) {
            plots.push(svg::line_chart(
                &format!("{e}: performance profile"),
                "return tau",
                "fraction of runs above tau",
                p,
            ));
        }
        let cv = &curve_data
            .iter()
            .find(|(x, _)| x == e)
            .expect("curves per experiment")
            .1;
        if !cv.is_empty() {
            let series: Vec<Series> = cv
                .iter()
                .map(|(l, pts)| Series {
                    name: l.clone(),
                    points: pts.iter().map(|p| p.1).collect(),
                })
                .collect();
            plots.push(svg::line_chart(
                &format!("{e}: training return (95% CI over seeds)"),
                "frames",
                "mean return per agent (training)",
                &series,
            ));
            let _ = writeln!(md, "Learning curves: `curves.csv` (training return, mean over agents, smoothed over episodes, against frames).\n");
            for (l, pts) in cv {
                if let Some((ep, p, n)) = pts.last() {
                    let _ = writeln!(md, "- `{l}`: final training return {} (episode {ep}, {} frames, {n} training runs)", svg::fmt_num(p.y), p.x);
                }
            }
            md.push('\n');
        }
        let l1 = &l1_data
            .iter()
            .find(|(x, _)| x == e)
            .expect("l1 per experiment")
            .1;
        if !l1.is_empty() {
            let min_noise = l1.iter().map(|g| g.1).fold(f64::INFINITY, f64::min);
            let series: Vec<Series> = l1
                .iter()
                .filter(|g| g.1 == min_noise)
                .map(|(t, _, pts)| Series {
                    name: format!("T = {t}"),
                    points: pts.iter().map(|p| p.1).collect(),
                })
                .collect();
            plots.push(svg::line_chart(
                &format!("{e}: inference L1 (noise {min_noise})"),
                "iteration",
                "L1(c_hat, c)",
                &series,
            ));
            let reach_rows = &reach_data
                .iter()
                .find(|(x, _)| x == e)
                .expect("reach per experiment")
                .1;
            let thr = converge_l1(&data, e);
            let intro = format!(
                "Character inference: final L1 (`infer_l1.csv`, mean and 95% t interval, cut at \
                 0); of the runs, those whose L1 passed the convergence criterion L1 <= {thr} \
                 (the paper's is 5e-4, tex line 312) at some iteration (with the 95% Wilson \
                 interval of the share) and those that ended below it (a run may pass and rise \
                 again), with the first iteration that passed; the same for ours, L1 < \
                 {REACH_L1}; chance baselines in L1 on the same true characters: the box \
                 centre's L1 and a uniform guess's expected L1 (exact) (`infer_reach.csv`):"
            );
            let head = [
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
            let mut rows = Vec::new();
            for (t, x, pts) in l1 {
                if let Some((_, p, n)) = pts.last() {
                    let r = reach_rows.iter().find(|r| r.steps == *t && r.noise == *x);
                    let ms = |s: Option<stats::Summary>| {
                        s.map_or("–".to_string(), |s| s.mean_pm(svg::fmt_num))
                    };
                    let opt = |v: Option<f64>| v.map_or("–".to_string(), svg::fmt_num);
                    let share = |k: usize, p: Option<stats::Proportion>| match p {
                        Some(p) => {
                            format!("{k}/{n} ({}–{})", svg::fmt_num(p.low), svg::fmt_num(p.high))
                        }
                        None => format!("{k}/{n}"),
                    };
                    rows.push(vec![
                        t.to_string(),
                        x.to_string(),
                        pt_text(p, *n),
                        n.to_string(),
                        share(r.map_or(0, |r| r.reached), r.and_then(|r| r.reached_share)),
                        format!("{}/{n}", r.map_or(0, |r| r.ended_below)),
                        ms(r.and_then(|r| r.first)),
                        format!("{}/{n}", r.map_or(0, |r| r.ours_reached)),
                        format!("{}/{n}", r.map_or(0, |r| r.ours_ended_below)),
                        ms(r.and_then(|r| r.ours_first)),
                        opt(r.and_then(|r| r.centre_l1)),
                        opt(r.and_then(|r| r.uniform_l1)),
                    ]);
                }
            }
            text_table(&mut md, &mut html, &intro, &head, &rows);
        }
        let nz = &noise_data
            .iter()
            .find(|(x, _)| x == e)
            .expect("noise per experiment")
            .1;
        let with_acc: Vec<&NoiseRow> = nz.iter().filter(|r| r.accuracy.is_some()).collect();
        if with_acc.len() > 1 {
            let pts: Vec<Pt> = with_acc
                .iter()
                .map(|r| {
                    let a = r.accuracy.expect("filtered");
                    Pt {
                        x: r.noise,
                        y: a.mean,
                        lo: a.low(),
                        hi: a.high(),
                    }
                })
                .collect();
            plots.push(svg::line_chart(
                &format!("{e}: inference accuracy vs noise"),
                "observation noise std",
                "accuracy % (1 - mean relative error)",
                &[Series {
                    name: "accuracy".into(),
                    points: pts,
                }],
            ));
        }
        let both: Vec<&NoiseRow> = nz
            .iter()
            .filter(|r| r.accuracy.is_some() && r.reward.is_some())
            .collect();
        if both.len() > 1 {
            let pts: Vec<Pt> = both
                .iter()
                .map(|r| {
                    let a = r.accuracy.expect("filtered");
                    let w = r.reward.expect("filtered");
                    Pt {
                        x: a.mean,
                        y: w.mean,
                        lo: w.low(),
                        hi: w.high(),
                    }
                })
                .collect();
            plots.push(svg::line_chart(
                &format!("{e}: proposed return vs inference accuracy"),
                "inference accuracy %",
                "return of the proposed agent",
                &[Series {
                    name: "proposed".into(),
                    points: pts,
                }],
            ));
        }
        if nz.len() > 1 || nz.iter().any(|r| r.accuracy.is_some()) {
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
            let rows: Vec<Vec<String>> = nz
                .iter()
                .map(|r| {
                    vec![
                        r.noise.to_string(),
                        r.accuracy.map_or("–".into(), |s| s.mean_pm(svg::fmt_num)),
                        opt(r.centre_accuracy),
                        opt(r.uniform_accuracy),
                        match r.seed_accuracy {
                            Some(s) if s.n > 1 => {
                                format!("{} ({})", s.mean_pm(svg::fmt_num), s.n)
                            }
                            _ => "–".into(),
                        },
                        r.reward.map_or("–".into(), |s| s.mean_pm(svg::fmt_num)),
                    ]
                })
                .collect();
            text_table(&mut md, &mut html, intro, &head, &rows);
        }
        let div: Vec<&DiversityRow> = data
            .diversity
            .iter()
            .filter(|d| &d.experiment == e)
            .collect();
        if !div.is_empty() {
            diversity_section(&mut md, &div);
        }
        if !plots.is_empty() {
            let _ = writeln!(md, "Plots: see `report.html`.\n");
            html.push_str("<div class=\"plots\">");
            for p in plots {
                html.push_str(&p);
            }
            html.push_str("</div>");
        }
    }
    html.push_str("</body></html>\n");
    write_atomic(&out.join("report.md"), |w| Ok(w.write_all(md.as_bytes())?))?;
    write_atomic(&out.join("report.html"), |w| {
        Ok(w.write_all(html.as_bytes())?)
    })?;
    if marl {
        let json = marl_eval::to_json(&data);
        let text = serde_json::to_string_pretty(&json)?;
        write_atomic(&out.join("marl_eval.json"), |w| {
            Ok(w.write_all(text.as_bytes())?)
        })?;
    }
    Ok(out.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(method: &str, seed: u64, per_seed: Vec<f64>) -> Score {
        Score {
            experiment: "e".into(),
            env: "toy/line".into(),
            method: method.into(),
            n: 1,
            noise: 0.0,
            seed,
            focal: stats::mean(&per_seed),
            all: 0.0,
            per_seed,
            run: format!("{method}.s{seed}"),
            frames: 0,
        }
    }

    fn data(scores: Vec<Score>) -> Data {
        let mut d = Data {
            scores,
            ..Data::default()
        };
        d.reference.insert("e".into(), "without".into());
        d
    }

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

    /// Methods that are silently the same method are found: equal in every run, not in one.
    #[test]
    fn bit_identical_methods_are_grouped() {
        let d = data(vec![
            score("without", 0, vec![1.0, 2.0]),
            score("proposed", 0, vec![3.0, 4.0]),
            score("fce", 0, vec![3.0, 4.0]),
            score("oracle", 0, vec![3.0, 4.0]),
            score("without", 1, vec![1.0, 2.0]),
            score("proposed", 1, vec![5.0, 6.0]),
            score("fce", 1, vec![5.0, 6.0]),
            score("oracle", 1, vec![5.0, 6.0 + 1e-12]),
        ]);
        assert_eq!(
            identical_methods(&d.scores, "e"),
            vec![vec!["proposed".to_string(), "fce".to_string()]]
        );
        // `without` equals nobody: the same scores at both seeds are not another method's.
        assert!(identical_methods(&d.scores[..1], "e").is_empty());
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

    /// The 10 held-out characters of `suites/driving.toml` in the authors' box: always
    /// answering the centre scores 70.6 %, a uniform guess 62.0 % (issue 23).
    #[test]
    fn chance_baselines_of_a_union_average_its_boxes() {
        let json = r#"{"kind":"union","boxes":[{"low":[1.5,0.0,0.1],"high":[2.1,0.0,0.5]},{"low":[0.0,1.5,0.1],"high":[0.0,2.1,0.5]}]}"#;
        let boxes = boxes_of(json);
        assert_eq!(boxes.len(), 2);
        assert_eq!(boxes[1], (vec![0.0, 1.5, 0.1], vec![0.0, 2.1, 0.5]));
        assert!(boxes_of(r#"{"kind":"finite","points":[[0.1]]}"#).is_empty());
        let truth = vec![0.0, 1.8, 0.3];
        let t = |boxes: Vec<(Vec<f64>, Vec<f64>)>| Trace {
            experiment: "e".into(),
            steps: 10,
            noise: 0.0,
            seed: 0,
            character: 0,
            truth: truth.clone(),
            last: truth.clone(),
            l1: vec![],
            boxes,
        };
        let union = t(boxes.clone());
        let (a, b) = (t(vec![boxes[0].clone()]), t(vec![boxes[1].clone()]));
        for f in [
            Trace::centre_accuracy as fn(&Trace) -> Option<f64>,
            Trace::uniform_accuracy,
            Trace::centre_l1,
            Trace::uniform_l1,
        ] {
            let (u, x, y) = (f(&union).unwrap(), f(&a).unwrap(), f(&b).unwrap());
            assert!((u - (x + y) / 2.0).abs() < 1e-12, "{u} {x} {y}");
        }
        // The right box's centre is the truth here: accuracy 100, L1 0; the other box's centre
        // [1.8, 0, 0.3] misses c_1 by 1.8 (absolute, the truth is 0) and c_2 by 1.8 / 1.8.
        assert_eq!(b.centre_accuracy(), Some(100.0));
        assert!((a.centre_accuracy().unwrap() - 100.0 * (1.0 - (1.8 + 1.0) / 3.0)).abs() < 1e-9);
        assert!((union.centre_l1().unwrap() - 1.8).abs() < 1e-12);
    }

    #[test]
    fn chance_baselines_of_the_driving_characters() {
        let chars = [
            [1.560, 0.301, 0.305],
            [1.930, 0.141, 0.189],
            [1.801, 0.323, 0.413],
            [1.774, 0.392, 0.407],
            [1.876, 0.335, 0.196],
            [1.807, 0.144, 0.427],
            [1.725, 0.426, 0.374],
            [1.840, 0.184, 0.201],
            [1.990, 0.472, 0.422],
            [2.000, 0.305, 0.131],
        ];
        let space = box_of(r#"{"high":[2.0,0.5,0.5],"kind":"box","low":[1.5,0.1,0.1]}"#);
        assert_eq!(
            space,
            Some((vec![1.5, 0.1, 0.1], vec![2.0, 0.5, 0.5])),
            "read as written, in f64"
        );
        let traces: Vec<Trace> = chars
            .iter()
            .map(|c| Trace {
                experiment: "e".into(),
                steps: 1000,
                noise: 0.0,
                seed: 0,
                character: 0,
                truth: c.to_vec(),
                last: c.to_vec(),
                l1: vec![],
                boxes: space.clone().into_iter().collect(),
            })
            .collect();
        let centre = mean_where_all(&traces, |t| t.centre_accuracy()).unwrap();
        let uniform = mean_where_all(&traces, |t| t.uniform_accuracy()).unwrap();
        assert!((centre - 70.55287163912017).abs() < 1e-9, "{centre}");
        assert!((uniform - 62.00874132073662).abs() < 1e-9, "{uniform}");
        // The exact expectation against a Monte Carlo of uniform guesses.
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1);
        let (lo, hi) = space.clone().unwrap();
        let draws = 200_000;
        let mut sum = 0.0;
        for i in 0..draws {
            let t = &traces[i % traces.len()];
            let g: Vec<f64> = lo
                .iter()
                .zip(&hi)
                .map(|(a, b)| rand::Rng::gen_range(&mut rng, *a..*b))
                .collect();
            sum += accuracy_of(&t.truth, &g);
        }
        let mc = sum / draws as f64;
        assert!(
            (mc - uniform).abs() < 0.1,
            "Monte Carlo {mc} vs exact {uniform}"
        );
        // In L1: the centre's and a uniform guess's, outside the box too.
        let t = &traces[0];
        assert!((t.centre_l1().unwrap() - (0.19 + 0.001 + 0.005)).abs() < 1e-12);
        assert_eq!(expected_abs_uniform(0.0, 1.0, 2.0), 1.5);
        assert_eq!(expected_abs_uniform(0.0, 1.0, 0.5), 0.25);
        assert!(box_of(r#"{"kind":"union","boxes":[]}"#).is_none());
    }

    #[test]
    fn convergence_is_the_papers_criterion_by_default() {
        let mut d = Data::default();
        let trace = |l1: Vec<(u64, f64)>| Trace {
            experiment: "e".into(),
            steps: 10,
            noise: 0.0,
            seed: 0,
            character: 0,
            truth: vec![0.5],
            last: vec![0.5],
            l1,
            boxes: Vec::new(),
        };
        d.traces = vec![
            trace(vec![(0, 0.3), (1, 0.04), (2, 4e-4)]),
            trace(vec![(0, 0.3), (1, 0.05), (2, 6e-4)]),
        ];
        let r = &reach(&d, "e")[0];
        assert_eq!(r.threshold, 5e-4);
        assert_eq!(
            (r.reached, r.ours_reached),
            (1, 2),
            "L1 <= 5e-4; ours L1 < 0.05"
        );
        assert_eq!(r.first.unwrap().mean, 2.0);
        assert_eq!(
            r.ours_first.unwrap().mean,
            1.5,
            "0.05 itself does not count for ours (<, as before); 6e-4 does"
        );
        d.converge_l1.insert("e".into(), 0.1);
        assert_eq!(reach(&d, "e")[0].reached, 2);
        // A run that passed below and rose again is counted as passed, not as ended below.
        d.converge_l1.clear();
        d.traces
            .push(trace(vec![(0, 0.3), (12, 0.041), (20, 1e-4), (500, 0.203)]));
        let r = &reach(&d, "e")[0];
        assert_eq!((r.runs, r.reached, r.ended_below), (3, 2, 1));
        assert_eq!((r.ours_reached, r.ours_ended_below), (3, 2));
        let share = r.ended_share.unwrap();
        assert!(share.low > 0.0 && share.high < 1.0 && share.point() == 1.0 / 3.0);
        // The first iteration's interval never goes below 1.
        assert!(r.ours_first.unwrap().low() >= 1.0);
    }
}
