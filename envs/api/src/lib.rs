//! # The MA-POMDP contract of EFT-Bench
//!
//! Every backend (the driving world, the MPE port, the Python bridge) implements [`Env`]; every
//! learner and the EFT agent talk to environments only through it. The paper's tuple
//! `<E, S, {O_i}, {A_i}, T, {Omega_i}, {R_i}, gamma>` maps onto it like this:
//!
//! | paper | here |
//! |---|---|
//! | agents `E` | `spec().agents`, indices `0..n_agents()` |
//! | `O_i`, `Omega_i(s)` | [`AgentSpec::observation`], [`Env::observe`] |
//! | `A_i` (hybrid `{a^c, a^d}`) | [`AgentSpec::action`] ([`ActionSpace`]), [`Action`] |
//! | `R_i(s, a, s'; c_i) = sum_k c_ik R_k + r_fail` | [`Env::reward_components`], [`Env::fixed_reward`], [`reward`] |
//! | character `c_i in C subset R^K` | [`AgentSpec::default_character`], names in [`EnvSpec::reward_components`] |
//! | the agents `i` can see | [`Env::visible_agents`] |
//! | mental simulation `D` | [`Env::fork`] plus [`Env::null_action`] |
//!
//! ## Rules every backend keeps
//!
//! * **Reward components, not rewards.** After each step an agent has `K` components (the same `K`
//!   names for every agent of a backend) and one fixed term. The harness forms
//!   `R = c . components + fixed`; with [`AgentSpec::default_character`] that equals the original
//!   environment's reward. Because `R` is linear in `c`, a stored transition can be relabelled with
//!   any character.
//! * **Hybrid actions.** An [`Action`] has a continuous vector (empty when the space has no box) and
//!   an optional discrete value in `{start..start+n-1}`. The paper's `{-W..W}` is
//!   [`DiscreteSpace::symmetric`]`(W)`.
//! * **Errors, not panics.** A wrong number of actions, a wrong length, a NaN, a value out of range,
//!   stepping a finished episode: each is an [`EnvError`] that names the agent, the field and what
//!   is allowed. A failed step changes nothing.
//! * **Determinism.** `reset(seed)` followed by the same actions gives the same trajectory bit for
//!   bit, whatever the thread count. `set_state(state())` restores a state exactly.
//! * **Forking.** [`Env::fork`] returns an independent copy (same state, same random stream) that
//!   steps without touching the original.
//! * **Episodes.** Each agent is terminated or truncated on its own ([`Env::status`]); once every
//!   agent is, the episode is finished and `step` returns [`EnvError::EpisodeFinished`].
//!
//! ## A worked example
//!
//! [`toy::LineWorld`] is a complete small backend: agents on a line move toward their own goal.
//!
//! ```
//! use eftb_api::{reward, toy::LineWorld, Action, Env};
//!
//! let mut env = LineWorld::new(2, 20);
//! env.reset(7).unwrap();
//! let spec = env.spec().clone();
//! assert_eq!(spec.reward_components, ["progress", "effort"]);
//!
//! // A character weighting progress over effort, the same for both agents.
//! let character = [1.0, 0.1];
//! let mut obs = vec![0.0; spec.agents[0].observation.dim()];
//! let mut total = [0.0f32; 2];
//! while !env.is_finished() {
//!     let actions: Vec<Action> = (0..env.n_agents())
//!         .map(|i| {
//!             env.observe(i, &mut obs);
//!             // obs[0] is the signed distance to the goal: step toward it.
//!             Action::new(vec![obs[0].clamp(-1.0, 1.0)], Some(0))
//!         })
//!         .collect();
//!     env.step(&actions).unwrap();
//!     for i in 0..env.n_agents() {
//!         total[i] += reward(&character, env.reward_components(i), env.fixed_reward(i));
//!     }
//! }
//!
//! // Bad input is a typed error that names the problem, and changes nothing.
//! env.reset(7).unwrap();
//! let err = env.step(&[Action::new(vec![f32::NAN], Some(0)), Action::new(vec![0.0], Some(0))]);
//! assert!(err.unwrap_err().to_string().contains("not finite"));
//!
//! // A fork steps without touching the original.
//! let mut twin = env.fork();
//! twin.step(&[Action::new(vec![1.0], Some(1)), Action::new(vec![1.0], Some(0))]).unwrap();
//! assert_eq!(env.step_count(), 0);
//! assert_eq!(twin.step_count(), 1);
//! ```
//!
//! ## Compatibility: what breaks a backend
//!
//! This crate has its own version (`envs/api/Cargo.toml`), following semver with the 0.x rule
//! (a breaking change bumps the minor number, anything else the patch number); every version's
//! changes are in `envs/api/CHANGELOG.md`. A backend written outside the workspace against one
//! version compiles, and behaves, against any later version with the same minor number.
//!
//! **Not breaking** (a backend keeps compiling and keeps its meaning):
//! * a new **optional field** on [`EnvSpec`] or [`AgentSpec`]: both are `#[non_exhaustive]` and
//!   built with [`EnvSpec::new`] / [`AgentSpec::new`], so the field gets its default there and a
//!   `with_*` method to set it, and deserialising reads its absence as the default
//!   (`#[serde(default)]`, so older JSON still loads);
//! * a new **provided method** on [`Env`] whose default keeps the old behaviour (a capability
//!   that returns `None`, a fused call that makes the per-agent calls);
//! * new free functions, types, modules, scenarios, conformance helpers, documentation.
//!
//! **Breaking** (a minor-version bump and a CHANGELOG entry saying what a backend must change):
//! * a new **required method** on [`Env`] (no default), or a changed signature of any method;
//! * a new **required field** (one without a sensible default: a new constructor argument), a
//!   removed or renamed field, or a field whose type changes;
//! * a new field on a struct that is built by literal, i.e. not `#[non_exhaustive]`: [`Action`],
//!   [`ActionSpace`], [`BoxSpace`], [`DiscreteSpace`], [`AgentStatus`], [`Collect`],
//!   [`Scenario`], [`ParamSpec`]; and a new variant of [`EnvError`] (matched exhaustively);
//! * a changed **rule** of the contract (what the reward components mean, the determinism or
//!   fork guarantees, the episode rules) or a stricter [`conformance`] check a correct backend
//!   of the previous version could fail;
//! * a changed **serialized form**: a spec or action whose JSON differs for the same value, or
//!   JSON written by an earlier version that no longer loads.

#![warn(missing_docs)]

pub mod capability;
pub mod conformance;
pub mod error;
pub mod params;
mod scenario;
pub mod seed;
pub mod space;
mod spec;
pub mod toy;

pub use capability::{xml_escape, AgentMark, Behaviour, Kinematic, Render, SvgAnimation, Trace};
pub use error::EnvError;
pub use params::{parse_params, ParamReader, ParamSpec, Params};
pub use scenario::{MakeFn, Scenario};
pub use space::{describe_box, ActionSpace, BoxSpace, DiscreteSpace};
pub use spec::{AgentSpec, EnvSpec};

use serde::{Deserialize, Serialize};

/// One agent's action: the continuous part (empty when the space has none) and the discrete part.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// One value per dimension of the space's box, each finite and within its bounds; empty
    /// when the space has no box.
    pub continuous: Vec<f32>,
    /// A value in `{start..start+n-1}` of the space's [`DiscreteSpace`]; `None` exactly when
    /// the space has no discrete part.
    pub discrete: Option<i32>,
}

impl Action {
    /// A hybrid action (both parts given; pass `vec![]` or `None` for a part the space lacks).
    pub fn new(continuous: Vec<f32>, discrete: Option<i32>) -> Self {
        Self {
            continuous,
            discrete,
        }
    }

    /// An action for a space with only a box (no discrete part).
    pub fn continuous(continuous: Vec<f32>) -> Self {
        Self {
            continuous,
            discrete: None,
        }
    }

    /// An action for a space with only a discrete part (empty continuous vector).
    pub fn discrete(d: i32) -> Self {
        Self {
            continuous: Vec::new(),
            discrete: Some(d),
        }
    }
}

/// Write the one-hot id of `agent` among `n` agents into `out` (length `n`): the input a
/// parameter-shared network uses to tell agents apart.
pub fn one_hot(agent: usize, n: usize, out: &mut [f32]) {
    debug_assert_eq!(out.len(), n);
    out.fill(0.0);
    if agent < n {
        out[agent] = 1.0;
    }
}

/// Whether an agent's episode has ended, and how.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AgentStatus {
    /// Ended by the task (a crash, a capture, a goal).
    pub terminated: bool,
    /// Cut off by the time limit.
    pub truncated: bool,
}

impl AgentStatus {
    /// Terminated or truncated: the agent takes no further part, and its actions are ignored.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// `R = c . components + fixed`, the paper's character-weighted reward.
#[inline]
pub fn reward(character: &[f32], components: &[f32], fixed: f32) -> f32 {
    debug_assert_eq!(character.len(), components.len());
    character
        .iter()
        .zip(components)
        .map(|(c, r)| c * r)
        .sum::<f32>()
        + fixed
}

/// Where [`Env::step_collect`] writes one step's per-agent outputs (agent-major; `K` reward
/// components per agent).
pub struct Collect<'a> {
    /// `[N, K]`: every agent's reward components.
    pub components: &'a mut [f32],
    /// `[N]`: every agent's fixed reward term.
    pub fixed: &'a mut [f32],
    /// `[N]`: every agent's reward under its character ([`reward`]).
    pub rewards: &'a mut [f32],
    /// `[N]`: every agent's [`AgentStatus::terminated`].
    pub terminated: &'a mut [bool],
    /// `[N]`: every agent's [`AgentStatus::truncated`].
    pub truncated: &'a mut [bool],
}

/// The MA-POMDP contract. See the [crate docs](crate) for the rules and a worked example.
pub trait Env: Send {
    /// The environment's agents, spaces, reward components and parameters.
    fn spec(&self) -> &EnvSpec;

    /// Start an episode from a random initial state drawn from `seed`. The seed also starts the
    /// stream of any stochastic dynamics, so the same seed and actions give the same episode.
    fn reset(&mut self, seed: u64) -> Result<(), EnvError>;

    /// Start an episode from an explicit state (as [`Env::state`] writes it, JSON). The random
    /// stream for stochastic dynamics is part of the state where a backend has one.
    fn set_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError>;

    /// The full current state as JSON; `set_state(&state())` restores it exactly.
    fn state(&self) -> serde_json::Value;

    /// Advance one step with one action per agent (agents that are done take any valid action,
    /// for example [`Env::null_action`]; it is ignored). A failed step changes nothing.
    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError>;

    /// Write agent `agent`'s observation `Omega_agent(s)` of the current state into `out`, which
    /// must have the observation space's length.
    fn observe(&self, agent: usize, out: &mut [f32]);

    /// The reward components agent `agent` received on the last step (`K` values; zeros before
    /// the first step).
    fn reward_components(&self, agent: usize) -> &[f32];

    /// The fixed reward term (e.g. `r_fail`) agent `agent` received on the last step.
    fn fixed_reward(&self, agent: usize) -> f32;

    /// Whether agent `agent` is terminated or truncated.
    fn status(&self, agent: usize) -> AgentStatus;

    /// The agents that `agent` observes now (never itself), in a stable order. Their
    /// observations are [`Env::observe`] of each.
    fn visible_agents(&self, agent: usize, out: &mut Vec<usize>);

    /// The paper's empty action: what an agent does when it "does nothing".
    fn null_action(&self, agent: usize) -> Action;

    /// An independent copy that steps without touching `self`.
    fn fork(&self) -> Box<dyn Env>;

    /// Steps taken since the episode started.
    fn step_count(&self) -> usize;

    /// The concrete backend, for code inside a backend's own crate that knows it. The harness
    /// does not use it: backend extras are capabilities ([`Env::render`], [`Env::trace`],
    /// [`Env::kinematic`], [`Env::behaviour`]). Backends keep the default `None` unless they need it.
    fn as_any(&self) -> Option<&dyn std::any::Any> {
        None
    }

    /// The global state `s_t` for centralised training, written into `out` (length
    /// [`EnvSpec::state_dim`]). The default is every agent's observation, concatenated in agent
    /// order; a backend with a state of its own (a ParallelEnv's `state()`) gives that and sets
    /// [`EnvSpec::global_state_dim`].
    fn global_state(&self, out: &mut [f32]) {
        let mut at = 0;
        for (i, a) in self.spec().agents.iter().enumerate() {
            let d = a.observation.dim();
            self.observe(i, &mut out[at..at + d]);
            at += d;
        }
    }

    /// Which discrete choices agent `agent` may take now: `out[k]` for the value
    /// `start + k` of its discrete space (length `n`). The default allows everything; a
    /// backend that restricts choices (SMAC-like unit actions) refuses a masked one in `step`
    /// with [`EnvError::MaskedAction`] (see [`Env::check_mask`]).
    fn action_mask(&self, agent: usize, out: &mut [bool]) {
        let _ = agent;
        out.fill(true);
    }

    /// Whether [`Env::action_mask`] can refuse choices (SMAX's unit actions, the masked
    /// `toy/line`): what a learner that honours masks relies on, and what `eftb envs` lists.
    /// Default: `false` (everything is always allowed).
    fn has_action_masks(&self) -> bool {
        false
    }

    /// Named per-episode metrics a backend reports about the episode so far (for example
    /// `collisions` or `won`), in a stable order. The default reports none.
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        Vec::new()
    }

    /// Pictures of the state ([`Render`]), where the backend draws them. Default: `None`.
    fn render(&self) -> Option<&dyn Render> {
        None
    }

    /// Per-step trace rows ([`Trace`]), where the backend writes them. Default: `None`.
    fn trace(&self) -> Option<&dyn Trace> {
        None
    }

    /// A fast approximate mental simulator ([`Kinematic`], the driving world's one-step
    /// kinematic `D`), where the backend has one. Default: `None`.
    fn kinematic(&self) -> Option<&dyn Kinematic> {
        None
    }

    /// Per-step behaviour measures and a per-step reward ceiling ([`Behaviour`]), where the
    /// backend has them. Default: `None`.
    fn behaviour(&self) -> Option<&dyn Behaviour> {
        None
    }

    /// The character space the scenario's own training draws characters from, as the JSON a
    /// character space is written in (`{"kind": "box", "low": [...], "high": [...]}`, `"union"`
    /// of boxes, or `"finite"` points; see `eftb_baselines::character`). The harness uses it
    /// where a run gives no `--space`. Default: `None` (the harness's `[0, 1]^K`).
    fn character_space(&self) -> Option<serde_json::Value> {
        None
    }

    // ---- provided ----

    /// The names of the optional capabilities this environment offers (`render`, `trace`,
    /// `kinematic`, `behaviour`), for listings and error messages.
    fn capabilities(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.render().is_some() {
            v.push("render");
        }
        if self.trace().is_some() {
            v.push("trace");
        }
        if self.kinematic().is_some() {
            v.push("kinematic");
        }
        if self.behaviour().is_some() {
            v.push("behaviour");
        }
        v
    }

    /// Check the discrete parts of a joint action against [`Env::action_mask`], for backends
    /// that restrict choices (call it from `step` before changing anything).
    fn check_mask(&self, actions: &[Action]) -> Result<(), EnvError> {
        let mut mask = Vec::new();
        for (i, (a, s)) in actions.iter().zip(&self.spec().agents).enumerate() {
            if let (Some(d), Some(v)) = (s.action.discrete, a.discrete) {
                if self.status(i).done() {
                    continue;
                }
                mask.clear();
                mask.resize(d.n as usize, true);
                self.action_mask(i, &mut mask);
                let k = (v - d.start) as usize;
                if k < mask.len() && !mask[k] {
                    let allowed: Vec<String> = mask
                        .iter()
                        .enumerate()
                        .filter(|(_, m)| **m)
                        .map(|(k, _)| d.value_at(k).to_string())
                        .collect();
                    return Err(EnvError::MaskedAction {
                        agent: i,
                        value: v,
                        allowed: allowed.join(", "),
                    });
                }
            }
        }
        Ok(())
    }

    /// `N`, the number of agents in [`Env::spec`] (fixed for the environment's life).
    fn n_agents(&self) -> usize {
        self.spec().agents.len()
    }

    /// Whether every agent is terminated or truncated.
    fn is_finished(&self) -> bool {
        (0..self.n_agents()).all(|i| self.status(i).done())
    }

    /// The agent's last reward under a character.
    fn reward_with(&self, agent: usize, character: &[f32]) -> f32 {
        reward(
            character,
            self.reward_components(agent),
            self.fixed_reward(agent),
        )
    }

    /// The agent's last reward under its default character (the original environment's reward).
    fn default_reward(&self, agent: usize) -> f32 {
        let c = &self.spec().agents[agent].default_character;
        reward(c, self.reward_components(agent), self.fixed_reward(agent))
    }

    /// Every agent's observation at once: agent `i`'s into the first `observation.dim()`
    /// entries of `out[i * stride..(i + 1) * stride]` (the rest of its row untouched). The
    /// default calls [`Env::observe`] per agent; a backend may override it to write them in one
    /// pass (a vectorised caller makes one call per copy instead of one per agent).
    fn observe_all(&self, stride: usize, out: &mut [f32]) {
        for (i, a) in self.spec().agents.iter().enumerate() {
            let dim = a.observation.dim();
            self.observe(i, &mut out[i * stride..i * stride + dim]);
        }
    }

    /// [`Env::step`] for a joint action that [`Env::check_actions`] has already accepted, then
    /// every agent's reward components, fixed term, reward under its character (`characters`,
    /// `[N, K]`) and status into `out`; returns whether every agent is now done
    /// ([`Env::is_finished`]). The default makes exactly those calls; a backend may override it
    /// to skip the second check of the actions and the per-agent calls (what a vectorised
    /// caller does per copy and step). The results are the same either way. Actions that were
    /// not checked may make an override panic, never misbehave otherwise.
    fn step_collect(
        &mut self,
        actions: &[Action],
        characters: &[f32],
        out: Collect<'_>,
    ) -> Result<bool, EnvError> {
        self.step(actions)?;
        let k = self.spec().n_components();
        let mut finished = true;
        for i in 0..self.n_agents() {
            let c = self.reward_components(i);
            let f = self.fixed_reward(i);
            out.components[i * k..(i + 1) * k].copy_from_slice(c);
            out.fixed[i] = f;
            out.rewards[i] = reward(&characters[i * k..(i + 1) * k], c, f);
            let st = self.status(i);
            out.terminated[i] = st.terminated;
            out.truncated[i] = st.truncated;
            finished &= st.done();
        }
        Ok(finished)
    }

    /// Check a joint action against the spaces, without stepping.
    fn check_actions(&self, actions: &[Action]) -> Result<(), EnvError> {
        let spec = self.spec();
        if actions.len() != spec.agents.len() {
            return Err(EnvError::ActionCount {
                expected: spec.agents.len(),
                got: actions.len(),
            });
        }
        for (i, (a, s)) in actions.iter().zip(&spec.agents).enumerate() {
            s.action.check(i, a)?;
        }
        Ok(())
    }
}
