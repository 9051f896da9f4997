//! Reading a suite folder: the plan, the run records, and each finished run's CSVs
//! (`train.csv`, `eval.csv`, `infer.csv`, the diversity run's files) into [`Data`], the one
//! input of every output of the report.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::stats;
use crate::suite::plan::{Job, Run};
use crate::suite::runner::{check_records, load_plan, runs_dir, state_on_disk, State};

/// One evaluation run's score.
#[derive(Clone, Debug)]
pub struct Score {
    /// The experiment the run belongs to.
    pub experiment: String,
    /// Its environment id.
    pub env: String,
    /// The evaluated method: an EFT method (`proposed`, ...) or a baseline learner.
    pub method: String,
    /// The society's diversity level n.
    pub n: u64,
    /// Observation-noise level (non-zero only for `proposed`).
    pub noise: f64,
    /// The training seed (the unit of the paired tests).
    pub seed: u64,
    /// Mean return of the thinking agent(s) over the evaluation seeds.
    pub focal: f64,
    /// Mean return of all agents.
    pub all: f64,
    /// The thinking agent's return per evaluation seed.
    pub per_seed: Vec<f64>,
    /// The evaluation run's id.
    pub run: String,
    /// Frames the evaluated policy was trained for.
    pub frames: u64,
}

/// One training run's curve.
#[derive(Clone, Debug)]
pub struct Curve {
    /// The experiment the run belongs to.
    pub experiment: String,
    /// The learner trained (`eft`, `td3`, ...).
    pub learner: String,
    /// The training seed.
    pub seed: u64,
    /// `(episode, frames, mean_return)`.
    pub rows: Vec<(u64, u64, f64)>,
    /// The evaluations during training (`train_eval.csv` of `train.eval_every`; empty without
    /// it): `(episode, frames, mean_return)`.
    pub eval: Vec<(u64, u64, f64)>,
}

/// One inference run's trace.
#[derive(Clone, Debug)]
pub struct Trace {
    /// The experiment the run belongs to.
    pub experiment: String,
    /// Trajectory length T.
    pub steps: u64,
    /// Observation-noise level.
    pub noise: f64,
    /// The training seed.
    pub seed: u64,
    /// Index of the true character in the suite's `infer.characters`.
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

/// Everything read from a suite folder.
#[derive(Clone, Debug, Default)]
pub struct Data {
    /// The suite's name from `plan.json`.
    pub suite: String,
    /// Every run of the plan, finished or not.
    pub runs: Vec<Run>,
    /// Runs read: finished ones, plus legacy records.
    pub done: usize,
    /// Finished runs whose record predates the recording of inputs
    /// ([`crate::suite::runner::Records::legacy`]); counted in `done`.
    pub legacy: usize,
    /// Runs with a record of another configuration or other inputs than the plan's, left out.
    pub outdated: usize,
    /// One per finished evaluation run.
    pub scores: Vec<Score>,
    /// One per finished training run.
    pub curves: Vec<Curve>,
    /// One per finished inference run.
    pub traces: Vec<Trace>,
    /// One per finished diversity run.
    pub diversity: Vec<DiversityRow>,
    /// Experiment -> reference method.
    pub reference: BTreeMap<String, String>,
    /// Experiment -> the L1 at or below which an inference counts as converged
    /// (`infer.converge_l1`; default [`CONVERGE_L1`](super::CONVERGE_L1), the paper's).
    pub converge_l1: BTreeMap<String, f64>,
    /// (experiment, method, n) -> the published return (`[experiment.paper]`).
    pub paper: BTreeMap<(String, String, u64), f64>,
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
    let mut data = Data {
        suite: plan.suite.clone(),
        runs: plan.runs.clone(),
        legacy: records.legacy.len(),
        outdated: records.outdated.len(),
        dirs: vec![dir.to_path_buf()],
        ..Data::default()
    };
    read_suite_keys(dir, &mut data);
    let by_id: BTreeMap<&str, &Run> = plan.runs.iter().map(|r| (r.id.as_str(), r)).collect();
    for run in &plan.runs {
        if state_on_disk(dir, run, &fps).0 != State::Done && !legacy.contains(run.id.as_str()) {
            continue;
        }
        data.done += 1;
        let rd = runs_dir(dir).join(&run.id);
        match &run.job {
            Job::Train { algo, .. } => data.curves.push(load_curve(&rd, run, algo)?),
            Job::Eval { .. } => data.scores.push(load_score(&rd, run, &by_id)?),
            Job::Infer { .. } => data.traces.push(load_trace(&rd, run, &by_id)?),
            Job::Diversity { .. } => data.diversity.push(load_diversity(&rd, run)?),
        }
    }
    Ok(data)
}

/// The keys of the folder's `suite.toml` the report uses: each experiment's reference method
/// (`reference`, else `without`, else its first method), `infer.converge_l1` and the published
/// numbers of `[experiment.paper]`. A missing or
/// unreadable file leaves them unset.
fn read_suite_keys(dir: &Path, data: &mut Data) {
    let Ok(t) = std::fs::read_to_string(dir.join("suite.toml")) else {
        return;
    };
    let Ok(s) = crate::suite::Suite::parse(&dir.join("suite.toml"), &t) else {
        return;
    };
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
        for (m, v) in &e.paper {
            for (n, p) in e.groups.get_ref().iter().zip(v.get_ref()) {
                data.paper
                    .insert((e.name.get_ref().clone(), m.clone(), *n), *p);
            }
        }
    }
}

/// A training run's `train.csv`: `(episode, env_steps, mean_return)` per row, and its
/// `train_eval.csv` where it has one.
fn load_curve(rd: &Path, run: &Run, algo: &str) -> Result<Curve> {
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
    let pe = rd.join(crate::jobs::train::evaluate::FILE);
    let mut eval = Vec::new();
    if pe.is_file() {
        let (h, rows) = read_csv(&pe)?;
        let (ce, cf, cr) = (
            col(&h, "episode", &pe)?,
            col(&h, "frames", &pe)?,
            col(&h, "mean_return", &pe)?,
        );
        for r in rows {
            eval.push((
                num(&r[ce], &pe)? as u64,
                num(&r[cf], &pe)? as u64,
                num(&r[cr], &pe)?,
            ));
        }
    }
    Ok(Curve {
        experiment: run.experiment.clone(),
        learner: algo.to_string(),
        seed: run.seed,
        rows: out,
        eval,
    })
}

/// An evaluation run's `eval.csv`: the thinking agent's return per evaluation society (agent 0,
/// or the mean over all agents with `thinkers = "all"`), and the frames its policy (or the
/// baseline it evaluates) was trained for.
fn load_score(rd: &Path, run: &Run, by_id: &BTreeMap<&str, &Run>) -> Result<Score> {
    let Job::Eval {
        method,
        groups,
        noise,
        thinkers,
        policy,
        baseline,
        ..
    } = &run.job
    else {
        unreachable!("load_score of an evaluation run")
    };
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
    let trained = if baseline.is_some() { baseline } else { policy };
    let frames = trained
        .as_deref()
        .and_then(|i| by_id.get(i))
        .map_or(0, |r| r.cost);
    Ok(Score {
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
    })
}

/// An inference run's `infer.csv`: L1 per iteration and the last estimate, with the boxes of
/// the space it searched (`infer.space`, else its training run's space).
fn load_trace(rd: &Path, run: &Run, by_id: &BTreeMap<&str, &Run>) -> Result<Trace> {
    let Job::Infer {
        steps,
        noise,
        character,
        character_index,
        policy,
        space,
        ..
    } = &run.job
    else {
        unreachable!("load_trace of an inference run")
    };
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
    Ok(Trace {
        experiment: run.experiment.clone(),
        steps: *steps,
        noise: *noise,
        seed: run.seed,
        character: *character_index,
        truth: character.clone(),
        last,
        l1,
        boxes: searched,
    })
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
        acc.paper.extend(data.paper);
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

/// One `eftb diversity` run's headline figures (`[experiment.diversity]`).
#[derive(Clone, Debug)]
pub struct DiversityRow {
    /// The experiment the run belongs to.
    pub experiment: String,
    /// The training seed whose `eft` policy was measured.
    pub seed: u64,
    /// The diversity run's id.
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
