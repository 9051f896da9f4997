//! [`PyEnv`]: a Python environment (through one of `bridge.py`'s adapters) as an [`Env`].
//!
//! This module holds the environment and the parts it is built from ([`Handles`], [`Extras`]);
//! the `make` module (`make::build`) reads an adapter into those parts and calls
//! [`PyEnv::from_parts`]. The arrow points one way, `make -> backend`: nothing here imports
//! from `make`.

use eftb_api::{Action, AgentStatus, Env, EnvError, EnvSpec};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyList, PyModule, PyTuple};

use crate::runtime::{backend_err, format_err};
use crate::transfer::{check_len, fill_f32, fill_f64, read_obs};

/// What `describe()` says beyond the spec: the null actions and the optional extras (SMAX's):
/// whether the results carry action masks, and the episode metrics' names.
pub(crate) struct Extras {
    pub nulls: Vec<Action>,
    pub masks: bool,
    pub metrics: Vec<String>,
}

/// Python objects of a live environment.
pub(crate) struct Handles {
    adapter: Py<PyAny>,
    step_fn: Py<PyAny>,
    reset_fn: Py<PyAny>,
    /// `eftb_bridge.flat32`: any observation as a contiguous 1-D float32 array.
    flat32: Py<PyAny>,
}

impl Handles {
    pub(crate) fn new(adapter: Bound<'_, PyAny>) -> PyResult<Self> {
        let py = adapter.py();
        let module = PyModule::import(py, "eftb_bridge")?;
        Ok(Self {
            step_fn: adapter.getattr("step")?.unbind(),
            reset_fn: adapter.getattr("reset")?.unbind(),
            flat32: module.getattr("flat32")?.unbind(),
            adapter: adapter.unbind(),
        })
    }
}

/// A Python environment behind the contract. Build it with [`crate::make`].
///
/// Every Python call happens in [`Env::reset`], [`Env::step`] and [`Env::fork`]; after each the
/// results are copied into Rust, so [`Env::observe`], [`Env::reward_components`] and the rest
/// never touch Python. A Python exception becomes [`EnvError::Backend`] with the traceback, and
/// the environment then refuses to step until a successful `reset`.
pub struct PyEnv {
    spec: EnvSpec,
    py: Option<Handles>,
    n: usize,
    k: usize,
    offsets: Vec<usize>,
    obs: Vec<f32>,
    /// Per agent: K components then the fixed term.
    comps: Vec<f32>,
    status: Vec<AgentStatus>,
    visible: Vec<Vec<usize>>,
    native: Vec<f64>,
    nulls: Vec<Action>,
    /// Whether the adapter's results carry action masks (SMAX), and then every agent's mask,
    /// agent after agent (`mask_at[i]..mask_at[i + 1]` is agent `i`'s).
    has_masks: bool,
    masks: Vec<bool>,
    mask_at: Vec<usize>,
    /// The adapter's episode metrics (SMAX: `won`, ...), names and current values.
    metric_names: Vec<String>,
    metrics: Vec<f64>,
    steps: usize,
    started: bool,
    /// Set by a Python exception; cleared by a successful reset.
    broken: Option<String>,
}

impl PyEnv {
    pub(crate) fn from_parts(spec: EnvSpec, handles: Handles, extras: Extras) -> Self {
        let n = spec.agents.len();
        let mut mask_at = vec![0];
        for a in &spec.agents {
            let d = a.action.discrete.map_or(0, |d| d.n as usize);
            mask_at.push(mask_at.last().copied().unwrap_or(0) + d);
        }
        let k = spec.reward_components.len();
        let mut offsets = vec![0];
        for a in &spec.agents {
            offsets.push(offsets.last().copied().unwrap_or(0) + a.observation.dim());
        }
        let total = offsets[n];
        let visible = (0..n)
            .map(|i| (0..n).filter(|&j| j != i).collect())
            .collect();
        Self {
            spec,
            py: Some(handles),
            n,
            k,
            offsets,
            obs: vec![0.0; total],
            comps: vec![0.0; n * (k + 1)],
            status: vec![AgentStatus::default(); n],
            visible,
            native: vec![0.0; n],
            nulls: extras.nulls,
            has_masks: extras.masks,
            masks: vec![true; mask_at[n]],
            mask_at,
            metrics: vec![0.0; extras.metrics.len()],
            metric_names: extras.metrics,
            steps: 0,
            started: false,
            broken: None,
        }
    }

    fn handles(&self) -> Result<&Handles, EnvError> {
        if let Some(msg) = &self.broken {
            return Err(EnvError::Backend(msg.clone()));
        }
        self.py
            .as_ref()
            .ok_or_else(|| EnvError::Backend(format!("{}: no Python environment", self.spec.id)))
    }

    /// Copy an adapter result `(obs, comps, native, term, trunc, visible)` into Rust, followed
    /// by `(masks, metrics)` for adapters that have them (SMAX).
    fn pull(&mut self, result: &Bound<'_, PyAny>) -> PyResult<()> {
        let h = self
            .py
            .as_ref()
            .ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err("no Python environment"))?;
        let flat32 = h.flat32.bind(result.py());
        let t = result.cast::<PyTuple>()?;
        let extended = self.has_masks || !self.metric_names.is_empty();
        check_len(t.len(), if extended { 8 } else { 6 }, "adapter result")?;
        if extended {
            if self.has_masks {
                let masks: Vec<bool> = t.get_item(6)?.extract()?;
                check_len(masks.len(), self.masks.len(), "action masks")?;
                self.masks = masks;
            }
            let metrics: Vec<f64> = t.get_item(7)?.extract()?;
            check_len(metrics.len(), self.metric_names.len(), "episode metrics")?;
            self.metrics = metrics;
        }
        let obs = t.get_item(0)?;
        let obs = obs.cast::<PyList>()?;
        check_len(obs.len(), self.n, "observation list")?;
        for (i, value) in obs.iter().enumerate() {
            if !value.is_none() {
                let (lo, hi) = (self.offsets[i], self.offsets[i + 1]);
                read_obs(flat32, &value, &mut self.obs[lo..hi])?;
            }
        }
        fill_f32(&t.get_item(1)?, &mut self.comps)?;
        fill_f64(&t.get_item(2)?, &mut self.native)?;
        let term: Vec<bool> = t.get_item(3)?.extract()?;
        let trunc: Vec<bool> = t.get_item(4)?.extract()?;
        check_len(term.len(), self.n, "terminated flags")?;
        check_len(trunc.len(), self.n, "truncated flags")?;
        for (i, s) in self.status.iter_mut().enumerate() {
            *s = AgentStatus {
                terminated: term[i],
                truncated: trunc[i],
            };
        }
        let vis = t.get_item(5)?;
        if !vis.is_none() {
            let rows: Vec<Vec<usize>> = vis.extract()?;
            check_len(rows.len(), self.n, "visibility rows")?;
            for (i, mut row) in rows.into_iter().enumerate() {
                row.retain(|&j| j != i && j < self.n);
                self.visible[i] = row;
            }
        }
        Ok(())
    }

    fn fail(&mut self, msg: String) -> EnvError {
        self.broken = Some(msg.clone());
        EnvError::Backend(msg)
    }

    /// Each agent's reward as the original environment defines it, for the last step (PettingZoo:
    /// the env's reward; highway-env: the env's own `_reward` evaluated for that vehicle).
    /// `c . components + fixed` with the default character reproduces these.
    pub fn native_rewards(&self) -> &[f64] {
        &self.native
    }

    /// highway-env only: the scalar reward `env.step` itself returned on the last step (it
    /// describes the first controlled vehicle only). `None` for PettingZoo environments.
    pub fn env_step_reward(&self) -> Result<Option<f64>, EnvError> {
        let h = self.handles()?;
        Python::attach(|py| {
            let a = h.adapter.bind(py);
            match a.getattr("step_reward") {
                Ok(v) => v
                    .extract::<f64>()
                    .map(Some)
                    .map_err(|e| backend_err(py, "step_reward", &e)),
                Err(_) => Ok(None),
            }
        })
    }

    /// Run `f` on the adapter's Python environment object (the PettingZoo env or the unwrapped
    /// highway-env env): for tests and tools that need to look inside, e.g. live parity checks.
    pub fn with_python_env<R>(
        &self,
        f: impl for<'py> FnOnce(Python<'py>, &Bound<'py, PyAny>) -> PyResult<R>,
    ) -> Result<R, EnvError> {
        let h = self.handles()?;
        Python::attach(|py| {
            let env = h
                .adapter
                .bind(py)
                .getattr("env")
                .map_err(|e| backend_err(py, "adapter.env", &e))?;
            f(py, &env).map_err(|e| backend_err(py, &self.spec.id, &e))
        })
    }
}

impl Env for PyEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        let id = self.spec.id.clone();
        Python::attach(|py| {
            let called = match &self.py {
                Some(h) => h
                    .reset_fn
                    .bind(py)
                    .call1((seed,))
                    .and_then(|r| self.pull(&r)),
                None => {
                    return Err(EnvError::Backend(
                        self.broken
                            .clone()
                            .unwrap_or_else(|| format!("{id}: no Python environment")),
                    ))
                }
            };
            if let Err(e) = called {
                let msg = match backend_err(
                    py,
                    &format!("{id}: starting an episode with seed {seed} (reset)"),
                    &e,
                ) {
                    EnvError::Backend(m) => m,
                    other => other.to_string(),
                };
                return Err(self.fail(msg));
            }
            self.broken = None;
            self.started = true;
            self.steps = 0;
            Ok(())
        })
    }

    fn set_state(&mut self, _state: &serde_json::Value) -> Result<(), EnvError> {
        Err(EnvError::Backend(format!(
            "{id}: the Python bridge cannot restore a state from JSON (Python environments keep \
             their state in Python objects), so `eftb replay --init` cannot start it from a state \
             file; `eftb rollout --env {id} --seed N` reproduces an episode from its seed instead \
             (in code: reset(seed), and fork() to branch one)",
            id = self.spec.id
        )))
    }

    /// A description of the current state: step count, every agent's observation and status.
    /// It is not restorable (see [`Env::set_state`]).
    fn state(&self) -> serde_json::Value {
        let obs: Vec<&[f32]> = (0..self.n)
            .map(|i| &self.obs[self.offsets[i]..self.offsets[i + 1]])
            .collect();
        serde_json::json!({
            "backend": "python",
            "id": self.spec.id,
            "step": self.steps,
            "observations": obs,
            "terminated": self.status.iter().map(|s| s.terminated).collect::<Vec<_>>(),
            "truncated": self.status.iter().map(|s| s.truncated).collect::<Vec<_>>(),
        })
    }

    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        if let Some(msg) = &self.broken {
            return Err(EnvError::Backend(msg.clone()));
        }
        if !self.started {
            return Err(EnvError::NotReset);
        }
        if self.is_finished() {
            return Err(EnvError::EpisodeFinished);
        }
        self.check_actions(actions)?;
        if self.has_masks {
            self.check_mask(actions)?;
        }
        let id = self.spec.id.clone();
        let t = self.steps;
        Python::attach(|py| {
            let called = (|| -> PyResult<()> {
                let h = self
                    .handles()
                    .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
                let mut items = Vec::with_capacity(actions.len());
                for (i, a) in actions.iter().enumerate() {
                    let a = if self.status[i].done() {
                        &self.nulls[i]
                    } else {
                        a
                    };
                    let cont = if a.continuous.is_empty() {
                        py.None().into_bound(py)
                    } else {
                        PyArray1::from_slice(py, &a.continuous).into_any()
                    };
                    let disc = a.discrete.into_pyobject(py)?.into_any();
                    items.push(PyTuple::new(py, [cont, disc])?);
                }
                let list = PyList::new(py, items)?;
                let result = h.step_fn.bind(py).call1((list,))?;
                self.pull(&result)
            })();
            if let Err(e) = called {
                let msg = match backend_err(py, &format!("{id}: step {t}"), &e) {
                    EnvError::Backend(m) => m,
                    other => other.to_string(),
                };
                return Err(self.fail(msg));
            }
            self.steps += 1;
            Ok(())
        })
    }

    fn observe(&self, agent: usize, out: &mut [f32]) {
        out.copy_from_slice(&self.obs[self.offsets[agent]..self.offsets[agent + 1]]);
    }

    fn reward_components(&self, agent: usize) -> &[f32] {
        let w = self.k + 1;
        &self.comps[agent * w..agent * w + self.k]
    }

    fn fixed_reward(&self, agent: usize) -> f32 {
        let w = self.k + 1;
        self.comps[agent * w + self.k]
    }

    fn status(&self, agent: usize) -> AgentStatus {
        self.status[agent]
    }

    fn visible_agents(&self, agent: usize, out: &mut Vec<usize>) {
        out.clear();
        out.extend_from_slice(&self.visible[agent]);
    }

    fn null_action(&self, agent: usize) -> Action {
        self.nulls[agent].clone()
    }

    /// A deep copy of the Python environment (`copy.deepcopy`, with EzPickle environments copied
    /// by state and pygame rendering objects shared). If the copy fails, the fork is an
    /// environment whose every call returns that error; the original is untouched.
    fn fork(&self) -> Box<dyn Env> {
        let copied = match (&self.broken, &self.py) {
            (Some(msg), _) => Err(msg.clone()),
            (None, None) => Err(format!("{}: no Python environment", self.spec.id)),
            (None, Some(h)) => Python::attach(|py| {
                h.adapter
                    .call_method0(py, "fork")
                    .and_then(|a| Handles::new(a.into_bound(py)))
                    .map_err(|e| {
                        format!(
                            "{}: copying the environment to imagine a step ahead (fork): {}",
                            self.spec.id,
                            format_err(py, &e)
                        )
                    })
            }),
        };
        let (py, broken) = match copied {
            Ok(h) => (Some(h), None),
            Err(msg) => (None, Some(msg)),
        };
        Box::new(PyEnv {
            spec: self.spec.clone(),
            py,
            n: self.n,
            k: self.k,
            offsets: self.offsets.clone(),
            obs: self.obs.clone(),
            comps: self.comps.clone(),
            status: self.status.clone(),
            visible: self.visible.clone(),
            native: self.native.clone(),
            nulls: self.nulls.clone(),
            has_masks: self.has_masks,
            masks: self.masks.clone(),
            mask_at: self.mask_at.clone(),
            metric_names: self.metric_names.clone(),
            metrics: self.metrics.clone(),
            steps: self.steps,
            started: self.started,
            broken,
        })
    }

    fn step_count(&self) -> usize {
        self.steps
    }

    fn has_action_masks(&self) -> bool {
        self.has_masks
    }

    /// SMAX's available actions (the adapter's masks); everything elsewhere.
    fn action_mask(&self, agent: usize, out: &mut [bool]) {
        if self.has_masks {
            out.copy_from_slice(&self.masks[self.mask_at[agent]..self.mask_at[agent + 1]]);
        } else {
            out.fill(true);
        }
    }

    /// The adapter's episode metrics (SMAX: `won`, `allies_alive`, `enemies_alive`).
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        self.metric_names
            .iter()
            .cloned()
            .zip(self.metrics.iter().copied())
            .collect()
    }

    /// A ParallelEnv's own `state()` where it has one (`state_space` set: then
    /// `EnvSpec::global_state_dim` is its size), else the agents' observations concatenated.
    /// The Python call happens here, not in `step`, so environments whose learners never read
    /// the state pay nothing for it. A Python error (or a broken environment) writes NaN, which
    /// a learner's finiteness checks catch.
    fn global_state(&self, out: &mut [f32]) {
        if self.spec.global_state_dim.is_none() {
            // The observations are stored concatenated in agent order already.
            out.copy_from_slice(&self.obs);
            return;
        }
        let Ok(h) = self.handles() else {
            out.fill(f32::NAN);
            return;
        };
        let ok = Python::attach(|py| {
            let flat32 = h.flat32.bind(py);
            h.adapter
                .bind(py)
                .call_method0("state")
                .and_then(|s| read_obs(flat32, &s, out))
                .is_ok()
        });
        if !ok {
            out.fill(f32::NAN);
        }
    }
}
