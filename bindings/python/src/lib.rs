//! `eftb._eftb`: the native half of the `eftb` Python package.
//!
//! Two classes and a few functions; the Python half (`python/eftb/`) builds the PettingZoo and
//! gymnasium objects on top of them.
//!
//! * [`core::Core`] is one environment. Its `step_parallel` takes PettingZoo's action dict and
//!   returns PettingZoo's five dicts, built here in one call (no per-agent Python loop).
//! * [`vec::VecEnvCore`] is `num_envs` copies stepped together on rayon threads with the GIL
//!   released, NumPy arrays in and out, auto-reset.
//!
//! Errors: every [`eftb_api::EnvError`] becomes one of the exception classes of `eftb.errors`
//! (all subclasses of `eftb.EnvError`, and of `ValueError` / `KeyError` / `RuntimeError` where
//! that is what Python code expects), with the agent's name in the message.

#![warn(missing_docs)]

mod core;
mod errors;
mod vec;

use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use eftb_api::{Params, Scenario};

/// The scenario registry of the harness, minus the Python bridge (never compiled in here).
pub fn scenarios() -> Vec<Scenario> {
    eftb::registry::scenarios()
}

/// Find a scenario by id, as `eftb::registry::find` does.
pub fn find(id: &str) -> Result<Scenario, eftb_api::EnvError> {
    eftb::registry::find(id)
}

/// Build an environment from an id and string parameters.
pub fn build(id: &str, params: &Params) -> Result<Box<dyn eftb_api::Env>, eftb_api::EnvError> {
    find(id)?.build(params)
}

/// `list_envs() -> list[dict]`: every environment id with its description and parameters
/// (`name`, `default`, `allowed`, `description`).
#[pyfunction]
fn list_envs<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for s in scenarios() {
        let d = PyDict::new(py);
        d.set_item("id", &s.id)?;
        d.set_item("description", &s.description)?;
        let params = PyList::empty(py);
        for p in &s.params {
            let pd = PyDict::new(py);
            pd.set_item("name", &p.name)?;
            pd.set_item("default", &p.default)?;
            pd.set_item("allowed", &p.allowed)?;
            pd.set_item("description", &p.description)?;
            params.append(pd)?;
        }
        d.set_item("params", params)?;
        out.append(d)?;
    }
    Ok(out)
}

/// `spec_json(env_id, params) -> str`: the environment's spec (agents, spaces, reward
/// components, parameters) as JSON, without keeping the environment.
#[pyfunction]
fn spec_json(py: Python<'_>, env_id: &str, params: Params) -> PyResult<String> {
    let env = build(env_id, &params).map_err(|e| errors::to_py(py, &e, None))?;
    serde_json::to_string(env.spec()).map_err(|e| errors::backend(py, &e.to_string()))
}

/// `episode_seed(seed, copy, episode) -> int`: the seed `VecEnv` resets copy `copy`'s
/// `episode`-th episode (0-based) from, so a copy's run can be replayed in `parallel_env`.
#[pyfunction]
fn episode_seed(seed: u64, copy: u64, episode: u64) -> u64 {
    vec::episode_seed(seed, copy, episode)
}

#[pymodule]
fn _eftb(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(list_envs, m)?)?;
    m.add_function(wrap_pyfunction!(spec_json, m)?)?;
    m.add_function(wrap_pyfunction!(episode_seed, m)?)?;
    m.add_class::<core::Core>()?;
    m.add_class::<vec::VecEnvCore>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
