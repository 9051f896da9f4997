//! [`PyEnv`]: a Python environment (through one of `bridge.py`'s adapters) as an [`Env`].

use eftb_api::{
    Action, ActionSpace, AgentSpec, AgentStatus, BoxSpace, DiscreteSpace, Env, EnvError, EnvSpec,
    Params,
};
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyModule, PyTuple};

use crate::id::{parse_id, PyEnvId};
use crate::runtime::{backend_err, bridge, format_err};
use crate::value::{parse_value, PyValue};

/// Parameters the bridge itself reads (every other key goes to the environment). A dot cannot
/// occur in a Python keyword argument, so these never collide with a constructor's.
pub const BRIDGE_PARAMS: [&str; 2] = ["bridge.max_steps", "bridge.gamma"];

const DEFAULT_GAMMA_PZ: f64 = 0.95;
const DEFAULT_GAMMA_HIGHWAY: f64 = 0.99;

fn to_py<'py>(py: Python<'py>, v: &PyValue) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        PyValue::None => py.None().into_bound(py),
        PyValue::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        PyValue::Int(i) => i.into_pyobject(py)?.into_any(),
        PyValue::Float(f) => f.into_pyobject(py)?.into_any(),
        PyValue::Str(s) => s.into_pyobject(py)?.into_any(),
        PyValue::List(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(to_py(py, item)?)?;
            }
            list.into_any()
        }
    })
}

/// Python objects of a live environment.
struct Handles {
    adapter: Py<PyAny>,
    step_fn: Py<PyAny>,
    reset_fn: Py<PyAny>,
    /// `eftb_bridge.flat32`: any observation as a contiguous 1-D float32 array.
    flat32: Py<PyAny>,
}

impl Handles {
    fn new(adapter: Bound<'_, PyAny>) -> PyResult<Self> {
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

/// Copy a list of Python floats into `out`.
fn fill_f32(list: &Bound<'_, PyAny>, out: &mut [f32]) -> PyResult<()> {
    let list = list.cast::<PyList>()?;
    check_len(list.len(), out.len(), "reward list")?;
    for (o, v) in out.iter_mut().zip(list.iter()) {
        *o = v.extract::<f64>()? as f32;
    }
    Ok(())
}

fn fill_f64(list: &Bound<'_, PyAny>, out: &mut [f64]) -> PyResult<()> {
    let list = list.cast::<PyList>()?;
    check_len(list.len(), out.len(), "native reward list")?;
    for (o, v) in out.iter_mut().zip(list.iter()) {
        *o = v.extract::<f64>()?;
    }
    Ok(())
}

fn check_len(got: usize, want: usize, what: &str) -> PyResult<()> {
    if got != want {
        return Err(pyo3::exceptions::PyValueError::new_err(format!(
            "{what} has {got} values, expected {want}"
        )));
    }
    Ok(())
}

/// Copy one observation (a float32 1-D numpy array read in place, anything else converted with
/// `flat32` first) into `out`.
fn read_obs(flat32: &Bound<'_, PyAny>, value: &Bound<'_, PyAny>, out: &mut [f32]) -> PyResult<()> {
    fn copy(arr: &Bound<'_, PyArray1<f32>>, out: &mut [f32]) -> PyResult<bool> {
        // SAFETY: we hold the GIL and run no Python code while copying, so nothing modifies
        // the array meanwhile, and no Rust reference aliases it mutably. (This skips numpy's
        // borrow tracking, which costs about as much as the copy.)
        match unsafe { arr.as_slice() } {
            Ok(s) => {
                check_len(s.len(), out.len(), "observation")?;
                out.copy_from_slice(s);
                Ok(true)
            }
            Err(_) => Ok(false), // not contiguous
        }
    }
    if let Ok(arr) = value.cast::<PyArray1<f32>>() {
        if copy(arr, out)? {
            return Ok(());
        }
    }
    let converted = flat32.call1((value,))?;
    let arr = converted.cast::<PyArray1<f32>>()?;
    if !copy(arr, out)? {
        return Err(pyo3::exceptions::PyValueError::new_err(
            "flat32 gave a non-contiguous array",
        ));
    }
    Ok(())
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
    steps: usize,
    started: bool,
    /// Set by a Python exception; cleared by a successful reset.
    broken: Option<String>,
}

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
) -> PyResult<(EnvSpec, Vec<Action>)> {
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
        agents.push(AgentSpec {
            team: get(&a, "team")?.extract()?,
            observation: BoxSpace::new(obs_low, obs_high),
            action,
            default_character: get(&a, "default_character")?.extract()?,
            name,
        });
        nulls.push(Action::new(null_cont, null_disc));
    }
    let mut params: Vec<(String, String)> = get(&d, "params")?.extract()?;
    params.extend(extra_params);
    let spec = EnvSpec {
        id: id.to_string(),
        agents,
        reward_components: get(&d, "components")?.extract()?,
        fixed_reward: get(&d, "fixed")?.extract()?,
        max_steps: get(&d, "max_steps")?.extract()?,
        gamma: gamma as f32,
        params,
        global_state_dim: None,
    };
    Ok((spec, nulls))
}

fn invalid(name: &str, value: &str, allowed: &str) -> EnvError {
    EnvError::InvalidParameter {
        name: name.into(),
        value: value.into(),
        allowed: allowed.into(),
    }
}

/// Build a bridge environment. `Err(UnknownEnv)` when `id` has no bridge prefix.
pub(crate) fn build(id: &str, params: &Params) -> Result<PyEnv, EnvError> {
    let parsed = parse_id(id).ok_or_else(|| EnvError::UnknownEnv {
        name: id.into(),
        known: "ids starting with pz/ or highway/".into(),
    })??;
    // Split the bridge's own parameters from the environment's.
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
    });
    let mut extra = vec![("bridge.gamma".to_string(), gamma.to_string())];
    if let Some(m) = max_steps {
        extra.push(("bridge.max_steps".into(), m.to_string()));
    }
    let module = bridge(id)?;
    Python::attach(|py| {
        let m = module.bind(py);
        let made = (|| -> PyResult<Bound<'_, PyAny>> {
            let kwargs = PyDict::new(py);
            for (k, v) in &env_params {
                kwargs.set_item(k, to_py(py, v)?)?;
            }
            match &parsed {
                PyEnvId::Pz { module, ctor } => m
                    .getattr("PzAdapter")?
                    .call1((id, module, ctor, kwargs, max_steps)),
                PyEnvId::Highway { gym_id } => {
                    m.getattr("HighwayAdapter")?.call1((id, gym_id, kwargs))
                }
            }
        })();
        let adapter = match made {
            Ok(a) => a,
            Err(e) => {
                let unknown = m.getattr("UnknownKwarg").ok();
                if let Some(cls) = unknown.filter(|c| e.is_instance(py, c)) {
                    let _ = cls;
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
                    return Err(EnvError::UnknownParameter {
                        name,
                        allowed: allowed.join(", "),
                    });
                }
                return Err(backend_err(py, &format!("building {id}"), &e));
            }
        };
        let (spec, nulls) = read_spec(py, id, &adapter, gamma, extra)
            .map_err(|e| backend_err(py, &format!("reading the spaces of {id}"), &e))?;
        let handles = Handles::new(adapter).map_err(|e| backend_err(py, "bridge buffers", &e))?;
        Ok(PyEnv::from_parts(spec, handles, nulls))
    })
}

impl PyEnv {
    fn from_parts(spec: EnvSpec, handles: Handles, nulls: Vec<Action>) -> Self {
        let n = spec.agents.len();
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
            nulls,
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

    /// Copy an adapter result `(obs, comps, native, term, trunc, visible)` into Rust.
    fn pull(&mut self, result: &Bound<'_, PyAny>) -> PyResult<()> {
        let h = self
            .py
            .as_ref()
            .ok_or_else(|| pyo3::exceptions::PyRuntimeError::new_err("no Python environment"))?;
        let flat32 = h.flat32.bind(result.py());
        let t = result.cast::<PyTuple>()?;
        check_len(t.len(), 6, "adapter result")?;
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
                let msg = match backend_err(py, &format!("{id}: reset({seed})"), &e) {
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
            "{}: the Python bridge cannot restore a state from JSON (Python environments keep \
             their state in Python objects); use reset(seed) to start an episode and fork() to \
             branch one",
            self.spec.id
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
                    .map_err(|e| format!("{}: fork: {}", self.spec.id, format_err(py, &e)))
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
            steps: self.steps,
            started: self.started,
            broken,
        })
    }

    fn step_count(&self) -> usize {
        self.steps
    }
}
