//! The one adapter between suite runs and the `eftb train|eval|infer` commands: it builds their
//! `Args` and calls them in-process. When those commands change their flags, only this file
//! changes.

use std::path::Path;

use anyhow::Result;
use eftb_api::{EnvSpec, Params};
use eftb_baselines::registry;

use super::plan::{Job, Run};
use crate::cli;

/// The multi-character policy's learner name.
pub const EFT_LEARNER: &str = "eft";

/// `eftb train`'s default number of episodes when neither episodes nor frames are given.
pub const DEFAULT_EPISODES: u64 = 100;

/// The EFT methods `eftb eval --method` takes.
pub const EFT_METHODS: &[&str] = &["proposed", "fce", "without", "oracle"];

/// The prefix of the paper's "without EFT" comparison with another learner as the focal agent:
/// `without:td3` evaluates `eftb eval --method without --without-checkpoint <td3's run>`, the
/// focal agent acting with plain TD3's policy among the EFT-policy society.
pub const WITHOUT_PREFIX: &str = "without:";

/// The learner of a `without:<learner>` method, if `method` is one.
pub fn without_learner(method: &str) -> Option<&str> {
    method.strip_prefix(WITHOUT_PREFIX)
}

/// Whether `method` runs with the EFT policy's society (an EFT method or `without:<learner>`).
pub fn runs_eft_society(method: &str) -> bool {
    EFT_METHODS.contains(&method) || without_learner(method).is_some()
}

/// The part of a run id that names the method (`without:td3` -> `without-td3`).
pub fn method_id(method: &str) -> String {
    method.replace(':', "-")
}

/// The learners `eftb train --algo` takes (the registry, `eftb algos`).
pub fn learners() -> Vec<&'static str> {
    registry::algos().iter().map(|e| e.name).collect()
}

/// Whether `algo` can train on `spec` (a short reason when not).
pub fn check_learner(algo: &str, spec: &EnvSpec) -> Result<(), String> {
    let entry = registry::find(algo).map_err(|_| {
        format!(
            "unknown learner `{algo}`; allowed: {}",
            learners().join(", ")
        )
    })?;
    entry.check_env(spec).map_err(|e| e.to_string())
}

/// The key of a learner's configuration table that names a preset (`preset = "eftm-td3"`, as
/// `eftb train --config preset=NAME`): its keys come first, the table's other keys override them.
pub const PRESET_KEY: &str = "preset";

/// A learner's configuration table as the one JSON object `eftb train --config` reads, with a
/// `preset` key replaced by the preset's keys (the table's own keys win).
pub fn config_json(algo: &str, table: &toml::Table) -> Result<String, String> {
    let mut table = table.clone();
    let Some(name) = table.remove(PRESET_KEY) else {
        return Ok(super::file::table_json(&table).to_string());
    };
    let name = name.as_str().ok_or_else(|| {
        format!("{PRESET_KEY}: a preset's name as a string (see `eftb algos`), not {name}")
    })?;
    let expanded = crate::presets::expand(name, algo).map_err(|e| e.to_string())?;
    let mut obj: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(&expanded).map_err(|e| format!("preset {name}: {e}"))?;
    if let serde_json::Value::Object(own) = super::file::table_json(&table) {
        obj.extend(own);
    }
    Ok(serde_json::Value::Object(obj).to_string())
}

/// Whether a learner's configuration table is valid for it: known keys, values in range.
pub fn check_config(algo: &str, table: &toml::Table) -> Result<(), String> {
    let entry = registry::find(algo).map_err(|e| e.to_string())?;
    let json = config_json(algo, table)?;
    let no_files = |p: &str| Err(format!("{p}: files are not read from suite files"));
    let cfg = eftb_baselines::config::apply_overrides(
        entry.name,
        &(entry.default_config)(),
        &[json],
        &no_files,
    )
    .map_err(|e| e.to_string())?;
    (entry.check_config)(&cfg)
        .map(|_| ())
        .map_err(|e| e.to_string())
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

/// Whether a learner trains in the evaluation's society (once per n and seed, `--groups n`):
/// every learner that does not take the character as an input (BASELINES.md).
pub fn trains_in_society(algo: &str) -> bool {
    registry::find(algo).is_ok_and(|e| !e.character_conditioned)
}

/// Whether evaluating a baseline needs the EFT policy: no, `eftb eval --method policy` runs the
/// baseline's policy for every agent in the society it was trained in.
pub fn baseline_eval_needs_policy() -> bool {
    false
}

/// The files a finished run of this kind leaves in its folder.
pub fn outputs(job: &Job) -> &'static [&'static str] {
    match job {
        Job::Train { .. } => &["checkpoint.json", "train.csv"],
        Job::Eval { .. } => &["eval.csv"],
        Job::Infer { .. } => &["infer.csv"],
        Job::Diversity { .. } => &["eta2.csv", "swap_regret.csv", "headroom.csv", "summary.md"],
    }
}

fn params(run: &Run) -> Vec<String> {
    run.params.iter().map(|(k, v)| format!("{k}={v}")).collect()
}

/// Run `run` with its outputs in `dir`; the checkpoints it needs are in `runs/<dep>/`.
pub fn execute(run: &Run, dir: &Path, runs: &Path) -> Result<()> {
    // The suite draws one bar over all runs; the commands' own bars would overwrite it.
    cli::set_quiet(true);
    let ck = |id: &str| runs.join(id).join("checkpoint.json");
    match &run.job {
        Job::Train {
            algo,
            episodes,
            frames,
            steps,
            space,
            config,
            groups,
            checkpoint_every,
        } => cli::train::run(cli::train::Args {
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
            // A training state left in the folder by an interrupted suite (see
            // `runner::execute_one`): continue from it. `eftb train --resume` refuses a state
            // from another configuration, naming the difference.
            resume: dir
                .join(crate::train_state::FILE)
                .is_file()
                .then(|| dir.to_path_buf()),
        }),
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
            society,
            discrete_likelihood,
        } => {
            let eft = runs_eft_society(method);
            // `without:<learner>`: the focal agent acts with that learner's policy.
            let without_checkpoint = match without_learner(method) {
                Some(_) => Some(ck(baseline.as_deref().ok_or_else(|| {
                    anyhow::anyhow!("`{method}` without the learner's training run")
                })?)),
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
                (ck(p), m, Some(*groups))
            } else {
                let b = baseline
                    .as_deref()
                    .ok_or_else(|| anyhow::anyhow!("baseline `{method}` without a training run"))?;
                // The baseline's own training society (it was trained with --groups n), or,
                // trained on the character space, the society of this evaluation.
                (ck(b), "policy", *society)
            };
            cli::eval::run(cli::eval::Args {
                checkpoint,
                env: run.env.clone(),
                params: params(run),
                method: cli::eval::EvalMethod::parse(m).map_err(anyhow::Error::msg)?,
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
        Job::Infer {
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
            agent: agent.map(|a| a as usize),
            lr: 1e-2,
            sigma: 0.4,
            discrete_weight: 1.0,
            restarts: 1,
            space: space.clone(),
            likelihood: likelihood.clone().unwrap_or_else(|| "default".into()),
            discrete_likelihood: discrete_likelihood.clone().unwrap_or_else(|| "auto".into()),
            converge_l1: crate::report::CONVERGE_L1,
        }),
        Job::Diversity {
            characters,
            placements,
            steps,
            policy,
        } => cli::diversity::run_in(cli::diversity::Args {
            checkpoint: ck(policy),
            env: run.env.clone(),
            params: params(run),
            characters: characters.clone(),
            placements: *placements,
            steps: *steps,
            seed: run.seed,
            out: dir.to_path_buf(),
        }),
    }
}
