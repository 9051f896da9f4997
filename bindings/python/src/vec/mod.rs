//! `num_envs` copies of one environment, stepped together (`eftb.VecEnv`).
//!
//! Layout (all row-major, `E` copies, `N` agents, `D` the largest observation, `A` the largest
//! continuous action, `K` reward components): observations `[E, N, D]` float32 (an agent with a
//! smaller observation is zero-padded), continuous actions `[E, N, A]` float32 (an agent with a
//! smaller box reads the first entries), discrete actions `[E, N]` int64, rewards `[E, N]`,
//! terminations and truncations `[E, N]` bool, `done` `[E]` bool.
//!
//! A step checks every copy's actions first and steps nothing if any is wrong (the error names
//! the copy, the agent and the field); then it steps every copy with the GIL released: on the
//! calling thread (one thread), in two halves on the calling thread and a spinning partner
//! (exactly two threads, `eftb_pair`), or on rayon's pool (more). A copy whose every
//! agent is done is reset at once (auto-reset): `done[e]` is set, the returned observation is the
//! new episode's first, and the last one of the finished episode is kept for
//! `final_observations`. Copy `e`'s `k`-th episode starts from a seed derived only
//! from `(seed, e, k)`, so results are the same on any number of threads.

use std::sync::{Mutex, TryLockError};

use eftb_api::{Action, Collect, Env, EnvError, EnvSpec, Params};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyTuple;
use rayon::prelude::*;

use crate::errors;
use eftb_pair as pair;

/// The seed of copy `copy`'s `episode`-th episode under the base `seed`: the harness's seed
/// derivation (`eftb_api::seed::derive`), first over the copy, then over the episode.
pub fn episode_seed(seed: u64, copy: u64, episode: u64) -> u64 {
    eftb_api::seed::derive(eftb_api::seed::derive(seed, copy), episode)
}

struct Slot {
    env: Box<dyn Env>,
    actions: Vec<Action>,
    episode: u64,
    /// Whether some agent of the current episode is done (its action is then the null one);
    /// false in the usual case, where loading the actions asks no agent for its status.
    some_done: bool,
}

impl Slot {
    fn new(env: Box<dyn Env>, actions: Vec<Action>) -> Self {
        Self {
            env,
            actions,
            episode: 0,
            some_done: false,
        }
    }

    /// Read `some_done` off the agents' statuses (after a reset).
    fn refresh_done(&mut self) {
        let env = self.env.as_ref();
        self.some_done = (0..env.n_agents()).any(|i| env.status(i).done());
    }
}

/// Shapes, fixed at construction.
#[derive(Clone, Copy)]
struct Dims {
    e: usize,
    n: usize,
    d: usize,
    a: usize,
    k: usize,
    s: usize,
}

struct Inner {
    slots: Vec<Slot>,
    pool: Option<rayon::ThreadPool>,
    seed: u64,
    /// `[E, N, K]`.
    characters: Vec<f32>,
    /// `[E, N, K]`, `[E, N]`, `[E, N, D]`: the last step's components, fixed terms, and the
    /// final observations of copies that finished on it.
    components: Vec<f32>,
    fixed: Vec<f32>,
    final_obs: Vec<f32>,
    ready: bool,
}

/// What one step returns.
struct Outputs {
    obs: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    done: Vec<bool>,
}

/// One copy's slot and its parts of the step's outputs: observations, rewards, terminations,
/// truncations, done, components, fixed terms, final observations, and its characters.
type CopyOut<'a> = (
    &'a mut Slot,
    &'a mut [f32],
    &'a mut [f32],
    &'a mut [bool],
    &'a mut [bool],
    &'a mut bool,
    &'a mut [f32],
    &'a mut [f32],
    &'a mut [f32],
    &'a [f32],
);

/// An error in copy `.0`.
type CopyError = (usize, EnvError);

/// Run `f` on the pool when there is one, else on rayon's global pool.
fn run<R: Send>(pool: &Option<rayon::ThreadPool>, f: impl FnOnce() -> R + Send) -> R {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

impl Inner {
    /// Whether to run on the calling thread (one thread, or one copy): handing the work to a
    /// pool costs more than it saves then.
    fn sequential(&self, e: usize) -> bool {
        e == 1
            || self
                .pool
                .as_ref()
                .is_some_and(|p| p.current_num_threads() == 1)
    }

    /// Whether to split the copies in two halves, one on the calling thread and one on the
    /// spinning partner (`pair`): on exactly two threads, where waking a pool's sleeping worker
    /// costs as much as the second core gives (more threads use rayon's pool).
    fn two_way(&self) -> bool {
        self.pool
            .as_ref()
            .map_or_else(rayon::current_num_threads, |p| p.current_num_threads())
            == 2
    }

    fn min_len(&self, e: usize) -> usize {
        let threads = self
            .pool
            .as_ref()
            .map_or_else(rayon::current_num_threads, |p| p.current_num_threads());
        (e / (threads * 8)).max(1)
    }

    fn reset(&mut self, dims: Dims, seed: u64) -> Result<Vec<f32>, CopyError> {
        let Dims { n, d, .. } = dims;
        self.seed = seed;
        let mut obs = vec![0.0f32; dims.e * n * d];
        let min_len = self.min_len(dims.e);
        let slots = &mut self.slots;
        let res = run(&self.pool, || {
            slots
                .par_iter_mut()
                .zip(obs.par_chunks_mut(n * d))
                .enumerate()
                .with_min_len(min_len)
                .filter_map(|(e, (slot, out))| {
                    slot.episode = 0;
                    if let Err(err) = slot.env.reset(episode_seed(seed, e as u64, 0)) {
                        return Some((e, err));
                    }
                    slot.refresh_done();
                    slot.env.observe_all(d, out);
                    None
                })
                .min_by_key(|(e, _)| *e)
        });
        self.components.fill(0.0);
        self.fixed.fill(0.0);
        match res {
            Some(err) => {
                self.ready = false;
                Err(err)
            }
            None => {
                self.ready = true;
                Ok(obs)
            }
        }
    }

    /// Phase 1: every copy's joint action from the arrays, checked; nothing steps on an error.
    fn load_actions(
        &mut self,
        dims: Dims,
        nulls: &[Action],
        cont: Option<&[f32]>,
        disc: Option<&[i64]>,
    ) -> Option<CopyError> {
        let Dims { n, a, .. } = dims;
        let min_len = self.min_len(dims.e);
        let sequential = self.sequential(dims.e);
        let one = |(e, slot): (usize, &mut Slot)| {
            for (i, act) in slot.actions.iter_mut().enumerate() {
                if slot.some_done && slot.env.status(i).done() {
                    act.clone_from(&nulls[i]);
                    continue;
                }
                let dim = act.continuous.len();
                if let Some(c) = cont {
                    let at = (e * n + i) * a;
                    act.continuous.copy_from_slice(&c[at..at + dim]);
                }
                if let (Some(dsc), Some(v)) = (disc, act.discrete.as_mut()) {
                    // Out of i32: certainly outside the space; the nearest representable
                    // value makes the contract report it.
                    let raw = dsc[e * n + i];
                    *v = i32::try_from(raw).unwrap_or(if raw < 0 { i32::MIN } else { i32::MAX });
                }
            }
            slot.env
                .check_actions(&slot.actions)
                .err()
                .map(|err| (e, err))
        };
        let two_way = self.two_way();
        let slots = &mut self.slots;
        if sequential {
            return slots.iter_mut().enumerate().find_map(one);
        }
        if two_way {
            let h = dims.e / 2;
            let (lo, hi) = slots.split_at_mut(h);
            let (a, b) = pair::join(
                || lo.iter_mut().enumerate().find_map(&one),
                || {
                    hi.iter_mut()
                        .enumerate()
                        .map(|(e, s)| (h + e, s))
                        .find_map(&one)
                },
            );
            return a.or(b);
        }
        run(&self.pool, || {
            slots
                .par_iter_mut()
                .enumerate()
                .with_min_len(min_len)
                .filter_map(one)
                .min_by_key(|(e, _)| *e)
        })
    }

    /// Phase 2: step every copy, collect outputs, auto-reset finished copies.
    fn step(&mut self, dims: Dims) -> Result<Outputs, CopyError> {
        let Dims { e: ne, n, d, k, .. } = dims;
        let sequential = self.sequential(ne);
        let two_way = self.two_way() && !sequential;
        // On two threads each half zeroes its own part of the observations (the largest
        // output) beside the other instead of one serial memset before the split.
        let mut obs = Vec::with_capacity(ne * n * d);
        if !two_way {
            obs.resize(ne * n * d, 0.0);
        }
        let mut out = Outputs {
            obs,
            rewards: vec![0.0; ne * n],
            terminated: vec![false; ne * n],
            truncated: vec![false; ne * n],
            done: vec![false; ne],
        };
        let seed = self.seed;
        let min_len = self.min_len(ne);
        let Inner {
            slots,
            pool,
            characters,
            components,
            fixed,
            final_obs,
            ..
        } = self;
        let one = |(e, (slot, obs, rew, term, trunc, done, comp, fix, fin, chr)): (
            usize,
            CopyOut<'_>,
        )| {
            let env = slot.env.as_mut();
            // The actions were checked in phase 1: one call steps and collects every agent's
            // outputs (`Env::step_collect`; a backend's override skips the second check).
            let out = Collect {
                components: comp,
                fixed: fix,
                rewards: rew,
                terminated: term,
                truncated: trunc,
            };
            let finished = match env.step_collect(&slot.actions, chr, out) {
                Ok(f) => f,
                Err(err) => return Some((e, err)),
            };
            if finished {
                env.observe_all(d, fin);
                slot.episode += 1;
                *done = true;
                if let Err(err) = env.reset(episode_seed(seed, e as u64, slot.episode)) {
                    return Some((e, err));
                }
                slot.refresh_done();
            } else {
                slot.some_done = term.iter().zip(trunc.iter()).any(|(a, b)| *a || *b);
            }
            slot.env.observe_all(d, obs);
            None
        };
        // Copies `e0..` of the step, on the calling thread: their slots and output rows.
        let range = |e0: usize,
                     slots: &mut [Slot],
                     obs: &mut [f32],
                     rewards: &mut [f32],
                     terminated: &mut [bool],
                     truncated: &mut [bool],
                     done: &mut [bool],
                     components: &mut [f32],
                     fixed: &mut [f32],
                     final_obs: &mut [f32],
                     characters: &[f32]| {
            // Indexed rather than a ten-way `zip`, whose iterator state did not fit in
            // registers (8 % of a step's time in profiles).
            let (nd, nk) = (n * d, n * k);
            for (j, slot) in slots.iter_mut().enumerate() {
                let x = (
                    slot,
                    &mut obs[j * nd..(j + 1) * nd],
                    &mut rewards[j * n..(j + 1) * n],
                    &mut terminated[j * n..(j + 1) * n],
                    &mut truncated[j * n..(j + 1) * n],
                    &mut done[j],
                    &mut components[j * nk..(j + 1) * nk],
                    &mut fixed[j * n..(j + 1) * n],
                    &mut final_obs[j * nd..(j + 1) * nd],
                    &characters[j * nk..(j + 1) * nk],
                );
                if let Some(err) = one((e0 + j, x)) {
                    return Some(err);
                }
            }
            None
        };
        if sequential || two_way {
            let res = if sequential {
                range(
                    0,
                    slots,
                    &mut out.obs,
                    &mut out.rewards,
                    &mut out.terminated,
                    &mut out.truncated,
                    &mut out.done,
                    components,
                    fixed,
                    final_obs,
                    characters,
                )
            } else {
                // Two threads: the first half of the copies here, the second on the spinning
                // partner (`pair`); the lower copy's error wins, as in the other paths.
                let h = ne / 2;
                let (s0, s1) = slots.split_at_mut(h);
                let (o0, o1) = out.obs.spare_capacity_mut()[..ne * n * d].split_at_mut(h * n * d);
                let (r0, r1) = out.rewards.split_at_mut(h * n);
                let (t0, t1) = out.terminated.split_at_mut(h * n);
                let (u0, u1) = out.truncated.split_at_mut(h * n);
                let (d0, d1) = out.done.split_at_mut(h);
                let (c0, c1) = components.split_at_mut(h * n * k);
                let (f0, f1) = fixed.split_at_mut(h * n);
                let (x0, x1) = final_obs.split_at_mut(h * n * d);
                let (h0, h1) = characters.split_at(h * n * k);
                let (a, b) = pair::join(
                    || range(0, s0, zeroed(o0), r0, t0, u0, d0, c0, f0, x0, h0),
                    || range(h, s1, zeroed(o1), r1, t1, u1, d1, c1, f1, x1, h1),
                );
                // SAFETY: both halves zeroed their part (`zeroed`), so every element of the
                // first `ne * n * d` is initialised.
                unsafe { out.obs.set_len(ne * n * d) };
                a.or(b)
            };
            return match res {
                Some(err) => Err(err),
                None => Ok(out),
            };
        }
        let work = || {
            (
                slots.par_iter_mut(),
                out.obs.par_chunks_mut(n * d),
                out.rewards.par_chunks_mut(n),
                out.terminated.par_chunks_mut(n),
                out.truncated.par_chunks_mut(n),
                out.done.par_iter_mut(),
                components.par_chunks_mut(n * k),
                fixed.par_chunks_mut(n),
                final_obs.par_chunks_mut(n * d),
                characters.par_chunks(n * k),
            )
                .into_par_iter()
                .enumerate()
                .with_min_len(min_len)
                .filter_map(one)
                .min_by_key(|(e, _)| *e)
        };
        let res = run(pool, work);
        match res {
            Some(err) => Err(err),
            None => Ok(out),
        }
    }
}

/// `s` set to zeros, as the initialised slice it now is.
fn zeroed(s: &mut [std::mem::MaybeUninit<f32>]) -> &mut [f32] {
    s.fill(std::mem::MaybeUninit::new(0.0));
    // SAFETY: every element was just written; `MaybeUninit<f32>` has `f32`'s layout.
    unsafe { &mut *(s as *mut [std::mem::MaybeUninit<f32>] as *mut [f32]) }
}

/// Many copies of one environment. Internal: use `eftb.VecEnv`.
#[pyclass(module = "eftb._eftb")]
pub struct VecEnvCore {
    inner: Mutex<Inner>,
    spec: EnvSpec,
    nulls: Vec<Action>,
    dims: Dims,
}

impl VecEnvCore {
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

    fn copy_err(&self, py: Python<'_>, (e, err): CopyError) -> PyErr {
        errors::to_py_prefixed(py, &err, Some(&self.spec), &format!("env {e}: "))
    }

    fn array3<'py>(
        &self,
        py: Python<'py>,
        v: Vec<f32>,
        last: usize,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (e, n) = (self.dims.e, self.dims.n);
        Ok(PyArray1::from_vec(py, v).reshape([e, n, last])?.into_any())
    }

    fn array2<'py, T: numpy::Element>(
        &self,
        py: Python<'py>,
        v: Vec<T>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let (e, n) = (self.dims.e, self.dims.n);
        Ok(PyArray1::from_vec(py, v).reshape([e, n])?.into_any())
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
        self.array3(py, obs, dims.d)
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
        let has_c = dims.a > 0;
        let has_d = self.spec.agents.iter().any(|a| a.action.discrete.is_some());
        let field_err =
            |field: &str, msg: String| errors::action(py, format!("field '{field}': {msg}"));
        let cont = match (&continuous, has_c) {
            (Some(c), true) => {
                if c.shape() != [dims.e, dims.n, dims.a] {
                    return Err(field_err(
                        "continuous",
                        format!(
                            "expected shape ({}, {}, {}) (num_envs, agents, action dim), got {:?}",
                            dims.e,
                            dims.n,
                            dims.a,
                            c.shape()
                        ),
                    ));
                }
                Some(c.as_slice().map_err(|_| {
                    field_err("continuous", "the array must be C-contiguous".into())
                })?)
            }
            (None, true) => {
                return Err(field_err(
                    "continuous",
                    "missing: this environment's actions have a continuous part".into(),
                ))
            }
            (Some(_), false) => {
                return Err(field_err(
                    "continuous",
                    "this environment's actions have no continuous part".into(),
                ))
            }
            (None, false) => None,
        };
        let disc =
            match (&discrete, has_d) {
                (Some(x), true) => {
                    if x.shape() != [dims.e, dims.n] {
                        return Err(field_err(
                            "discrete",
                            format!(
                                "expected shape ({}, {}) (num_envs, agents), got {:?}",
                                dims.e,
                                dims.n,
                                x.shape()
                            ),
                        ));
                    }
                    Some(x.as_slice().map_err(|_| {
                        field_err("discrete", "the array must be C-contiguous".into())
                    })?)
                }
                (None, true) => {
                    return Err(field_err(
                        "discrete",
                        "missing: this environment's actions have a discrete part".into(),
                    ))
                }
                (Some(_), false) => {
                    return Err(field_err(
                        "discrete",
                        "this environment's actions have no discrete part".into(),
                    ))
                }
                (None, false) => None,
            };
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
        PyTuple::new(
            py,
            [
                self.array3(py, out.obs, dims.d)?,
                self.array2(py, out.rewards)?,
                self.array2(py, out.terminated)?,
                self.array2(py, out.truncated)?,
                PyArray1::from_vec(py, out.done).into_any(),
            ],
        )
    }

    /// The last observation of each copy's finished episode `[E, N, D]` (valid where the last
    /// step's `done` was set).
    fn final_observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock(py)?.final_obs.clone();
        self.array3(py, v, self.dims.d)
    }

    /// The last step's reward components `[E, N, K]`.
    fn reward_components<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock(py)?.components.clone();
        self.array3(py, v, self.dims.k)
    }

    /// The last step's fixed reward terms `[E, N]`.
    fn fixed_rewards<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let v = self.lock(py)?.fixed.clone();
        self.array2(py, v)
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

#[cfg(test)]
mod tests {
    use super::*;
    use eftb_api::{ActionSpace, AgentSpec, AgentStatus, BoxSpace, DiscreteSpace};

    /// Two agents: agent 0 is terminated after 2 steps, agent 1 truncated after 4; a step that
    /// gives a done agent anything but its null action (0) is refused.
    #[derive(Clone)]
    struct Staggered {
        spec: EnvSpec,
        t: usize,
        comps: [f32; 2],
    }

    impl Staggered {
        fn new() -> Self {
            let agent = |name: &str| {
                AgentSpec::new(
                    name,
                    "a",
                    BoxSpace::uniform(1, 0.0, 10.0),
                    ActionSpace::discrete(DiscreteSpace::new(2)),
                    vec![1.0],
                )
            };
            Self {
                spec: EnvSpec::new(
                    "test/staggered",
                    vec![agent("a0"), agent("a1")],
                    ["r"],
                    4,
                    0.9,
                ),
                t: 0,
                comps: [0.0; 2],
            }
        }
    }

    impl Env for Staggered {
        fn spec(&self) -> &EnvSpec {
            &self.spec
        }
        fn reset(&mut self, _seed: u64) -> Result<(), EnvError> {
            self.t = 0;
            Ok(())
        }
        fn set_state(&mut self, _: &serde_json::Value) -> Result<(), EnvError> {
            Err(EnvError::Backend("no state".into()))
        }
        fn state(&self) -> serde_json::Value {
            serde_json::Value::Null
        }
        fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
            self.check_actions(actions)?;
            for (i, a) in actions.iter().enumerate() {
                if self.status(i).done() && a.discrete != Some(0) {
                    return Err(EnvError::Backend(format!("done agent {i} got {a:?}")));
                }
                self.comps[i] = a.discrete.unwrap_or(0) as f32;
            }
            self.t += 1;
            Ok(())
        }
        fn observe(&self, _agent: usize, out: &mut [f32]) {
            out[0] = self.t as f32;
        }
        fn reward_components(&self, agent: usize) -> &[f32] {
            &self.comps[agent..agent + 1]
        }
        fn fixed_reward(&self, _agent: usize) -> f32 {
            0.0
        }
        fn status(&self, agent: usize) -> AgentStatus {
            AgentStatus {
                terminated: agent == 0 && self.t >= 2,
                truncated: agent == 1 && self.t >= 4,
            }
        }
        fn visible_agents(&self, _agent: usize, out: &mut Vec<usize>) {
            out.clear();
        }
        fn null_action(&self, _agent: usize) -> Action {
            Action::discrete(0)
        }
        fn fork(&self) -> Box<dyn Env> {
            Box::new(self.clone())
        }
        fn step_count(&self) -> usize {
            self.t
        }
    }

    #[test]
    fn agents_done_before_the_others_get_their_null_action() {
        let e = 3;
        let dims = Dims {
            e,
            n: 2,
            d: 1,
            a: 0,
            k: 1,
            s: 2,
        };
        let env = Staggered::new();
        let nulls = vec![Action::discrete(0); 2];
        let mut inner = Inner {
            slots: (0..e)
                .map(|_| Slot::new(env.fork(), nulls.clone()))
                .collect(),
            pool: None,
            seed: 0,
            characters: vec![1.0; e * 2],
            components: vec![0.0; e * 2],
            fixed: vec![0.0; e * 2],
            final_obs: vec![0.0; e * 2],
            ready: true,
        };
        inner.reset(dims, 5).unwrap();
        // Every agent always asks for action 1: agent 0's is replaced by 0 once it is done.
        let ones = vec![1i64; e * 2];
        for t in 1..=8 {
            assert!(inner
                .load_actions(dims, &nulls, None, Some(&ones))
                .is_none());
            let out = inner
                .step(dims)
                .expect("no done agent is given a non-null action");
            let episode_step = (t - 1) % 4 + 1;
            let a0 = if episode_step > 2 { 0.0 } else { 1.0 };
            assert_eq!(out.rewards, [a0, 1.0].repeat(e), "step {t}");
            assert_eq!(out.done, vec![episode_step == 4; e], "step {t}");
        }
    }
}
