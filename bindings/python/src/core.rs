//! One environment for the PettingZoo `ParallelEnv` (`eftb.parallel_env`).

use std::sync::{Mutex, MutexGuard};

use eftb_api::{Action, ActionSpace, Env, EnvSpec, Params};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyString, PyTuple};

use crate::errors;

struct Inner {
    env: Box<dyn Env>,
    /// Each agent's character, `n * K` row-major (the default characters unless set).
    characters: Vec<f32>,
    /// The joint action being assembled (reused: no allocation per step).
    actions: Vec<Action>,
    /// Null actions, given to agents that are done.
    nulls: Vec<Action>,
    obs: Vec<f32>,
    reset: bool,
}

/// One EFT-Bench environment. Internal: use `eftb.parallel_env`.
#[pyclass(module = "eftb._eftb")]
pub struct Core {
    inner: Mutex<Inner>,
    spec: EnvSpec,
    names: Vec<Py<PyString>>,
}

fn lock(m: &Mutex<Inner>) -> MutexGuard<'_, Inner> {
    // A panic cannot leave the state half-updated (every step is checked before it changes
    // anything), so a poisoned lock is still usable.
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// A short description of a Python value for error messages: its type, and its dtype and shape
/// when it is an array.
pub fn describe(obj: &Bound<'_, PyAny>) -> String {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        let dtype = a
            .dtype()
            .str()
            .map(|s| s.to_string())
            .unwrap_or_else(|_| "?".into());
        return format!("an array of dtype {dtype} and shape {:?}", a.shape());
    }
    match obj.get_type().name() {
        Ok(n) => format!("a value of type {n}"),
        Err(_) => "a value of unknown type".into(),
    }
}

/// Read a continuous action (a 1-D float32/float64 array, or a sequence of numbers) into `out`.
fn read_continuous(obj: &Bound<'_, PyAny>, dim: usize, out: &mut Vec<f32>) -> Result<(), String> {
    let want = || format!("expected a float32 array of shape ({dim},)");
    out.clear();
    if let Ok(a) = obj.cast::<PyArray1<f32>>() {
        let r = a.readonly();
        out.extend(r.as_array().iter().copied());
    } else if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        let r = a.readonly();
        out.extend(r.as_array().iter().map(|&v| v as f32));
    } else if obj.cast::<PyUntypedArray>().is_ok() {
        return Err(format!("{}, got {}", want(), describe(obj)));
    } else if let Ok(v) = obj.extract::<Vec<f64>>() {
        out.extend(v.iter().map(|&x| x as f32));
    } else {
        return Err(format!("{}, got {}", want(), describe(obj)));
    }
    if out.len() != dim {
        return Err(format!("{}, got length {}", want(), out.len()));
    }
    Ok(())
}

/// Read a discrete action (a Python or NumPy integer).
fn read_discrete(obj: &Bound<'_, PyAny>) -> Result<i32, String> {
    if let Ok(a) = obj.cast::<PyUntypedArray>() {
        if a.ndim() != 0 {
            return Err(format!("expected an integer, got {}", describe(obj)));
        }
    }
    if obj.is_instance_of::<pyo3::types::PyFloat>() {
        return Err(format!("expected an integer, got {}", describe(obj)));
    }
    let v: i64 = obj
        .extract()
        .map_err(|_| format!("expected an integer, got {}", describe(obj)))?;
    i32::try_from(v).map_err(|_| format!("the integer {v} is out of range"))
}

/// Read agent `name`'s action for `space` into `out`. Hybrid actions are a dict with the keys
/// `continuous` and `discrete` (the `Dict` space `eftb.parallel_env` declares) or a pair.
fn read_action(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    space: &ActionSpace,
    name: &str,
    out: &mut Action,
) -> PyResult<()> {
    let fail = |field: &str, msg: String| {
        errors::action(py, format!("agent '{name}', field '{field}': {msg}"))
    };
    match (&space.continuous, &space.discrete) {
        (Some(b), None) => {
            read_continuous(obj, b.dim(), &mut out.continuous)
                .map_err(|m| fail("continuous", m))?;
            out.discrete = None;
        }
        (None, Some(_)) => {
            out.continuous.clear();
            out.discrete = Some(read_discrete(obj).map_err(|m| fail("discrete", m))?);
        }
        (Some(b), Some(_)) => {
            let (c, d) = if let Ok(dict) = obj.cast::<PyDict>() {
                let c = dict.get_item("continuous")?.ok_or_else(|| {
                    fail(
                        "continuous",
                        "missing: a hybrid action is {'continuous': array, 'discrete': int}".into(),
                    )
                })?;
                let d = dict.get_item("discrete")?.ok_or_else(|| {
                    fail(
                        "discrete",
                        "missing: a hybrid action is {'continuous': array, 'discrete': int}".into(),
                    )
                })?;
                (c, d)
            } else if let Ok(t) = obj.cast::<PyTuple>().map(|t| t.to_owned()) {
                if t.len() != 2 {
                    return Err(fail(
                        "action",
                        format!("a hybrid action pair has 2 items, got {}", t.len()),
                    ));
                }
                (t.get_item(0)?, t.get_item(1)?)
            } else {
                return Err(fail(
                    "action",
                    format!(
                        "a hybrid action is {{'continuous': array, 'discrete': int}}, got {}",
                        describe(obj)
                    ),
                ));
            };
            read_continuous(&c, b.dim(), &mut out.continuous).map_err(|m| fail("continuous", m))?;
            out.discrete = Some(read_discrete(&d).map_err(|m| fail("discrete", m))?);
        }
        (None, None) => {
            out.continuous.clear();
            out.discrete = None;
        }
    }
    Ok(())
}

impl Core {
    fn err(&self, py: Python<'_>, e: &eftb_api::EnvError) -> PyErr {
        errors::to_py(py, e, Some(&self.spec))
    }

    fn agent_index(&self, py: Python<'_>, agent: &str) -> PyResult<usize> {
        self.spec
            .agents
            .iter()
            .position(|a| a.name == agent)
            .ok_or_else(|| {
                errors::raise(
                    py,
                    "UnknownAgentError",
                    format!(
                        "unknown agent '{agent}'; agents: {}",
                        self.agent_list().join(", ")
                    ),
                )
            })
    }

    fn agent_list(&self) -> Vec<String> {
        self.spec.agents.iter().map(|a| a.name.clone()).collect()
    }

    /// Observation, reward, status and info of each agent in `who`, as PettingZoo's dicts.
    #[allow(clippy::type_complexity)]
    fn outputs<'py>(
        &self,
        py: Python<'py>,
        inner: &mut Inner,
        who: &[usize],
    ) -> PyResult<(
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
    )> {
        let obs = PyDict::new(py);
        let rew = PyDict::new(py);
        let term = PyDict::new(py);
        let trunc = PyDict::new(py);
        let infos = PyDict::new(py);
        let k = self.spec.n_components();
        let key_components = pyo3::intern!(py, "reward_components");
        let key_fixed = pyo3::intern!(py, "fixed_reward");
        for &i in who {
            let name = self.names[i].bind(py);
            let dim = self.spec.agents[i].observation.dim();
            let buf = &mut inner.obs[..dim];
            inner.env.observe(i, buf);
            obs.set_item(name, PyArray1::from_slice(py, buf))?;
            let components = inner.env.reward_components(i);
            let fixed = inner.env.fixed_reward(i);
            let c = &inner.characters[i * k..(i + 1) * k];
            rew.set_item(name, eftb_api::reward(c, components, fixed) as f64)?;
            let st = inner.env.status(i);
            term.set_item(name, st.terminated)?;
            trunc.set_item(name, st.truncated)?;
            let info = PyDict::new(py);
            info.set_item(key_components, PyArray1::from_slice(py, components))?;
            info.set_item(key_fixed, fixed as f64)?;
            infos.set_item(name, info)?;
        }
        Ok((obs, rew, term, trunc, infos))
    }

    fn live(&self, py: Python<'_>, inner: &Inner) -> PyResult<Py<PyList>> {
        let names: Vec<&Py<PyString>> = (0..self.spec.n_agents())
            .filter(|&i| !inner.env.status(i).done())
            .map(|i| &self.names[i])
            .collect();
        Ok(PyList::new(py, names)?.unbind())
    }

    fn wrap(py: Python<'_>, env: Box<dyn Env>, characters: Vec<f32>, reset: bool) -> Self {
        let spec = env.spec().clone();
        let n = spec.n_agents();
        let nulls: Vec<Action> = (0..n).map(|i| env.null_action(i)).collect();
        let max_obs = spec
            .agents
            .iter()
            .map(|a| a.observation.dim())
            .max()
            .unwrap_or(0)
            .max(spec.state_dim());
        let names = spec
            .agents
            .iter()
            .map(|a| PyString::intern(py, &a.name).unbind())
            .collect();
        Self {
            inner: Mutex::new(Inner {
                env,
                characters,
                actions: nulls.clone(),
                nulls,
                obs: vec![0.0; max_obs],
                reset,
            }),
            spec,
            names,
        }
    }
}

#[pymethods]
impl Core {
    /// `Core(env_id, params)`: build `env_id` with string parameters (unknown keys refused).
    #[new]
    fn new(py: Python<'_>, env_id: &str, params: Params) -> PyResult<Self> {
        let env = crate::build(env_id, &params).map_err(|e| errors::to_py(py, &e, None))?;
        let characters = env
            .spec()
            .agents
            .iter()
            .flat_map(|a| a.default_character.iter().copied())
            .collect();
        Ok(Self::wrap(py, env, characters, false))
    }

    /// The spec as JSON (`EnvSpec`: agents, spaces, reward components, parameters).
    fn spec_json(&self, py: Python<'_>) -> PyResult<String> {
        serde_json::to_string(&self.spec).map_err(|e| errors::backend(py, &e.to_string()))
    }

    /// Set every agent's character from a float32 array `[n_agents, K]`.
    fn set_characters(
        &self,
        py: Python<'_>,
        characters: PyReadonlyArray2<'_, f32>,
    ) -> PyResult<()> {
        let (n, k) = (self.spec.n_agents(), self.spec.n_components());
        let a = characters.as_array();
        if a.shape() != [n, k] {
            return Err(errors::raise(
                py,
                "InvalidParameterError",
                format!(
                    "character: expected shape ({n}, {k}) (agents, reward components {:?}), got {:?}",
                    self.spec.reward_components,
                    a.shape()
                ),
            ));
        }
        if let Some(v) = a.iter().find(|v| !v.is_finite()) {
            return Err(errors::raise(
                py,
                "InvalidParameterError",
                format!("character: every weight must be finite, got {v}"),
            ));
        }
        lock(&self.inner).characters = a.iter().copied().collect();
        Ok(())
    }

    /// Start an episode from `seed`; returns `(observations, infos)` of every agent.
    fn reset<'py>(&self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyTuple>> {
        let mut inner = lock(&self.inner);
        inner.env.reset(seed).map_err(|e| self.err(py, &e))?;
        inner.reset = true;
        let all: Vec<usize> = (0..self.spec.n_agents()).collect();
        let (obs, _, _, _, infos) = self.outputs(py, &mut inner, &all)?;
        PyTuple::new(py, [obs, infos])
    }

    /// One step with PettingZoo's action dict (one entry per live agent). Returns
    /// `(observations, rewards, terminations, truncations, infos, live_agents)`, the first five
    /// keyed by the agents that were live before the step.
    fn step_parallel<'py>(
        &self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let actions = actions.cast::<PyDict>().map_err(|_| {
            errors::action(
                py,
                format!(
                    "actions must be a dict from agent name to action, got {}",
                    describe(actions)
                ),
            )
        })?;
        let mut guard = lock(&self.inner);
        let inner = &mut *guard;
        if !inner.reset {
            return Err(self.err(py, &eftb_api::EnvError::NotReset));
        }
        if inner.env.is_finished() {
            return Err(self.err(py, &eftb_api::EnvError::EpisodeFinished));
        }
        for key in actions.keys() {
            let name: String = key.extract().map_err(|_| {
                errors::raise(
                    py,
                    "UnknownAgentError",
                    format!(
                        "action keys are agent names ({}), got {}",
                        self.agent_list().join(", "),
                        describe(&key)
                    ),
                )
            })?;
            self.agent_index(py, &name)?;
        }
        let n = self.spec.n_agents();
        let mut stepped = Vec::with_capacity(n);
        for i in 0..n {
            let name = &self.spec.agents[i].name;
            if inner.env.status(i).done() {
                // Done agents take the null action (the contract ignores it); anything the
                // caller sent for them is ignored too.
                inner.actions[i].clone_from(&inner.nulls[i]);
                continue;
            }
            stepped.push(i);
            let value = actions.get_item(self.names[i].bind(py))?.ok_or_else(|| {
                errors::action(
                    py,
                    format!(
                        "agent '{name}', field 'action': missing (every live agent needs one; live: {})",
                        (0..n)
                            .filter(|&j| !inner.env.status(j).done())
                            .map(|j| self.spec.agents[j].name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?;
            read_action(
                py,
                &value,
                &self.spec.agents[i].action,
                name,
                &mut inner.actions[i],
            )?;
        }
        inner
            .env
            .step(&inner.actions)
            .map_err(|e| self.err(py, &e))?;
        let (obs, rew, term, trunc, infos) = self.outputs(py, inner, &stepped)?;
        let live = self.live(py, inner)?;
        PyTuple::new(
            py,
            [
                obs.into_any(),
                rew.into_any(),
                term.into_any(),
                trunc.into_any(),
                infos.into_any(),
                live.into_bound(py).into_any(),
            ],
        )
    }

    /// Every agent's current observation, by name.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let mut inner = lock(&self.inner);
        if !inner.reset {
            return Err(self.err(py, &eftb_api::EnvError::NotReset));
        }
        let all: Vec<usize> = (0..self.spec.n_agents()).collect();
        Ok(self.outputs(py, &mut inner, &all)?.0)
    }

    /// The names of the agents not yet terminated or truncated.
    fn live_agents(&self, py: Python<'_>) -> PyResult<Py<PyList>> {
        let inner = lock(&self.inner);
        self.live(py, &inner)
    }

    /// The global state (`Env::global_state`), float32 of length `state_dim`.
    fn global_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let mut guard = lock(&self.inner);
        let inner = &mut *guard;
        if !inner.reset {
            return Err(self.err(py, &eftb_api::EnvError::NotReset));
        }
        let d = self.spec.state_dim();
        inner.env.global_state(&mut inner.obs[..d]);
        Ok(PyArray1::from_slice(py, &inner.obs[..d]))
    }

    /// The full backend state as JSON (`Env::state`).
    fn state_json(&self, py: Python<'_>) -> PyResult<String> {
        let inner = lock(&self.inner);
        serde_json::to_string(&inner.env.state()).map_err(|e| errors::backend(py, &e.to_string()))
    }

    /// Restore a state written by `state_json` (`Env::set_state`).
    fn set_state_json(&self, py: Python<'_>, state: &str) -> PyResult<()> {
        let value: serde_json::Value = serde_json::from_str(state).map_err(|e| {
            errors::raise(py, "StateError", format!("invalid state: not JSON: {e}"))
        })?;
        let mut inner = lock(&self.inner);
        inner.env.set_state(&value).map_err(|e| self.err(py, &e))?;
        inner.reset = true;
        Ok(())
    }

    /// An SVG picture of the current state, for backends that draw themselves (the render
    /// capability: driving, MPE), else `None` (also before a reset).
    fn render_svg(&self) -> Option<String> {
        let inner = lock(&self.inner);
        let step = inner.env.step_count();
        inner.env.render()?.svg_frame(step).ok()
    }

    /// Whether `render_svg` can draw this backend (it has the render capability).
    fn can_render(&self) -> bool {
        lock(&self.inner).env.render().is_some()
    }

    /// The agents `agent` observes now (names).
    fn visible_agents(&self, py: Python<'_>, agent: &str) -> PyResult<Vec<String>> {
        let i = self.agent_index(py, agent)?;
        let inner = lock(&self.inner);
        let mut out = Vec::new();
        inner.env.visible_agents(i, &mut out);
        Ok(out
            .into_iter()
            .map(|j| self.spec.agents[j].name.clone())
            .collect())
    }

    /// Which discrete choices `agent` may take now (int8, 1 = allowed), or `None` when its
    /// action has no discrete part.
    fn action_mask<'py>(
        &self,
        py: Python<'py>,
        agent: &str,
    ) -> PyResult<Option<Bound<'py, PyArray1<i8>>>> {
        let i = self.agent_index(py, agent)?;
        let Some(d) = self.spec.agents[i].action.discrete else {
            return Ok(None);
        };
        let inner = lock(&self.inner);
        let mut mask = vec![true; d.n as usize];
        inner.env.action_mask(i, &mut mask);
        let v: Vec<i8> = mask.into_iter().map(i8::from).collect();
        Ok(Some(PyArray1::from_vec(py, v)))
    }

    /// The backend's named metrics of the episode so far.
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        lock(&self.inner).env.episode_metrics()
    }

    /// Steps taken in this episode.
    fn step_count(&self) -> usize {
        lock(&self.inner).env.step_count()
    }

    /// An independent copy (same state, same random stream, same characters).
    fn fork(&self, py: Python<'_>) -> Self {
        let inner = lock(&self.inner);
        Self::wrap(py, inner.env.fork(), inner.characters.clone(), inner.reset)
    }
}
