//! The one adapter between suite runs and the `eftb train|eval|infer` commands: it builds their
//! `Args` and calls them in-process. When those commands change their flags, only this file
//! changes.

use std::path::Path;

use anyhow::{bail, Result};
use eftb_api::{EnvSpec, Params};
use eftb_baselines::td3::{Td3, Td3Config};
use eftb_baselines::CharacterSpace;

use super::plan::{Job, Run};
use crate::cli;

/// The multi-character policy's learner name.
pub const EFT_LEARNER: &str = "eft";

/// The EFT methods `eftb eval --method` takes.
pub const EFT_METHODS: &[&str] = &["proposed", "fce", "without", "oracle"];

/// The learners `eftb train --algo` takes today.
pub fn learners() -> Vec<&'static str> {
    vec![EFT_LEARNER, "td3"]
}

/// Whether `algo` can train on `spec` (a short reason when not).
pub fn check_learner(algo: &str, spec: &EnvSpec) -> Result<(), String> {
    if !learners().contains(&algo) {
        return Err(format!(
            "unknown learner `{algo}`; allowed: {}",
            learners().join(", ")
        ));
    }
    let k = spec.n_components();
    let space = CharacterSpace::new_box(vec![0.0; k], vec![1.0; k]).map_err(|e| e.to_string())?;
    let config = Td3Config {
        character_input: algo == EFT_LEARNER,
        ..Td3Config::default()
    };
    Td3::new(spec, space, config, 0)
        .map(|_| ())
        .map_err(|e| format!("`{algo}` cannot act on {}: {e}", spec.id))
}

/// Whether a learner's configuration table is valid for it: known keys, values of the right type.
pub fn check_config(algo: &str, table: &toml::Table) -> Result<(), String> {
    let defaults = serde_json::to_value(Td3Config::default()).map_err(|e| e.to_string())?;
    let allowed: Vec<String> = defaults
        .as_object()
        .map(|o| o.keys().cloned().collect())
        .unwrap_or_default();
    for k in table.keys() {
        if !allowed.contains(k) || k == "character_input" {
            return Err(format!(
                "unknown key `{k}` for `{algo}`; allowed: {}",
                allowed
                    .iter()
                    .filter(|a| *a != "character_input")
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
    }
    let json = super::file::table_json(table);
    let cfg: Td3Config = serde_json::from_value(json).map_err(|e| e.to_string())?;
    cfg.validate().map_err(|e| e.to_string())
}

/// Whether `imagination` is available on the environment.
pub fn check_imagination(imagination: &str, env: &str, params: &Params) -> Result<(), String> {
    match imagination {
        "exact" => Ok(()),
        "kinematic" => crate::eft::kinematic::KinematicImagination::for_driving(env, params)
            .map(|_| ())
            .map_err(|e| format!("kinematic needs a driving scenario: {e}")),
        other => Err(format!("`{other}`: allowed exact, kinematic")),
    }
}

/// Whether a baseline trains in the evaluation's society (once per n and seed). Today's
/// `eftb train` has no society at training, so baselines train once per seed.
pub fn trains_in_society(_algo: &str) -> bool {
    false
}

/// Whether evaluating a baseline needs the EFT policy (today the society's other agents act
/// with it: `eftb eval --method without --without-checkpoint BASELINE`).
pub fn baseline_eval_needs_policy() -> bool {
    true
}

/// The files a finished run of this kind leaves in its folder.
pub fn outputs(job: &Job) -> &'static [&'static str] {
    match job {
        Job::Train { .. } => &["checkpoint.json", "train.csv"],
        Job::Eval { .. } => &["eval.csv"],
        Job::Infer { .. } => &["infer.csv"],
    }
}

fn params(run: &Run) -> Vec<String> {
    run.params.iter().map(|(k, v)| format!("{k}={v}")).collect()
}

/// Run `run` with its outputs in `dir`; the checkpoints it needs are in `runs/<dep>/`.
pub fn execute(run: &Run, dir: &Path, runs: &Path) -> Result<()> {
    let ck = |id: &str| runs.join(id).join("checkpoint.json");
    match &run.job {
        Job::Train {
            algo,
            episodes,
            steps,
            space,
            config,
            groups,
        } => {
            if groups.is_some() {
                bail!("training in a society is not supported by this eftb train");
            }
            let algo = match algo.as_str() {
                "eft" => cli::train::Algo::Eft,
                "td3" => cli::train::Algo::Td3,
                other => bail!("unknown learner `{other}`"),
            };
            cli::train::run(cli::train::Args {
                env: run.env.clone(),
                params: params(run),
                algo,
                episodes: *episodes,
                steps: *steps,
                seed: run.seed,
                out: dir.to_path_buf(),
                space: space.clone(),
                config: config.clone(),
                relabel: None,
                checkpoint_every: 0,
            })
        }
        Job::Eval {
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
        } => {
            let policy = policy
                .as_deref()
                .ok_or_else(|| anyhow::anyhow!("evaluation needs the EFT policy's run"))?;
            let (m, without) = if EFT_METHODS.contains(&method.as_str()) {
                (method.as_str(), None)
            } else {
                let b = baseline
                    .as_deref()
                    .ok_or_else(|| anyhow::anyhow!("baseline `{method}` without a training run"))?;
                ("without", Some(ck(b)))
            };
            cli::eval::run(cli::eval::Args {
                checkpoint: ck(policy),
                env: run.env.clone(),
                params: params(run),
                method: crate::eft::think::Method::parse(m).map_err(anyhow::Error::msg)?,
                groups: *groups,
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
                without_checkpoint: without,
            })
        }
        Job::Infer {
            character,
            steps,
            iterations,
            noise,
            agent,
            policy,
            ..
        } => cli::infer::run(cli::infer::Args {
            checkpoint: ck(policy),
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
            agent: *agent as usize,
            lr: 1e-2,
            sigma: 0.4,
            restarts: 1,
        }),
    }
}
