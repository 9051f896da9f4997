//! The one adapter between suite runs and the runs of [`crate::jobs`] (what `eftb
//! train|eval|infer|diversity` run): it builds their `Args` and calls them in-process. When
//! those change their flags, only this file changes.

use std::path::Path;

use anyhow::Result;

use super::methods::{runs_eft_society, without_learner};
use super::plan::{Job, Run};
use crate::jobs;

fn params(run: &Run) -> Vec<String> {
    run.params.iter().map(|(k, v)| format!("{k}={v}")).collect()
}

/// Run `run` with its outputs in `dir`; the checkpoints it needs are in `runs/<dep>/`.
pub fn execute(run: &Run, dir: &Path, runs: &Path) -> Result<()> {
    // The suite draws one bar over all runs; the commands' own bars would overwrite it.
    jobs::set_quiet(true);
    match &run.job {
        Job::Train { .. } => jobs::train::run(train_args(run, dir)),
        Job::Eval { .. } => jobs::eval::run(eval_args(run, dir, runs)?),
        Job::Infer { .. } => jobs::infer::run(infer_args(run, dir, runs)),
        Job::Diversity { .. } => jobs::diversity::run_in(diversity_args(run, dir, runs)),
    }
}

/// The checkpoint of training run `id` in the runs folder.
fn checkpoint(runs: &Path, id: &str) -> std::path::PathBuf {
    runs.join(id).join("checkpoint.json")
}

/// `eftb train`'s arguments for a training run.
fn train_args(run: &Run, dir: &Path) -> jobs::train::Args {
    let Job::Train {
        algo,
        episodes,
        frames,
        steps,
        space,
        config,
        groups,
        checkpoint_every,
        eval_every,
        eval_episodes,
    } = &run.job
    else {
        unreachable!("train_args of a train run")
    };
    jobs::train::Args {
        env: Some(run.env.clone()),
        params: params(run),
        algo: Some(algo.clone()),
        episodes: *episodes,
        frames: *frames,
        steps: *steps,
        seed: Some(run.seed),
        out: Some(dir.to_path_buf()),
        space: space.clone(),
        groups: *groups,
        config: config.iter().cloned().collect(),
        relabel: None,
        checkpoint_every: *checkpoint_every,
        eval_every: *eval_every,
        eval_episodes: *eval_episodes,
        // A training state left in the folder by an interrupted suite (see
        // `runner::execute_one`): continue from it. `eftb train --resume` refuses a state
        // from another configuration, naming the difference.
        resume: dir
            .join(crate::train_state::FILE)
            .is_file()
            .then(|| dir.to_path_buf()),
    }
}

/// `eftb eval`'s arguments for an evaluation run: an EFT method in the EFT policy's society,
/// `without:<learner>` with that learner's checkpoint as the focal agent, or a baseline's own
/// policy.
pub(crate) fn eval_args(run: &Run, dir: &Path, runs: &Path) -> Result<jobs::eval::Args> {
    let Job::Eval {
        method,
        groups,
        seeds,
        steps,
        observe_steps,
        iterations,
        restarts,
        noise,
        imagination,
        thinkers,
        policy,
        baseline,
        society,
        discrete_likelihood,
    } = &run.job
    else {
        unreachable!("eval_args of an eval run")
    };
    let eft = runs_eft_society(method);
    // `without:<learner>`: the focal agent acts with that learner's policy.
    let without_checkpoint = match without_learner(method) {
        Some(_) => Some(checkpoint(
            runs,
            baseline
                .as_deref()
                .ok_or_else(|| anyhow::anyhow!("`{method}` without the learner's training run"))?,
        )),
        None => None,
    };
    let m = if without_checkpoint.is_some() {
        "without"
    } else {
        method.as_str()
    };
    let (checkpoint, m, groups) = if eft {
        let p = policy
            .as_deref()
            .ok_or_else(|| anyhow::anyhow!("evaluation needs the EFT policy's run"))?;
        (checkpoint(runs, p), m, Some(*groups))
    } else {
        let b = baseline
            .as_deref()
            .ok_or_else(|| anyhow::anyhow!("baseline `{method}` without a training run"))?;
        // The baseline's own training society (it was trained with --groups n), or,
        // trained on the character space, the society of this evaluation.
        (checkpoint(runs, b), "policy", *society)
    };
    Ok(jobs::eval::Args {
        checkpoint,
        env: run.env.clone(),
        params: params(run),
        method: jobs::eval::EvalMethod::parse(m).map_err(anyhow::Error::msg)?,
        groups,
        seeds: *seeds,
        out: dir.join("eval.csv"),
        seed: run.seed,
        steps: *steps,
        thinkers: match thinkers.as_str() {
            "all" => crate::eft::think::Thinkers::All,
            _ => crate::eft::think::Thinkers::One,
        },
        // 0: not used by this method (see plan.rs); eftb eval wants >= 1.
        observe_steps: (*observe_steps).max(1),
        iterations: (*iterations).max(1),
        restarts: (*restarts).max(1),
        noise: *noise as f32,
        imagination: imagination.clone(),
        likelihood: "default".into(),
        discrete_likelihood: discrete_likelihood.clone().unwrap_or_else(|| "auto".into()),
        without_checkpoint,
    })
}

/// `eftb infer`'s arguments for an inference run.
fn infer_args(run: &Run, dir: &Path, runs: &Path) -> jobs::infer::Args {
    let Job::Infer {
        character,
        steps,
        iterations,
        noise,
        agent,
        policy,
        space,
        likelihood,
        discrete_likelihood,
        ..
    } = &run.job
    else {
        unreachable!("infer_args of an infer run")
    };
    jobs::infer::Args {
        checkpoint: checkpoint(runs, policy),
        env: run.env.clone(),
        params: params(run),
        character: character
            .iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(","),
        steps: *steps,
        iterations: *iterations,
        noise: *noise as f32,
        seed: run.seed,
        out: dir.join("infer.csv"),
        agent: agent.map(|a| a as usize),
        lr: 1e-2,
        sigma: 0.4,
        discrete_weight: 1.0,
        restarts: 1,
        space: space.clone(),
        likelihood: likelihood.clone().unwrap_or_else(|| "default".into()),
        discrete_likelihood: discrete_likelihood.clone().unwrap_or_else(|| "auto".into()),
        converge_l1: crate::eft::infer::CONVERGE_L1,
    }
}

/// `eftb diversity`'s arguments for a diversity run.
fn diversity_args(run: &Run, dir: &Path, runs: &Path) -> jobs::diversity::Args {
    let Job::Diversity {
        characters,
        placements,
        steps,
        policy,
    } = &run.job
    else {
        unreachable!("diversity_args of a diversity run")
    };
    jobs::diversity::Args {
        checkpoint: checkpoint(runs, policy),
        env: run.env.clone(),
        params: params(run),
        characters: characters.clone(),
        placements: *placements,
        steps: *steps,
        seed: run.seed,
        out: dir.to_path_buf(),
    }
}
