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
//!
//! The files: `class.rs` is the Python class (`VecEnvCore`); `actions.rs` reads and checks the
//! action arrays (phase 1 of a step); `stepping.rs` steps the copies on one, two or more threads
//! (phase 2); `outputs.rs` holds a step's output buffers, their per-copy rows and the NumPy
//! arrays made of them. This file holds the copies' shared state and the reset.

use eftb_api::{Action, Env, EnvError};
use rayon::prelude::*;

mod actions;
mod class;
mod outputs;
mod stepping;
#[cfg(test)]
mod tests;

pub use class::VecEnvCore;

/// The seed of copy `copy`'s `episode`-th episode under the base `seed`: the harness's seed
/// derivation (`eftb_api::seed::derive`), first over the copy, then over the episode.
pub fn episode_seed(seed: u64, copy: u64, episode: u64) -> u64 {
    eftb_api::seed::derive(eftb_api::seed::derive(seed, copy), episode)
}

/// One copy: its environment, the joint action being loaded into, and its episode count.
struct Slot {
    env: Box<dyn Env>,
    /// The joint action of the next step, one per agent (filled in place by phase 1).
    actions: Vec<Action>,
    /// Episodes finished since the last reset (the current episode's index for its seed).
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
    /// Copies (`num_envs`).
    e: usize,
    /// Agents per copy.
    n: usize,
    /// The largest observation (smaller ones are zero-padded to it).
    d: usize,
    /// The largest continuous action (0: no continuous part).
    a: usize,
    /// Reward components.
    k: usize,
    /// The global state's length (`EnvSpec::state_dim`).
    s: usize,
}

/// The copies and the buffers a step leaves behind (behind `VecEnvCore`'s mutex).
struct Inner {
    slots: Vec<Slot>,
    /// `num_threads`' own pool; `None`: rayon's global pool.
    pool: Option<rayon::ThreadPool>,
    /// The base seed: the constructor's, then the last reset's.
    seed: u64,
    /// `[E, N, K]`.
    characters: Vec<f32>,
    /// `[E, N, K]`, `[E, N]`, `[E, N, D]`: the last step's components, fixed terms, and the
    /// final observations of copies that finished on it.
    components: Vec<f32>,
    fixed: Vec<f32>,
    final_obs: Vec<f32>,
    /// The last reset succeeded (until then, and after a failed one, steps raise NotReset).
    ready: bool,
}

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

    /// The fewest of the `e` copies one rayon task takes: about 8 tasks per thread, at least 1.
    fn min_len(&self, e: usize) -> usize {
        let threads = self
            .pool
            .as_ref()
            .map_or_else(rayon::current_num_threads, |p| p.current_num_threads());
        (e / (threads * 8)).max(1)
    }

    /// Reset every copy, copy `e` from `episode_seed(seed, e, 0)`, and zero the last step's
    /// components and fixed terms; returns the observations `[E, N, D]`, or the error of the
    /// lowest copy that failed (then the copies are not ready).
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
}
