//! `VecEnvCore`, the Python class behind `eftb.VecEnv`: construction (the copies as forks of
//! the first, the thread pool, the dimensions), `reset` and `step` with the GIL released, and
//! the getters of what the last step left (final observations, reward components, fixed terms,
//! global states, step counts) and the characters' setter.

use std::sync::{Mutex, TryLockError};

use eftb_api::{Action, EnvError, EnvSpec, Params};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::PyTuple;

use super::actions::{continuous as continuous_part, discrete as discrete_part};
use super::outputs::{array2, array3};
use super::{CopyError, Dims, Inner, Slot};
use crate::errors;

/// Many copies of one environment. Internal: use `eftb.VecEnv`.
#[pyclass(module = "eftb._eftb")]
pub struct VecEnvCore {
    /// The copies; `try_lock`ed, so a second thread's call fails instead of waiting.
    inner: Mutex<Inner>,
    spec: EnvSpec,
    /// Each agent's null action, given to an agent that is done while others run.
    nulls: Vec<Action>,
    dims: Dims,
}

impl VecEnvCore {
    /// The copies, or a backend error if another thread holds them (a poisoned lock is taken
    /// over: the copies are still whole).
    fn lock<'a>(&'a self, py: Python<'_>) -> PyResult<std::sync::MutexGuard<'a, Inner>> {
        match self.inner.try_lock() {
            Ok(g) => Ok(g),
            Err(TryLockError::Poisoned(p)) => Ok(p.into_inner()),
            Err(TryLockError::WouldBlock) => Err(errors::backend(
                py,
                "this VecEnv is being stepped by another thread",
            )),
        }
    }

    /// Copy `e`'s error as its Python exception, the message prefixed with `env {e}: `.
    fn copy_err(&self, py: Python<'_>, (e, err): CopyError) -> PyErr {
        errors::to_py_prefixed(py, &err, Some(&self.spec), &format!("env {e}: "))
    }
}

#[pymethods]
impl VecEnvCore {
    /// `VecEnvCore(env_id, num_envs, params, seed, num_threads)`.
    #[new]
    #[pyo3(signature = (env_id, num_envs, params, seed=0, num_threads=None))]
    fn new(
        py: Python<'_>,
        env_id: &str,
        num_envs: usize,
        params: Params,
        seed: u64,
        num_threads: Option<usize>,
    ) -> PyResult<Self> {
        let bad = |msg: String| errors::raise(py, "InvalidParameterError", msg);
        if num_envs == 0 {
            return Err(bad("num_envs must be at least 1".into()));
        }
        let scenario = crate::find(env_id).map_err(|e| errors::to_py(py, &e, None))?;
        let first = scenario
            .build(&params)
            .map_err(|e| errors::to_py(py, &e, None))?;
        let spec = first.spec().clone();
        let n = spec.n_agents();
        let d = spec
            .agents
            .iter()
            .map(|a| a.observation.dim())
            .max()
            .unwrap_or(0);
        let a = spec
            .agents
            .iter()
            .map(|a| a.action.continuous_dim())
            .max()
            .unwrap_or(0);
        let k = spec.n_components();
        if n == 0 || d == 0 || k == 0 {
            return Err(errors::backend(
                py,
                &format!("{env_id}: VecEnv needs agents, observations and reward components"),
            ));
        }
        let pool = match num_threads {
            None => None,
            Some(0) => return Err(bad("num_threads must be at least 1 (or None)".into())),
            Some(t) => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(t)
                    .build()
                    .map_err(|e| errors::backend(py, &format!("thread pool: {e}")))?,
            ),
        };
        let nulls: Vec<Action> = (0..n).map(|i| first.null_action(i)).collect();
        // Copies are forks of the first one (built once; a fork is a plain clone).
        let mut slots = Vec::with_capacity(num_envs);
        for _ in 1..num_envs {
            slots.push(Slot::new(first.fork(), nulls.clone()));
        }
        slots.insert(0, Slot::new(first, nulls.clone()));
        let characters = (0..num_envs)
            .flat_map(|_| spec.agents.iter().flat_map(|a| a.default_character.clone()))
            .collect();
        let dims = Dims {
            e: num_envs,
            n,
            d,
            a,
            k,
            s: spec.state_dim(),
        };
        Ok(Self {
            inner: Mutex::new(Inner {
                slots,
                pool,
                seed,
                characters,
                components: vec![0.0; num_envs * n * k],
                fixed: vec![0.0; num_envs * n],
                final_obs: vec![0.0; num_envs * n * d],
                ready: false,
            }),
            spec,
            nulls,
            dims,
        })
    }

    /// The spec as JSON.
    fn spec_json(&self, py: Python<'_>) -> PyResult<String> {
        serde_json::to_string(&self.spec).map_err(|e| errors::backend(py, &e.to_string()))
    }

    /// `(num_envs, n_agents, obs_dim, action_dim, n_components, state_dim)`.
    fn dims(&self) -> (usize, usize, usize, usize, usize, usize) {
        let d = self.dims;
        (d.e, d.n, d.d, d.a, d.k, d.s)
    }

    /// Threads the steps run on.
    fn num_threads(&self, py: Python<'_>) -> PyResult<usize> {
        let inner = self.lock(py)?;
        Ok(inner
            .pool
            .as_ref()
            .map_or_else(rayon::current_num_threads, |p| p.current_num_threads()))
    }

    /// Reset every copy (copy `e` from the seed derived from `(seed, e, 0)`); returns the
    /// observations `[E, N, D]`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyAny>> {
        let mut inner = self.lock(py)?;
        let seed = seed.unwrap_or(inner.seed);
        let dims = self.dims;
        let inner_ref = &mut *inner;
        let obs = py
            .detach(|| inner_ref.reset(dims, seed))
            .map_err(|e| self.copy_err(py, e))?;
        array3(py, dims, obs, dims.d)
    }

    /// One step of every copy. `continuous` `[E, N, A]` float32 and `discrete` `[E, N]` int64
    /// (C-contiguous; each given exactly when the action space has that part). Returns
    /// `(obs, rewards, terminated, truncated, done)`.
    #[pyo3(signature = (continuous=None, discrete=None))]
    fn step<'py>(
        &self,
        py: Python<'py>,
        continuous: Option<PyReadonlyArray3<'py, f32>>,
        discrete: Option<PyReadonlyArray2<'py, i64>>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let dims = self.dims;
        let has_d = self.spec.agents.iter().any(|a| a.action.discrete.is_some());
        let cont = continuous_part(py, continuous.as_ref(), dims)?;
        let disc = discrete_part(py, discrete.as_ref(), dims, has_d)?;
        let mut guard = self.lock(py)?;
        if !guard.ready {
            return Err(errors::to_py(py, &EnvError::NotReset, None));
        }
        let nulls = &self.nulls;
        let inner = &mut *guard;
        let res = py.detach(|| match inner.load_actions(dims, nulls, cont, disc) {
            Some(err) => Err(err),
            None => inner.step(dims),
        });
        let out = res.map_err(|e| self.copy_err(py, e))?;
        drop(guard);
        out.into_tuple(py, dims)
    }

    /// The last observation of each copy's finished episode `[E, N, D]` (valid where the last
    /// step's `done` was set).
    fn final_observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock(py)?.final_obs.clone();
        array3(py, self.dims, v, self.dims.d)
    }

    /// The last step's reward components `[E, N, K]`.
    fn reward_components<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock(py)?.components.clone();
        array3(py, self.dims, v, self.dims.k)
    }

    /// The last step's fixed reward terms `[E, N]`.
    fn fixed_rewards<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock(py)?.fixed.clone();
        array2(py, self.dims, v)
    }

    /// Every copy's global state `[E, state_dim]`.
    fn global_states<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let inner = self.lock(py)?;
        if !inner.ready {
            return Err(errors::to_py(py, &EnvError::NotReset, None));
        }
        let s = self.dims.s;
        let mut v = vec![0.0f32; self.dims.e * s];
        for (slot, out) in inner.slots.iter().zip(v.chunks_mut(s.max(1))) {
            slot.env.global_state(out);
        }
        Ok(PyArray1::from_vec(py, v)
            .reshape([self.dims.e, s])?
            .into_any())
    }

    /// Set the characters from a float32 array `[E, N, K]`.
    fn set_characters(
        &self,
        py: Python<'_>,
        characters: PyReadonlyArray3<'_, f32>,
    ) -> PyResult<()> {
        let dims = self.dims;
        let a = characters.as_array();
        if a.shape() != [dims.e, dims.n, dims.k] {
            return Err(errors::raise(
                py,
                "InvalidParameterError",
                format!(
                    "character: expected shape ({}, {}, {}) (num_envs, agents, components {:?}) or a broadcastable one, got {:?}",
                    dims.e, dims.n, dims.k, self.spec.reward_components, a.shape()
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
        self.lock(py)?.characters = a.iter().copied().collect();
        Ok(())
    }

    /// Steps taken in each copy's current episode.
    fn step_counts(&self, py: Python<'_>) -> PyResult<Vec<usize>> {
        Ok(self
            .lock(py)?
            .slots
            .iter()
            .map(|s| s.env.step_count())
            .collect())
    }
}
