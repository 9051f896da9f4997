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
use crate::suite::runner::{load_plan, runs_dir, state_on_disk, State};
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
}

impl Trace {
    /// Inference accuracy in percent: `100 (1 - mean_k |c_hat_k - c_k| / |c_k|)` (the error of a
    /// component whose true value is 0 counts absolutely).
    pub fn accuracy(&self) -> f64 {
        let errs: Vec<f64> = self
            .truth
            .iter()
            .zip(&self.last)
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
    pub scores: Vec<Score>,
    pub curves: Vec<Curve>,
    pub traces: Vec<Trace>,
    pub diversity: Vec<DiversityRow>,
    /// Experiment -> reference method.
    pub reference: BTreeMap<String, String>,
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

/// Read the finished runs of `dir`.
pub fn load(dir: &Path) -> Result<Data> {
    let plan = load_plan(dir)?
        .with_context(|| format!("{}: no plan.json (not a suite folder)", dir.display()))?;
    let suite_text = std::fs::read_to_string(dir.join("suite.toml")).ok();
    let mut data = Data {
        suite: plan.suite.clone(),
        runs: plan.runs.clone(),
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
        if state_on_disk(dir, run).0 != State::Done {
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
                ..
            } => {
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
                });
            }
            Job::Diversity { .. } => data.diversity.push(load_diversity(&rd, run)?),
        }
    }
    Ok(data)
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

/// One cell of the paired table: a method minus the reference at one n, paired by training seed
/// and evaluation society (both ran in the same societies: the EFT methods and
/// `without:<learner>` against an EFT-method reference).
#[derive(Clone, Debug)]
pub struct PairedCell {
    pub experiment: String,
    pub method: String,
    pub n: u64,
    /// The differences' mean and 95% t interval over the pairs.
    pub summary: stats::Summary,
    pub test: Option<stats::Welch>,
    pub p_holm: Option<f64>,
}

impl PairedCell {
    pub fn significant(&self) -> bool {
        self.p_holm.is_some_and(|p| p < 0.05)
    }
}

/// The paired differences to the reference (`paired.csv`): for each method that met the same
/// societies as the reference, per n, the focal agent's return minus the reference's in each
/// (training seed, evaluation society) pair; a paired t-test per cell and Holm's correction
/// across the table. Empty when the reference is not run in the EFT-policy society.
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
            let (mut xs, mut rs) = (Vec::new(), Vec::new());
            for s in scores.iter().filter(|s| &s.method == m && s.n == n) {
                if let Some(r) = find(&reference, n, s.seed) {
                    if r.per_seed.len() == s.per_seed.len() {
                        xs.extend(&s.per_seed);
                        rs.extend(&r.per_seed);
                    }
                }
            }
            if xs.is_empty() {
                continue;
            }
            let d: Vec<f64> = xs.iter().zip(&rs).map(|(x, r)| x - r).collect();
            cells.push(PairedCell {
                experiment: experiment.to_string(),
                method: m.clone(),
                n,
                summary: stats::ci95(&d),
                test: stats::paired_t_test(&xs, &rs),
                p_holm: None,
            });
        }
    }
    let p: Vec<Option<f64>> = cells.iter().map(|c| c.test.map(|w| w.p)).collect();
    for (c, adj) in cells.iter_mut().zip(stats::holm_where_tested(&p)) {
        c.p_holm = adj;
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
        .enumerate()
        .filter_map(|(i, m)| {
            let (ns, mat) = matrix(&scores, &m);
            if mat.is_empty() {
                return None;
            }
            let seed = stats_seed(experiment, i as u64);
            let improvement = (m != reference && ns == ref_ns && !ref_m.is_empty()).then(|| {
                stats::probability_of_improvement_interval(&mat, &ref_m, 0.95, REPS, seed ^ 3)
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

fn stats_seed(experiment: &str, i: u64) -> u64 {
    let h = crate::suite::plan::fnv1a(experiment.as_bytes());
    crate::seed::derive(SEED ^ u64::from_str_radix(&h, 16).unwrap_or(0), i)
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
            let s = stats::ci95(&xs);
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

/// L1 below which an inference counts as converged in `infer_reach.csv`.
pub const REACH_L1: f64 = 0.05;

/// Per (T, noise): how many inference runs reached L1 < [`REACH_L1`], and the mean first
/// iteration at which they did (the paper's iterations-against-T study).
pub struct Reach {
    pub steps: u64,
    pub noise: f64,
    pub runs: usize,
    pub reached: usize,
    pub first: Option<stats::Summary>,
}

pub fn reach(data: &Data, experiment: &str) -> Vec<Reach> {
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
            let firsts: Vec<f64> = group
                .iter()
                .filter_map(|t| t.l1.iter().find(|l| l.1 < REACH_L1).map(|l| l.0 as f64))
                .collect();
            Reach {
                steps,
                noise,
                runs: group.len(),
                reached: firsts.len(),
                first: (!firsts.is_empty()).then(|| stats::ci95(&firsts)),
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
            let acc: Vec<f64> = ts
                .iter()
                .filter(|t| Some(t.steps) == tmax && t.noise == noise)
                .filter(|t| !t.last.is_empty())
                .map(|t| t.accuracy())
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
            NoiseRow {
                noise,
                accuracy: (!acc.is_empty()).then(|| stats::ci95(&acc)),
                reward: (!rew.is_empty()).then(|| stats::ci95(&rew)),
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
    let pairs = cells.iter().map(|c| c.summary.n).max().unwrap_or(0);
    let intro = format!(
        "Paired differences to `{reference}` (the same societies: training seed x evaluation \
         society, up to {pairs} pairs; mean ± 95% t half-width; † a paired t-test significant at \
         5% after Holm's correction; `paired.csv`):"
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
                        format!("{sign}{}{mark}", c.summary.mean_pm(svg::fmt_num))
                    });
            let _ = write!(md, " {text} |");
            let _ = write!(html, "<td>{}</td>", esc(&text));
        }
        md.push('\n');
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

pub fn build_with(dir: &Path, out: &Path, marl: bool) -> Result<PathBuf> {
    let data = load(dir)?;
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
        ]),
        paired_tables.iter().flat_map(|(e, cells)| {
            let reference = data.reference.get(e).cloned().unwrap_or_default();
            cells.iter().map(move |c| {
                vec![
                    c.experiment.clone(),
                    c.method.clone(),
                    c.n.to_string(),
                    reference.clone(),
                    c.summary.n.to_string(),
                    f(c.summary.mean),
                    f(c.summary.low()),
                    f(c.summary.high()),
                    c.test.map_or(String::new(), |w| f(w.t)),
                    c.test.map_or(String::new(), |w| f(w.p)),
                    c.p_holm.map_or(String::new(), f),
                    c.significant().to_string(),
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
        ]),
        reach_data.iter().flat_map(|(e, rows)| {
            rows.iter().map(move |r| {
                vec![
                    e.clone(),
                    r.steps.to_string(),
                    f(r.noise),
                    f(REACH_L1),
                    r.runs.to_string(),
                    r.reached.to_string(),
                    r.first.map_or(String::new(), |s| f(s.mean)),
                    r.first.map_or(String::new(), |s| f(s.low())),
                    r.first.map_or(String::new(), |s| f(s.high())),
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
        "{} of {} runs finished (`{}`). Every number below is in a CSV of this folder: \
         `scores.csv` (one row per evaluation run), `table.csv`, `paired.csv`, `aggregate.csv`, \
         `profiles.csv`, `curves.csv`, `infer_l1.csv`, `infer_reach.csv`, `noise.csv`.\n\n\
         Scores: the thinking agent's return (agent 0 unless `thinkers = \"all\"`), averaged over \
         the evaluation societies of a run; statistics are over training seeds. Cells: mean ± 95% \
         Student-t half-width; **bold** the best mean per n; † a Welch t-test against the \
         reference method significant at 5% after Holm's correction across the table.\n",
        data.done,
        data.runs.len(),
        dir.join("runs").display()
    );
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
            let _ = writeln!(md, "Character inference: final L1 (`infer_l1.csv`) and the first iteration with L1 < {REACH_L1} (`infer_reach.csv`):\n\n| T | noise | final L1 (mean ± 95%) | runs | reached L1 < {REACH_L1} | first iteration (mean ± 95%) |\n|---|---|---|---|---|---|");
            let reach_rows = &reach_data
                .iter()
                .find(|(x, _)| x == e)
                .expect("reach per experiment")
                .1;
            for (t, x, pts) in l1 {
                if let Some((_, p, n)) = pts.last() {
                    let r = reach_rows.iter().find(|r| r.steps == *t && r.noise == *x);
                    let first = r
                        .and_then(|r| r.first)
                        .map_or("–".to_string(), |s| s.mean_pm(svg::fmt_num));
                    let _ = writeln!(
                        md,
                        "| {t} | {x} | {} | {n} | {}/{n} | {first} |",
                        stats::mean_pm(p.y, p.hi - p.y, *n, svg::fmt_num),
                        r.map_or(0, |r| r.reached)
                    );
                }
            }
            md.push('\n');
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
        if !nz.is_empty() && nz.len() > 1 {
            let _ = writeln!(md, "Noise study (`noise.csv`):\n\n| noise | inference accuracy % | proposed return |\n|---|---|---|");
            for r in nz {
                let a = r.accuracy.map_or("–".into(), |s| s.mean_pm(svg::fmt_num));
                let w = r.reward.map_or("–".into(), |s| s.mean_pm(svg::fmt_num));
                let _ = writeln!(md, "| {} | {a} | {w} |", r.noise);
            }
            md.push('\n');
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
