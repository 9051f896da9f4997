//! Every environment the harness can build, by id (`backend/scenario`).
//!
//! Adding a backend: give its crate a `pub fn scenarios() -> Vec<eftb_api::Scenario>` and add one
//! line to [`scenarios`].

use eftb_api::{Env, EnvError, Params, Scenario};

/// All built-in scenarios, in the order `eftb envs` lists them.
pub fn scenarios() -> Vec<Scenario> {
    let mut all = Vec::new();
    all.extend(eftb_api::toy::scenarios());
    all.extend(eftb_mpe::scenarios());
    all.extend(eftb_driving::scenarios());
    all
}

/// Find a scenario by id.
pub fn find(id: &str) -> Result<Scenario, EnvError> {
    let all = scenarios();
    let known = all
        .iter()
        .map(|s| s.id.clone())
        .collect::<Vec<_>>()
        .join(", ");
    all.into_iter()
        .find(|s| s.id == id)
        .ok_or_else(|| EnvError::UnknownEnv {
            name: id.to_string(),
            known,
        })
}

/// Build the environment `id` with user parameters (unknown keys are refused).
pub fn make(id: &str, params: &Params) -> Result<Box<dyn Env>, EnvError> {
    find(id)?.build(params)
}
