//! # eftb-python: Python environments as EFT-Bench backends
//!
//! With the cargo feature `python`, any PettingZoo ParallelEnv (`pz/<module>`, e.g.
//! `pz/mpe2.simple_spread_v3`) and highway-env's multi-agent configurations
//! (`highway/<gymnasium id>`, e.g. `highway/highway-fast-v0`) become ordinary [`eftb_api::Env`]s
//! through an embedded CPython (pyo3). See `envs/python/README.md` for setup and the mapping.
//!
//! Without the feature only the pure-Rust parts are built (id parsing, `--param` values,
//! venv discovery), so the workspace builds and tests with no Python at all.

#![warn(missing_docs)]

pub mod documented;
pub mod id;
pub mod value;
pub mod venv;

#[cfg(feature = "python")]
mod backend;
#[cfg(feature = "python")]
mod known;
#[cfg(feature = "python")]
mod make;
#[cfg(feature = "python")]
mod runtime;
#[cfg(feature = "python")]
pub mod sumo;
#[cfg(feature = "python")]
mod transfer;

pub use id::{is_python_id, parse_id, PyEnvId};

#[cfg(feature = "python")]
pub use backend::PyEnv;
/// The bridge scenarios `eftb envs` lists: PettingZoo and highway-env's, then SUMO's.
#[cfg(feature = "python")]
pub fn scenarios() -> Vec<eftb_api::Scenario> {
    let mut v = known::scenarios();
    v.extend(sumo::scenarios());
    v
}
#[cfg(feature = "python")]
pub use make::BRIDGE_PARAMS;
/// The pyo3 this crate uses (for [`PyEnv::with_python_env`] callers).
#[cfg(feature = "python")]
pub use pyo3;
#[cfg(feature = "python")]
pub use runtime::add_python_path;

/// Build the bridge environment `id` (`pz/...` or `highway/...`) with `--param` values.
///
/// Parameters go to the environment's constructor (PettingZoo) or its config (highway-env), with
/// values parsed as Python literals ([`value::parse_value`]); keys it does not take are refused
/// with [`eftb_api::EnvError::UnknownParameter`]. `bridge.max_steps` and `bridge.gamma` are the
/// bridge's own.
#[cfg(feature = "python")]
pub fn make(
    id: &str,
    params: &eftb_api::Params,
) -> Result<Box<dyn eftb_api::Env>, eftb_api::EnvError> {
    if id.starts_with(id::SUMO_PREFIX) {
        return Ok(Box::new(sumo::build(id, params)?));
    }
    Ok(Box::new(make::build(id, params)?))
}

/// Build `sumo/ring`, `sumo/ring-humans` or `sumo/ring-single` as the concrete type (vehicle
/// states, termination reasons, the crash hooks of the tests).
#[cfg(feature = "python")]
pub fn make_sumo(id: &str, params: &eftb_api::Params) -> Result<sumo::SumoEnv, eftb_api::EnvError> {
    sumo::build(id, params)
}

/// [`make`], returning the concrete type (for [`PyEnv::native_rewards`] and friends).
#[cfg(feature = "python")]
pub fn make_py(id: &str, params: &eftb_api::Params) -> Result<PyEnv, eftb_api::EnvError> {
    make::build(id, params)
}
