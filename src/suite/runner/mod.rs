//! Running a suite: `J` workers over the runs, each run built in a staging folder and moved into
//! `DIR/runs/<run-id>/` in one rename once it has finished (or failed), so a `kill -9` at any
//! moment loses no finished run and never leaves a partial folder that counts as finished.
//!
//! The state of a run is read from the file system ([`super::records`]): `runs/<id>/done.json`
//! with the run's chained fingerprint means finished, `runs/<id>/error.json` failed, anything else
//! pending.
//! `DIR/manifest.json` and `DIR/manifest.csv` list every run and its state; they are rewritten
//! after every change and rebuilt from the folders at each start.
//!
//! The workers that take the runs in dependency order are in `workers.rs`.

mod workers;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::file::Suite;
use super::job;
use super::plan::{self, Run};
use super::records::chained;
pub use super::records::{
    check_records, load_plan, plan_diff, runs_dir, state_on_disk, Done, Failure, PlanFile, Records,
    RunRecord, State,
};
use super::shard;
use crate::io::{write_atomic, write_csv_atomic};
use workers::run_all;

/// How `eftb suite run` runs a suite (its flags).
#[derive(Clone, Debug)]
pub struct Options {
    /// Worker threads running runs at once (`--jobs`).
    pub jobs: usize,
    /// `--shard i/N`: only shard i (0-based) of N, whole (experiment, seed) families; `None`: every run.
    pub shard: Option<(usize, usize)>,
    /// List the runs with their state and cost instead of running them.
    pub dry_run: bool,
    /// Run a suite that differs from the folder's plan, moving outdated finished runs to `DIR/stale/`.
    pub force: bool,
    /// Hide the progress bar and the per-run lines.
    pub quiet: bool,
}

/// One manifest row.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Entry {
    /// The run's id (`manifest.csv` column `id`).
    pub id: String,
    /// `train`, `eval`, `infer` or `diversity`.
    pub kind: String,
    /// The experiment the run belongs to.
    pub experiment: String,
    /// The training seed the run belongs to.
    pub seed: u64,
    /// Its state now; the CSV writes its lower-case name.
    pub state: State,
    /// Ids of the runs it waits on; the CSV joins them with spaces.
    pub deps: Vec<String>,
    /// Estimated cost in environment steps.
    pub cost: u64,
    /// Wall-clock seconds of the finished run (CSV: 3 decimals); `None` (empty) until done.
    pub wall_s: Option<f64>,
    /// The failure's message for a failed or blocked run, else `None` (empty).
    pub error: Option<String>,
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(v)?;
    write_atomic(path, |w| Ok(w.write_all(text.as_bytes())?))
}

/// Write `DIR/manifest.json` and `DIR/manifest.csv`.
pub fn write_manifest(out: &Path, entries: &[Entry]) -> Result<()> {
    write_json(&out.join("manifest.json"), &entries)?;
    let header: Vec<String> = [
        "id",
        "kind",
        "experiment",
        "seed",
        "state",
        "deps",
        "cost",
        "wall_s",
        "error",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rows = entries.iter().map(|e| {
        vec![
            e.id.clone(),
            e.kind.clone(),
            e.experiment.clone(),
            e.seed.to_string(),
            e.state.name().to_string(),
            e.deps.join(" "),
            e.cost.to_string(),
            e.wall_s.map_or(String::new(), |w| format!("{w:.3}")),
            e.error.clone().unwrap_or_default(),
        ]
    });
    write_csv_atomic(&out.join("manifest.csv"), &header, rows)
}

fn entry(run: &Run, state: State, wall_s: Option<f64>, error: Option<String>) -> Entry {
    Entry {
        id: run.id.clone(),
        kind: run.kind().to_string(),
        experiment: run.experiment.clone(),
        seed: run.seed,
        state,
        deps: run.deps.clone(),
        cost: run.cost,
        wall_s,
        error,
    }
}

/// What a suite run ended with.
#[derive(Clone, Debug, Default)]
pub struct Outcome {
    /// Runs finished at the end, skipped ones included.
    pub done: usize,
    /// Runs that failed.
    pub failed: usize,
    /// Runs not started because a dependency failed.
    pub blocked: usize,
    /// Runs that were already finished at the start.
    pub skipped: usize,
    /// Runs finished in this invocation (`done - skipped`).
    pub ran: usize,
}

/// Check that `out` can be written (creating it), without touching anything in it.
pub fn check_writable(out: &Path) -> Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("output folder {}: cannot create it", out.display()))?;
    let probe = out.join(format!(".eftb-write-test-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .with_context(|| format!("output folder {}: not writable", out.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Whether any run folder exists under `out` (a started suite).
fn has_runs(out: &Path) -> bool {
    std::fs::read_dir(runs_dir(out))
        .map(|d| {
            d.flatten()
                .any(|e| !e.file_name().to_string_lossy().starts_with('.'))
        })
        .unwrap_or(false)
}

/// What runs one job: `(run, its staging folder, the runs folder)`.
pub type Executor = dyn Fn(&Run, &Path, &Path) -> Result<()> + Sync;

/// Run (or with `dry_run`, list) the suite into `out`.
pub fn run_suite(suite: &Suite, out: &Path, opts: &Options) -> Result<Outcome> {
    run_suite_with(suite, out, opts, &job::execute)
}

/// [`run_suite`] with another executor (tests inject failures through it).
pub fn run_suite_with(
    suite: &Suite,
    out: &Path,
    opts: &Options,
    exec: &Executor,
) -> Result<Outcome> {
    let all = plan::expand(suite);
    let runs = match opts.shard {
        Some((i, n)) => shard::shard(&all, i, n),
        None => all.clone(),
    };
    check_unchanged(suite, out, &all, opts)?;
    let fps = plan::fingerprints(&all);
    if opts.dry_run {
        print_dry_run(out, &runs, &fps);
        return Ok(Outcome::default());
    }
    prepare_folder(suite, out, &all)?;
    let states: Vec<(State, Option<f64>, Option<String>)> =
        runs.iter().map(|r| state_on_disk(out, r, &fps)).collect();
    move_stale(out, &runs, &fps)?;
    let mut outcome = Outcome::default();
    let entries: Vec<Entry> = runs
        .iter()
        .zip(&states)
        .map(|(r, (s, w, e))| {
            let s = if *s == State::Done {
                outcome.skipped += 1;
                State::Done
            } else {
                State::Pending
            };
            entry(r, s, *w, e.clone())
        })
        .collect();
    write_manifest(out, &entries)?;
    let entries = run_all(out, &runs, &fps, entries, opts, exec)?;
    for e in &entries {
        match e.state {
            State::Done => outcome.done += 1,
            State::Failed => outcome.failed += 1,
            State::Blocked => outcome.blocked += 1,
            State::Pending => {}
        }
    }
    outcome.ran = outcome.done - outcome.skipped;
    Ok(outcome)
}

/// A changed suite under a started folder: refused, naming the runs, unless `--force`.
fn check_unchanged(suite: &Suite, out: &Path, all: &[Run], opts: &Options) -> Result<()> {
    if let Some(old) = load_plan(out)? {
        let diff = plan_diff(&old.runs, all);
        if !diff.is_empty() && has_runs(out) && !opts.force {
            let shown: Vec<&str> = diff.iter().take(20).map(String::as_str).collect();
            bail!(
                "{} holds a suite whose runs differ from {} ({} runs differ: {}{}); use another --out, or --force to rerun the changed runs",
                out.display(),
                suite.path.display(),
                diff.len(),
                shown.join(", "),
                if diff.len() > shown.len() { ", ..." } else { "" }
            );
        }
    }
    Ok(())
}

/// The output folder made ready: writable, `runs/` without the staging folders of runs killed
/// mid-way (they never count), `suite.toml` and `plan.json` written.
fn prepare_folder(suite: &Suite, out: &Path, all: &[Run]) -> Result<()> {
    check_writable(out)?;
    let rdir = runs_dir(out);
    std::fs::create_dir_all(&rdir).with_context(|| format!("creating {}", rdir.display()))?;
    for e in std::fs::read_dir(&rdir)?.flatten() {
        if e.file_name()
            .to_string_lossy()
            .starts_with(super::records::STAGING_PREFIX)
        {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    write_atomic(&out.join("suite.toml"), |w| {
        Ok(w.write_all(suite.text.as_bytes())?)
    })?;
    write_json(
        &out.join("plan.json"),
        &PlanFile {
            suite: suite.name().to_string(),
            suite_file: suite.path.display().to_string(),
            runs: all.to_vec(),
        },
    )
}

/// Under `--force`, a finished run whose configuration or inputs changed is moved aside to
/// `stale/`, not deleted.
fn move_stale(out: &Path, runs: &[Run], fps: &BTreeMap<String, String>) -> Result<()> {
    let rdir = runs_dir(out);
    for r in runs {
        let d = rdir.join(&r.id);
        if d.join("done.json").exists() && state_on_disk(out, r, fps).0 != State::Done {
            let stale = out.join("stale");
            std::fs::create_dir_all(&stale)?;
            let dest = stale.join(format!("{}-{}", r.id, std::process::id()));
            std::fs::rename(&d, &dest)
                .with_context(|| format!("moving the outdated {} aside", d.display()))?;
        }
    }
    Ok(())
}

/// The folder a training run that checkpoints (`train.checkpoint_every`) is built in: it
/// survives an interruption (the start of a suite removes only `.staging-*` folders), and the
/// next start continues the run from the training state in it.
pub fn partial_dir(out: &Path, run: &Run) -> PathBuf {
    runs_dir(out).join(format!("{}{}", super::records::PARTIAL_PREFIX, run.id))
}

/// Run one job in a staging folder and move the folder into place, finished or failed.
///
/// A training run that checkpoints is built in [`partial_dir`] instead. A state left there by
/// an interrupted start is continued (`eftb train --resume`) when its `run.json` has this
/// run's fingerprint, or when it has no `run.json` at all: a run trained with `eftb train
/// --checkpoint-every` and copied there by hand, which `--resume` checks against the run's
/// flags, refusing any difference. A state of another configuration is discarded.
fn execute_one(
    out: &Path,
    run: &Run,
    fps: &BTreeMap<String, String>,
    exec: &Executor,
) -> Result<()> {
    let rdir = runs_dir(out);
    let fingerprint = chained(run, fps).to_string();
    let stage = if run.checkpoint_every().is_some() {
        let dir = partial_dir(out, run);
        let record = std::fs::read_to_string(dir.join("run.json"))
            .ok()
            .map(|t| serde_json::from_str::<RunRecord>(&t).ok());
        let same = match record {
            None => true,
            Some(r) => r.is_some_and(|r| r.fingerprint == fingerprint),
        };
        if !same {
            let _ = std::fs::remove_dir_all(&dir);
        }
        dir
    } else {
        let dir = super::records::staging_dir(&rdir, &run.id);
        let _ = std::fs::remove_dir_all(&dir);
        dir
    };
    std::fs::create_dir_all(&stage).with_context(|| format!("creating {}", stage.display()))?;
    let resumed_at = stage.join(crate::train_state::FILE).is_file().then(|| {
        std::fs::read_to_string(stage.join("train.csv"))
            .map_or(0, |t| t.lines().count().saturating_sub(1) as u64)
    });
    let commit = crate::checkpoint::build_commit().to_string();
    write_json(
        &stage.join("run.json"),
        &RunRecord {
            run: run.clone(),
            fingerprint: fingerprint.clone(),
            commit: commit.clone(),
            outputs: super::plan::outputs(&run.job)
                .iter()
                .map(|s| s.to_string())
                .collect(),
        },
    )?;
    let t0 = Instant::now();
    let result =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| exec(run, &stage, &rdir)))
            .unwrap_or_else(|p| {
                let what = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                Err(anyhow::anyhow!("panicked: {what}"))
            });
    let result = result.and_then(|()| {
        for f in super::plan::outputs(&run.job) {
            if !stage.join(f).is_file() {
                bail!("the run finished without writing {f}");
            }
        }
        Ok(())
    });
    // The training state is for resuming; a settled run does not need it (the paper's replay
    // buffer makes it gigabytes).
    let _ = std::fs::remove_file(stage.join(crate::train_state::FILE));
    match &result {
        Ok(()) => write_json(
            &stage.join("done.json"),
            &Done {
                id: run.id.clone(),
                fingerprint,
                commit,
                wall_s: t0.elapsed().as_secs_f64(),
                resumed_at,
                inputs: plan::inputs_of(run, fps),
            },
        )?,
        Err(e) => write_json(
            &stage.join("error.json"),
            &Failure {
                id: run.id.clone(),
                fingerprint,
                commit,
                error: format!("{e:#}"),
            },
        )?,
    }
    let dest = rdir.join(&run.id);
    if dest.exists() {
        std::fs::remove_dir_all(&dest)
            .with_context(|| format!("removing the failed {}", dest.display()))?;
    }
    std::fs::rename(&stage, &dest).with_context(|| format!("moving {} into place", run.id))?;
    result
}

fn print_dry_run(out: &Path, runs: &[Run], fps: &BTreeMap<String, String>) {
    println!(
        "{:<52} {:>6} {:>8} {:>12}  deps",
        "run", "kind", "state", "frames"
    );
    let mut by_kind: BTreeMap<&str, (usize, u64)> = BTreeMap::new();
    let mut todo = (0usize, 0u64);
    for r in runs {
        let (s, _, _) = state_on_disk(out, r, fps);
        println!(
            "{:<52} {:>6} {:>8} {:>12}  {}",
            r.id,
            r.kind(),
            s.name(),
            r.cost,
            r.deps.join(" ")
        );
        let k = by_kind.entry(r.kind()).or_default();
        k.0 += 1;
        k.1 += r.cost;
        if s != State::Done {
            todo.0 += 1;
            todo.1 += r.cost;
        }
    }
    for (k, (n, c)) in by_kind {
        println!("{k}: {}, {c} frames", crate::jobs::count(n, "run"));
    }
    println!(
        "{}, {} to run ({} frames; cost is environment steps: training episodes x steps, evaluation seeds x (episode + observation) steps, inference trajectory steps)",
        crate::jobs::count(runs.len(), "run"),
        todo.0,
        todo.1
    );
}
