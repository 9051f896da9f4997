//! The names a suite file uses and the checks on them: the EFT learner and methods, the
//! `without:<learner>` comparison, the learners of the registry, learner configuration
//! tables (with presets), imagination models. Read by the suite file ([`super::file`]), its
//! expansion ([`super::plan`]), the adapter to the commands ([`super::job`]) and the report.

use eftb_api::{EnvSpec, Params};
use eftb_baselines::registry;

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
        return Ok(table_json(&table).to_string());
    };
    let name = name.as_str().ok_or_else(|| {
        format!("{PRESET_KEY}: a preset's name as a string (see `eftb algos`), not {name}")
    })?;
    let expanded = crate::presets::expand(name, algo).map_err(|e| e.to_string())?;
    let mut obj: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(&expanded).map_err(|e| format!("preset {name}: {e}"))?;
    if let serde_json::Value::Object(own) = table_json(&table) {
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

/// A TOML table as JSON (for `--space` / `--config`).
pub fn table_json(t: &toml::Table) -> serde_json::Value {
    serde_json::to_value(t).unwrap_or(serde_json::Value::Null)
}
