//! The records a suite folder keeps of its runs, and what they say: `runs/<id>/done.json`
//! ([`Done`], with the run's chained fingerprint and its inputs'), `error.json` ([`Failure`]),
//! `run.json` ([`RunRecord`]) and `DIR/plan.json` ([`PlanFile`]); a run's [`State`] read from
//! them ([`state_on_disk`]); the check of a folder's records against its plan
//! ([`check_records`]); and the runs two plans disagree on ([`plan_diff`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use super::plan::{self, Run};

/// Where a run stands, as its folder's records say ([`state_on_disk`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    /// Not finished: no `done.json` with the run's chained fingerprint and all outputs, and no `error.json`.
    Pending,
    /// `done.json` has the run's chained fingerprint and every output file is there.
    Done,
    /// `error.json` is there: the run ran and failed.
    Failed,
    /// A dependency failed; the run was not started.
    Blocked,
}

impl State {
    /// The lower-case name `manifest.csv` and the dry run print (`pending`, `done`, ...).
    pub fn name(self) -> &'static str {
        match self {
            State::Pending => "pending",
            State::Done => "done",
            State::Failed => "failed",
            State::Blocked => "blocked",
        }
    }
}

/// `runs/<id>/done.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Done {
    /// The run's id (its folder's name).
    pub id: String,
    /// The run's chained fingerprint ([`plan::fingerprints`]) when it finished.
    pub fingerprint: String,
    /// The commit of the binary that ran it.
    pub commit: String,
    /// Wall-clock seconds the run took.
    pub wall_s: f64,
    /// A training run continued from the state an interrupted suite left: the episodes it had
    /// finished then (`wall_s` is this last stretch's time).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_at: Option<u64>,
    /// The chained fingerprints of the runs this one was made from (the training run whose
    /// checkpoint it evaluates, ...), by id; empty for a run without dependencies. A record
    /// written before eftb kept them has none ([`Records::legacy`]).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub inputs: BTreeMap<String, String>,
}

/// `runs/<id>/error.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Failure {
    /// The run's id (its folder's name).
    pub id: String,
    /// The run's chained fingerprint ([`plan::fingerprints`]) when it failed.
    pub fingerprint: String,
    /// The commit of the binary that ran it.
    pub commit: String,
    /// The error with its causes (`{:#}`).
    pub error: String,
}

/// `runs/<id>/run.json`: the resolved configuration.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    /// The run as planned.
    pub run: Run,
    /// The run's chained fingerprint ([`plan::fingerprints`]).
    pub fingerprint: String,
    /// The commit of the binary that ran it.
    pub commit: String,
    /// The files the run leaves in its folder ([`plan::outputs`]), e.g. `checkpoint.json`.
    pub outputs: Vec<String>,
}

/// `DIR/plan.json`: the runs of the whole suite (all shards) and the suite file's path.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PlanFile {
    /// The suite's name.
    pub suite: String,
    /// The suite file's path as given to `eftb suite run`.
    pub suite_file: String,
    /// Every run of every shard, in expansion order.
    pub runs: Vec<Run>,
}

/// The prefixes of the folder a run is built in before it is renamed to `runs/<id>/`
/// (`.staging-<id>-<pid>`; [`staging_dir`]) and of the folder a checkpointing training run is
/// built in (`.partial-<id>`), which survives an interruption; defined beside the progress
/// lines that hide them.
pub use crate::jobs::{PARTIAL_PREFIX, STAGING_PREFIX};

/// `runs/.staging-<id>-<pid>`: where this process builds run `id`.
pub fn staging_dir(runs: &Path, id: &str) -> PathBuf {
    runs.join(format!("{STAGING_PREFIX}{id}-{}", std::process::id()))
}

/// `DIR/runs/`: one folder per run, named by its id.
pub fn runs_dir(out: &Path) -> PathBuf {
    out.join("runs")
}

/// The chained fingerprint of `run` in `fingerprints` ([`plan::fingerprints`]).
pub(crate) fn chained<'a>(run: &Run, fingerprints: &'a BTreeMap<String, String>) -> &'a str {
    fingerprints
        .get(&run.id)
        .map(String::as_str)
        .expect("every run of the plan has a fingerprint")
}

fn read_done(out: &Path, id: &str) -> Option<Done> {
    let t = std::fs::read_to_string(runs_dir(out).join(id).join("done.json")).ok()?;
    serde_json::from_str::<Done>(&t).ok()
}

/// The state of `run` as the folder says: finished when `done.json` has the run's chained
/// fingerprint (its configuration and its inputs', `fingerprints` from
/// [`plan::fingerprints`]) and every output is there.
pub fn state_on_disk(
    out: &Path,
    run: &Run,
    fingerprints: &BTreeMap<String, String>,
) -> (State, Option<f64>, Option<String>) {
    let d = runs_dir(out).join(&run.id);
    if let Ok(t) = std::fs::read_to_string(d.join("done.json")) {
        if let Ok(done) = serde_json::from_str::<Done>(&t) {
            let complete = super::plan::outputs(&run.job)
                .iter()
                .all(|f| d.join(f).is_file());
            if done.fingerprint == chained(run, fingerprints) && complete {
                return (State::Done, Some(done.wall_s), None);
            }
        }
    }
    if let Ok(t) = std::fs::read_to_string(d.join("error.json")) {
        if let Ok(f) = serde_json::from_str::<Failure>(&t) {
            return (State::Failed, None, Some(f.error));
        }
    }
    (State::Pending, None, None)
}

/// What the records of a folder's finished runs say beside the plan ([`check_records`]).
#[derive(Clone, Debug, Default)]
pub struct Records {
    /// Runs with a `done.json` of another configuration or other inputs than the plan's: they
    /// run again at the next `eftb suite run`.
    pub outdated: Vec<String>,
    /// Runs with dependencies whose `done.json` predates the recording of inputs (eftb before
    /// chained fingerprints): their own configuration matches the plan, their inputs cannot be
    /// checked. `eftb suite run` runs them again.
    pub legacy: Vec<String>,
    /// `run: input` pairs where a run's record names an input fingerprint that the input's own
    /// record no longer has: a result made from another checkpoint than the one in the folder.
    pub disagree: Vec<String>,
}

/// Read every run's `done.json` under `out` against the plan `runs`.
pub fn check_records(out: &Path, runs: &[Run]) -> Records {
    let fps = plan::fingerprints(runs);
    let mut rec = Records::default();
    for run in runs {
        let Some(done) = read_done(out, &run.id) else {
            continue;
        };
        if done.fingerprint == chained(run, &fps) {
            continue;
        }
        let d = runs_dir(out).join(&run.id);
        let complete = super::plan::outputs(&run.job)
            .iter()
            .all(|f| d.join(f).is_file());
        if done.inputs.is_empty()
            && !run.deps.is_empty()
            && done.fingerprint == run.fingerprint()
            && complete
        {
            rec.legacy.push(run.id.clone());
            continue;
        }
        rec.outdated.push(run.id.clone());
        for (dep, f) in &done.inputs {
            let now = read_done(out, dep).map(|d| d.fingerprint);
            if now.as_deref().is_some_and(|n| n != f) {
                rec.disagree.push(format!(
                    "{} (made from {dep} at {f}; {dep} is now {})",
                    run.id,
                    now.unwrap_or_default()
                ));
            }
        }
    }
    rec
}

/// The runs whose configuration, or an input's, differs between two plans: changed, added or
/// removed first, then those whose own configuration is the same but an input (a training run
/// they evaluate) changed.
pub fn plan_diff(old: &[Run], new: &[Run]) -> Vec<String> {
    let o = plan::fingerprints(old);
    let n = plan::fingerprints(new);
    let own_old: BTreeMap<&str, String> = old
        .iter()
        .map(|r| (r.id.as_str(), r.fingerprint()))
        .collect();
    let mut out = Vec::new();
    let mut downstream = Vec::new();
    for r in new {
        let id = r.id.as_str();
        match (o.get(id), own_old.get(id)) {
            (Some(g), _) if *g == n[id] => {}
            (Some(_), Some(own)) if *own == r.fingerprint() => {
                downstream.push(format!("{id} (input changed)"))
            }
            (Some(_), _) => out.push(format!("{id} (changed)")),
            (None, _) => out.push(format!("{id} (added)")),
        }
    }
    for id in o.keys() {
        if !n.contains_key(id) {
            out.push(format!("{id} (removed)"));
        }
    }
    out.extend(downstream);
    out
}

/// Load a folder's plan, if it has one.
pub fn load_plan(out: &Path) -> Result<Option<PlanFile>> {
    let p = out.join("plan.json");
    if !p.exists() {
        return Ok(None);
    }
    let t = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
    Ok(Some(serde_json::from_str(&t).with_context(|| {
        format!("{}: not a suite plan", p.display())
    })?))
}
