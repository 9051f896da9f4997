//! Rust errors as the exception classes of `eftb.errors` (defined in Python so that they can
//! subclass both `eftb.EnvError` and the builtin Python code expects: `ValueError`, `KeyError`).

use eftb_api::{EnvError, EnvSpec};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;

/// The `eftb.errors` class a contract error is raised as.
fn class_of(e: &EnvError) -> &'static str {
    match e {
        EnvError::ActionCount { .. }
        | EnvError::ActionLength { .. }
        | EnvError::NonFinite { .. }
        | EnvError::OutOfRange { .. }
        | EnvError::DiscreteOutOfRange { .. }
        | EnvError::MissingDiscrete { .. }
        | EnvError::UnexpectedDiscrete { .. }
        | EnvError::MaskedAction { .. } => "ActionError",
        EnvError::EpisodeFinished => "EpisodeFinishedError",
        EnvError::NotReset => "NotResetError",
        EnvError::UnknownParameter { .. } => "UnknownParameterError",
        EnvError::InvalidParameter { .. } => "InvalidParameterError",
        EnvError::InvalidState { .. } => "StateError",
        EnvError::UnknownEnv { .. } => "UnknownEnvError",
        _ => "EnvError",
    }
}

/// The agent index and action field an error is about, if any.
fn agent_field(e: &EnvError) -> Option<(usize, &'static str)> {
    match e {
        EnvError::ActionLength { agent, .. }
        | EnvError::NonFinite { agent, .. }
        | EnvError::OutOfRange { agent, .. } => Some((*agent, "continuous")),
        EnvError::DiscreteOutOfRange { agent, .. }
        | EnvError::MissingDiscrete { agent, .. }
        | EnvError::UnexpectedDiscrete { agent, .. }
        | EnvError::MaskedAction { agent, .. } => Some((*agent, "discrete")),
        _ => None,
    }
}

/// The message, with the agent's name and the action field in front when the error is about
/// one agent's action.
pub fn message(e: &EnvError, spec: Option<&EnvSpec>) -> String {
    match (agent_field(e), spec) {
        (Some((i, field)), Some(spec)) => {
            let name = spec.agents.get(i).map_or("?", |a| a.name.as_str());
            format!("agent '{name}', field '{field}': {e}")
        }
        _ => e.to_string(),
    }
}

/// An instance of `eftb.errors.<class>` carrying `msg`.
pub fn raise(py: Python<'_>, class: &str, msg: String) -> PyErr {
    let made = py
        .import("eftb.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1((msg.clone(),)));
    match made {
        Ok(value) => PyErr::from_value(value),
        Err(_) => PyRuntimeError::new_err(msg),
    }
}

/// A contract error as a Python exception.
pub fn to_py(py: Python<'_>, e: &EnvError, spec: Option<&EnvSpec>) -> PyErr {
    raise(py, class_of(e), message(e, spec))
}

/// A contract error as a Python exception, its message after `prefix`.
pub fn to_py_prefixed(py: Python<'_>, e: &EnvError, spec: Option<&EnvSpec>, prefix: &str) -> PyErr {
    raise(py, class_of(e), format!("{prefix}{}", message(e, spec)))
}

/// `eftb.ActionError(msg)`: a malformed action (shape, dtype, missing agent).
pub fn action(py: Python<'_>, msg: String) -> PyErr {
    raise(py, "ActionError", msg)
}

/// `eftb.EnvError(msg)`: anything else.
pub fn backend(py: Python<'_>, msg: &str) -> PyErr {
    raise(py, "EnvError", msg.to_string())
}
