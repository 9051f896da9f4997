//! Building a bridge environment: splitting the bridge's own parameters from the environment's,
//! checking the documented ones ([`crate::documented`]), constructing the Python adapter and
//! reading its agents and spaces into an [`EnvSpec`].
//!
//! The arrow between the two halves of the bridge points one way: this module builds a
//! [`PyEnv`] from the parts [`crate::backend`] defines ([`Handles`], [`Extras`]), and
//! `backend` imports nothing from here.

use eftb_api::{
    Action, ActionSpace, AgentSpec, BoxSpace, DiscreteSpace, EnvError, EnvSpec, Params,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyModule};

use crate::backend::{Extras, Handles, PyEnv};
use crate::id::{parse_id, PyEnvId};
use crate::runtime::{backend_err, bridge, smax_module};
use crate::transfer::to_py;
use crate::value::{parse_value, PyValue};

/// Parameters the bridge itself reads (every other key goes to the environment). A dot cannot
/// occur in a Python keyword argument, so these never collide with a constructor's.
pub const BRIDGE_PARAMS: [&str; 2] = ["bridge.max_steps", "bridge.gamma"];

const DEFAULT_GAMMA_PZ: f64 = 0.95;
const DEFAULT_GAMMA_HIGHWAY: f64 = 0.99;
const DEFAULT_GAMMA_SMAX: f64 = 0.99;

fn get<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?
        .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(key.to_string()))
}

fn read_spec(
    py: Python<'_>,
    id: &str,
    adapter: &Bound<'_, PyAny>,
    gamma: f64,
    extra_params: Vec<(String, String)>,
) -> PyResult<(EnvSpec, Extras)> {
    let _ = py;
    let d = adapter.call_method0("describe")?.cast_into::<PyDict>()?;
    let mut agents = Vec::new();
    let mut nulls = Vec::new();
    for a in get(&d, "agents")?.cast_into::<PyList>()?.iter() {
        let a = a.cast_into::<PyDict>()?;
        let name: String = get(&a, "name")?.extract()?;
        let obs_low: Vec<f32> = get(&a, "obs_low")?.extract()?;
        let obs_high: Vec<f32> = get(&a, "obs_high")?.extract()?;
        let low: Option<Vec<f32>> = get(&a, "low")?.extract()?;
        let high: Option<Vec<f32>> = get(&a, "high")?.extract()?;
        let disc_n: Option<u32> = get(&a, "disc_n")?.extract()?;
        let disc_start: Option<i32> = get(&a, "disc_start")?.extract()?;
        let null_cont: Vec<f32> = get(&a, "null_cont")?.extract()?;
        let null_disc: Option<i32> = get(&a, "null_disc")?.extract()?;
        let action = ActionSpace {
            continuous: match (low, high) {
                (Some(l), Some(h)) => Some(BoxSpace::new(l, h)),
                _ => None,
            },
            discrete: disc_n.map(|n| DiscreteSpace {
                n,
                start: disc_start.unwrap_or(0),
            }),
        };
        let team: String = get(&a, "team")?.extract()?;
        let default_character: Vec<f32> = get(&a, "default_character")?.extract()?;
        agents.push(AgentSpec::new(
            name,
            team,
            BoxSpace::new(obs_low, obs_high),
            action,
            default_character,
        ));
        nulls.push(Action::new(null_cont, null_disc));
    }
    let mut params: Vec<(String, String)> = get(&d, "params")?.extract()?;
    params.extend(extra_params);
    let components: Vec<String> = get(&d, "components")?.extract()?;
    let fixed: Option<String> = get(&d, "fixed")?.extract()?;
    let max_steps: usize = get(&d, "max_steps")?.extract()?;
    let state_dim: Option<usize> = get(&d, "state_dim")?.extract()?;
    let mut spec =
        EnvSpec::new(id, agents, components, max_steps, gamma as f32).with_params(params);
    // The two optional fields as the adapter gives them (`None` when it has neither).
    spec.fixed_reward = fixed;
    spec.global_state_dim = state_dim;
    let metrics: Option<Vec<String>> = match d.get_item("metrics")? {
        Some(v) => v.extract()?,
        None => None,
    };
    let masks: Option<bool> = match d.get_item("masks")? {
        Some(v) => v.extract()?,
        None => None,
    };
    Ok((
        spec,
        Extras {
            nulls,
            masks: masks.unwrap_or(false),
            metrics: metrics.unwrap_or_default(),
        },
    ))
}

fn invalid(name: &str, value: &str, allowed: &str) -> EnvError {
    EnvError::InvalidParameter {
        name: name.into(),
        value: value.into(),
        allowed: allowed.into(),
    }
}

/// The `--param` values split: the bridge's own (`bridge.*`, checked) and the environment's.
struct Split {
    /// `bridge.max_steps` (PettingZoo only; `None`: the adapter's default episode length).
    max_steps: Option<usize>,
    /// `bridge.gamma` in `[0, 1]`, or the family's default discount.
    gamma: f64,
    /// The environment's keys, values as Python literals ([`parse_value`]).
    env_params: Vec<(String, PyValue)>,
    /// The bridge's keys as resolved, appended to the spec's `params`: `bridge.gamma` always,
    /// `bridge.max_steps` when given.
    extra: Vec<(String, String)>,
}

/// Split `params` for the environment `parsed`, refusing a bad or misplaced `bridge.*` value
/// (in the order given) and any other `bridge.` key.
fn split_params(parsed: &PyEnvId, params: &Params) -> Result<Split, EnvError> {
    let mut max_steps = None;
    let mut gamma = None;
    let mut env_params = Vec::new();
    for (k, v) in params {
        match k.as_str() {
            "bridge.max_steps" => {
                let allowed = "an integer in 1..=10000000 (the episode length)";
                let n: usize = v.parse().map_err(|_| invalid(k, v, allowed))?;
                if !(1..=10_000_000).contains(&n) {
                    return Err(invalid(k, v, allowed));
                }
                if matches!(parsed, PyEnvId::Highway { .. }) {
                    return Err(invalid(
                        k,
                        v,
                        "not used by highway-env: set the episode length with duration=SECONDS",
                    ));
                }
                if matches!(parsed, PyEnvId::Smax { .. }) {
                    return Err(invalid(
                        k,
                        v,
                        "not used by SMAX: set the episode length with max_steps=N",
                    ));
                }
                max_steps = Some(n);
            }
            "bridge.gamma" => {
                let allowed = "a real number in [0, 1] (the learners' discount)";
                let g: f64 = v.parse().map_err(|_| invalid(k, v, allowed))?;
                if !(0.0..=1.0).contains(&g) {
                    return Err(invalid(k, v, allowed));
                }
                gamma = Some(g);
            }
            other if other.starts_with("bridge.") => {
                return Err(EnvError::UnknownParameter {
                    name: other.into(),
                    allowed: BRIDGE_PARAMS.join(", "),
                })
            }
            _ => env_params.push((k.clone(), parse_value(v))),
        }
    }
    let gamma = gamma.unwrap_or(match parsed {
        PyEnvId::Pz { .. } => DEFAULT_GAMMA_PZ,
        PyEnvId::Highway { .. } => DEFAULT_GAMMA_HIGHWAY,
        PyEnvId::Smax { .. } => DEFAULT_GAMMA_SMAX,
    });
    let mut extra = vec![("bridge.gamma".to_string(), gamma.to_string())];
    if let Some(m) = max_steps {
        extra.push(("bridge.max_steps".into(), m.to_string()));
    }
    Ok(Split {
        max_steps,
        gamma,
        env_params,
        extra,
    })
}

/// Build a bridge environment. `Err(UnknownEnv)` when `id` has no bridge prefix.
pub(crate) fn build(id: &str, params: &Params) -> Result<PyEnv, EnvError> {
    let parsed = parse_id(id).ok_or_else(|| EnvError::UnknownEnv {
        name: id.into(),
        known: "ids starting with pz/ or highway/".into(),
    })??;
    crate::documented::check(id, params)?;
    let split = split_params(&parsed, params)?;
    let module = bridge(id)?;
    let smax = match &parsed {
        PyEnvId::Smax { .. } => Some(smax_module(id)?),
        _ => None,
    };
    Python::attach(|py| {
        let m = module.bind(py);
        let smax = smax.as_ref().map(|s| s.bind(py));
        let adapter = construct(py, m, smax, &parsed, id, &split)
            .map_err(|e| construction_error(py, m, smax, id, &e))?;
        let (spec, extras) = read_spec(py, id, &adapter, split.gamma, split.extra)
            .map_err(|e| backend_err(py, &format!("reading the spaces of {id}"), &e))?;
        let handles = Handles::new(adapter).map_err(|e| backend_err(py, "bridge buffers", &e))?;
        Ok(PyEnv::from_parts(spec, handles, extras))
    })
}

/// The Python adapter of `parsed` (`PzAdapter`, `HighwayAdapter` from the module `eftb_highway`
/// or, from the SMAX module `smax`, `SmaxAdapter`), built through the bridge module `m`'s `build`
/// with the environment's keyword arguments.
fn construct<'py>(
    py: Python<'py>,
    m: &Bound<'py, PyModule>,
    smax: Option<&Bound<'py, PyModule>>,
    parsed: &PyEnvId,
    id: &str,
    split: &Split,
) -> PyResult<Bound<'py, PyAny>> {
    let kwargs = PyDict::new(py);
    for (k, v) in &split.env_params {
        kwargs.set_item(k, to_py(py, v)?)?;
    }
    // Through the bridge's `build`: one adapter built at a time (first imports race).
    let build = m.getattr("build")?;
    match parsed {
        PyEnvId::Pz { module, ctor } => build.call1((
            m.getattr("PzAdapter")?,
            id,
            module,
            ctor,
            kwargs,
            split.max_steps,
        )),
        PyEnvId::Highway { gym_id } => {
            let highway = PyModule::import(py, "eftb_highway")?;
            build.call1((highway.getattr("HighwayAdapter")?, id, gym_id, kwargs))
        }
        PyEnvId::Smax { map } => build.call1((
            smax.expect("loaded above for smax ids")
                .getattr("SmaxAdapter")?,
            id,
            map,
            kwargs,
        )),
    }
}

/// The error of a failed [`construct`]: a keyword the constructor does not take as
/// `UnknownParameter` (with the keys it takes and the bridge's), SMAX's own failures
/// ([`smax_error`]), anything else as a backend error with the traceback.
fn construction_error(
    py: Python<'_>,
    m: &Bound<'_, PyModule>,
    smax: Option<&Bound<'_, PyModule>>,
    id: &str,
    e: &PyErr,
) -> EnvError {
    let unknown = m.getattr("UnknownKwarg").ok();
    if unknown.is_some_and(|c| e.is_instance(py, &c)) {
        let v = e.value(py);
        let name: String = v
            .getattr("name")
            .and_then(|n| n.extract())
            .unwrap_or_default();
        let mut allowed: Vec<String> = v
            .getattr("allowed")
            .and_then(|n| n.extract())
            .unwrap_or_default();
        allowed.extend(BRIDGE_PARAMS.iter().map(|s| s.to_string()));
        return EnvError::UnknownParameter {
            name,
            allowed: allowed.join(", "),
        };
    }
    if let Some(s) = smax {
        if let Some(err) = smax_error(py, id, s, e) {
            return err;
        }
    }
    backend_err(py, &format!("building {id}"), e)
}

/// The SMAX adapter's own failures as clear errors: an unknown map (with the known ones), and
/// jaxmarl missing from the venv (with how to install it). `None` for anything else.
fn smax_error(py: Python<'_>, id: &str, smax: &Bound<'_, PyModule>, e: &PyErr) -> Option<EnvError> {
    let is = |name: &str| smax.getattr(name).is_ok_and(|c| e.is_instance(py, &c));
    if is("UnknownMap") {
        let known: Vec<String> = e
            .value(py)
            .getattr("known")
            .and_then(|k| k.extract())
            .unwrap_or_default();
        let known: Vec<String> = known.iter().map(|m| format!("smax/{m}")).collect();
        return Some(EnvError::UnknownEnv {
            name: id.into(),
            known: format!("the SMAX maps {}", known.join(", ")),
        });
    }
    if is("BadValue") {
        let v = e.value(py);
        let text = |k: &str| {
            v.getattr(k)
                .and_then(|x| x.str().map(|s| s.to_string()))
                .unwrap_or_default()
        };
        return Some(EnvError::InvalidParameter {
            name: text("name"),
            value: text("value"),
            allowed: text("allowed"),
        });
    }
    if is("MissingJaxmarl") {
        let venv = crate::venv::locate()
            .map(|v| v.root.display().to_string())
            .unwrap_or_else(|_| "the venv".into());
        return Some(EnvError::Backend(format!(
            "{id}: jaxmarl is not installed in {venv} ({}); install it with \
             scripts/setup-python.sh (it installs requirements-smax.txt: jaxmarl 0.2.0 and jax \
             on the CPU)",
            e.value(py)
        )));
    }
    None
}
