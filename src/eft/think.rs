//! Episodic future thinking (the paper's Algorithm 3).
//!
//! At each step a thinking agent `i` (1) predicts each visible agent's action
//! `a_hat_j = pi(o_j; c_hat_j)` with the shared policy, (2) imagines its next observation
//! `o_hat_{t+1,i} = D(o_t, a_hat_{-i}, a_i = null)`, and (3) acts `a_i = pi(o_hat_{t+1,i}; c_i)`.
//!
//! The characters `c_hat_j` depend on the method: `proposed` infers them (Algorithm 2) from
//! trajectories observed in a separate observation episode of the same society (the paper ran
//! inference as an offline step too; here it runs for real, on observations with optional
//! noise); `fce` assumes every other agent shares my character; `oracle` reads the true ones;
//! `without` does not think ahead (the plain policy on my own observation).
//!
//! `D exact` forks the environment and steps the fork once with the predicted actions (visible
//! agents), the null action for me and for agents I do not see. A backend-specific one-step
//! approximation (the authors' kinematic `D`) plugs in through [`Imagination`].

use std::collections::BTreeMap;

use eftb_api::{Action, Env, EnvError};
use eftb_baselines::runner::{run_episode as run, EpisodeAgent, Hooked, OnState, StepView};
use eftb_baselines::{CharacterSpace, Memory, Policy, Scratch};
use serde::{Deserialize, Serialize};

use super::infer::{infer_character, InferConfig, Observer};

pub use eftb_baselines::runner::group_characters;

/// Which characters the thinking agent assigns to the others.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Infer each visible agent's character from an observation episode (Algorithm 2), then think ahead with it.
    Proposed,
    /// False consensus effect: assume every other agent shares my character.
    Fce,
    /// No thinking ahead: the plain policy on my own observation (the baseline).
    Without,
    /// Think ahead with the others' true characters (inference without error).
    Oracle,
}

impl Method {
    /// The name suites and `--method` take.
    pub fn name(self) -> &'static str {
        match self {
            Method::Proposed => "proposed",
            Method::Fce => "fce",
            Method::Without => "without",
            Method::Oracle => "oracle",
        }
    }

    /// Inverse of [`Method::name`]; anything else is an error listing the four.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "proposed" => Ok(Method::Proposed),
            "fce" => Ok(Method::Fce),
            "without" => Ok(Method::Without),
            "oracle" => Ok(Method::Oracle),
            _ => Err(format!(
                "method `{s}`: allowed proposed, fce, without, oracle"
            )),
        }
    }
}

/// The mental simulator `D`: my imagined next observation, given the others' predicted actions.
pub trait Imagination: Sync {
    /// `predicted` holds `(agent, action)` for the agents I see; write my imagined next
    /// observation into `out`.
    fn imagine(
        &self,
        env: &dyn Env,
        me: usize,
        predicted: &[(usize, Action)],
        out: &mut [f32],
    ) -> Result<(), EnvError>;

    /// Its name as `--imagination` takes it (`exact`, `kinematic`).
    fn name(&self) -> &'static str;
}

/// `D exact`: fork the world and step it once.
pub struct ExactImagination;

impl Imagination for ExactImagination {
    fn imagine(
        &self,
        env: &dyn Env,
        me: usize,
        predicted: &[(usize, Action)],
        out: &mut [f32],
    ) -> Result<(), EnvError> {
        let mut twin = env.fork();
        let mut joint: Vec<Action> = (0..env.n_agents()).map(|j| env.null_action(j)).collect();
        for (j, a) in predicted {
            if *j != me {
                joint[*j] = a.clone();
            }
        }
        twin.step(&joint)?;
        twin.observe(me, out);
        Ok(())
    }

    fn name(&self) -> &'static str {
        "exact"
    }
}

/// Who thinks ahead in a society.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Thinkers {
    /// Agent 0 thinks; the others act on the multi-character policy (the paper's setting).
    One,
    /// Every agent thinks ahead.
    All,
}

impl Thinkers {
    /// The name the command line and suites take (`one`, `all`).
    pub fn name(self) -> &'static str {
        match self {
            Self::One => "one",
            Self::All => "all",
        }
    }
}

/// One evaluation of a society: true characters, who thinks, and how.
pub struct Society<'a> {
    /// The multi-character policy every agent acts with.
    pub policy: &'a dyn Policy,
    /// True character of every agent.
    pub characters: Vec<Vec<f32>>,
    /// Who thinks ahead.
    pub thinkers: Thinkers,
    /// Which characters the thinkers assign to the others.
    pub method: Method,
    /// The mental simulator D the thinkers use.
    pub imagination: &'a dyn Imagination,
    /// Where inferred characters are projected (the training space).
    pub space: &'a CharacterSpace,
    /// Inference settings of `proposed` (unused by the other methods).
    pub infer: InferConfig,
    /// Steps of the observation episode that feeds inference (`proposed` only).
    pub observe_steps: usize,
    /// Std of the Gaussian noise on observed observations.
    pub noise: f32,
    /// With `without`, the would-be thinkers act with this policy instead of the shared
    /// multi-character one (e.g. plain TD3, the paper's "without EFT" learner, or any other
    /// learner's policy).
    pub without_policy: Option<&'a dyn Policy>,
}

/// The characters inferred for each observed agent, by agent.
pub type Inferred = BTreeMap<usize, Vec<f32>>;

/// What an evaluated episode produced.
#[derive(Clone, Debug, PartialEq)]
pub struct SocietyResult {
    /// Return of every agent under its own character.
    pub returns: Vec<f32>,
    /// Return of every agent under its default character (the original environment's reward).
    pub default_returns: Vec<f32>,
    /// Whether each agent thought ahead.
    pub thinking: Vec<bool>,
    /// The characters the thinkers assigned to each agent (`proposed`: inferred).
    pub assumed: BTreeMap<usize, Vec<f32>>,
    /// Agents never seen in the observation episode (given my own character instead).
    pub unseen: usize,
    /// Agents whose observed trajectory gave a flat likelihood (`proposed`: the gradient with
    /// respect to the character 0 everywhere, e.g. every action saturated), so the thinkers
    /// assumed the start point of inference for them ([`super::infer::InferResult::flat`]).
    pub flat: Vec<usize>,
}

impl<'a> Society<'a> {
    fn is_thinker(&self, i: usize) -> bool {
        match self.thinkers {
            Thinkers::One => i == 0,
            Thinkers::All => true,
        }
    }

    /// Run the observation episode (seeded `seed`) and infer every agent a thinker saw. The
    /// inferred characters are shared between thinkers when every agent thinks (an agent's
    /// behaviour is the same whoever watches it).
    pub fn infer_characters(
        &self,
        env: &mut dyn Env,
        seed: u64,
        on_iteration: impl FnMut(),
    ) -> Result<BTreeMap<usize, Vec<f32>>, EnvError> {
        self.infer_characters_and_flat(env, seed, on_iteration)
            .map(|(c, _)| c)
    }

    /// [`Society::infer_characters`], with the agents whose likelihood was flat (their
    /// character is the start point of inference; [`super::infer::InferResult::flat`]).
    pub fn infer_characters_and_flat(
        &self,
        env: &mut dyn Env,
        seed: u64,
        mut on_iteration: impl FnMut(),
    ) -> Result<(Inferred, Vec<usize>), EnvError> {
        let model = self.policy.character_model().ok_or_else(|| {
            EnvError::state("inference", "the policy is not character-conditioned")
        })?;
        let n = env.n_agents();
        let mut watch = Watch {
            soc: self,
            observers: (0..n)
                .filter(|&i| self.is_thinker(i))
                .map(|i| Observer::new(i, self.noise, crate::seed::derive(seed, 1000 + i as u64)))
                .collect(),
            scratch: Scratch::default(),
            memory: Memory::for_policy(self.policy),
        };
        run(env, seed, self.observe_steps, &self.characters, &mut watch)?;
        // Pool each observed agent's trajectory: the first thinker that saw it most.
        let mut pooled: BTreeMap<usize, super::infer::Trajectory> = BTreeMap::new();
        for o in watch.observers {
            for (j, t) in o.trajectories {
                let better = pooled.get(&j).is_none_or(|p| t.len() > p.len());
                if better {
                    pooled.insert(j, t);
                }
            }
        }
        let mut out = BTreeMap::new();
        let mut flat = Vec::new();
        for (j, traj) in pooled {
            let cfg = InferConfig {
                seed: crate::seed::derive(self.infer.seed, j as u64),
                ..self.infer.clone()
            };
            let r = infer_character(model, j, &traj, self.space, &cfg, &mut on_iteration)
                .map_err(|e| EnvError::state("inference", e))?;
            if r.flat {
                flat.push(j);
            }
            out.insert(j, r.character);
        }
        Ok((out, flat))
    }

    /// One evaluated episode (reset with `seed`) of at most `max_steps` steps.
    /// `inferred` is required for `proposed` (from [`Society::infer_characters`]).
    pub fn run_episode(
        &self,
        env: &mut dyn Env,
        seed: u64,
        max_steps: usize,
        inferred: Option<&BTreeMap<usize, Vec<f32>>>,
    ) -> Result<SocietyResult, EnvError> {
        self.run_episode_watched(env, seed, max_steps, inferred, &mut |_| Ok(()))
    }

    /// [`Society::run_episode`], with `on_state` called on the environment after the reset
    /// and after every step ([`Hooked`]); the episode is the same.
    pub fn run_episode_watched(
        &self,
        env: &mut dyn Env,
        seed: u64,
        max_steps: usize,
        inferred: Option<&BTreeMap<usize, Vec<f32>>>,
        on_state: OnState<'_>,
    ) -> Result<SocietyResult, EnvError> {
        let n = env.n_agents();
        let thinking: Vec<bool> = (0..n)
            .map(|i| self.method != Method::Without && self.is_thinker(i))
            .collect();
        let agent = Think {
            soc: self,
            inferred,
            thinking: &thinking,
            unseen: Default::default(),
            visible: Vec::new(),
            imagined: Vec::new(),
            scratch: Scratch::default(),
            memory: Memory::for_policy(self.policy),
            without_memory: None,
            fork: Memory::default(),
            imagined_hidden: Vec::new(),
        };
        let mut hooked = Hooked::new(agent, on_state);
        let out = run(env, seed, max_steps, &self.characters, &mut hooked)?;
        let agent = hooked.inner;
        Ok(SocietyResult {
            unseen: agent.unseen.len(),
            returns: out.returns,
            default_returns: out.default_returns,
            thinking,
            flat: Vec::new(),
            assumed: inferred.cloned().unwrap_or_default(),
        })
    }
}

/// The seeds of evaluation society `s` of a run seeded `seed`, as `eftb eval` derives them
/// (every caller that evaluates societies uses these, so its numbers equal `eftb eval`'s).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EvalSeeds {
    /// Draws the society's group characters.
    pub society: u64,
    /// Seeds character inference (`proposed`).
    pub infer: u64,
    /// Resets the observation episode (`proposed`).
    pub observe: u64,
    /// Resets the evaluated episode.
    pub episode: u64,
}

impl EvalSeeds {
    /// The seeds of society `s` under base seed `seed`.
    pub fn of(seed: u64, s: u64) -> Self {
        let base = crate::seed::derive(seed, s);
        Self {
            society: crate::seed::derive(base, 0),
            infer: crate::seed::derive(base, 2),
            observe: crate::seed::derive(base, 3),
            episode: crate::seed::derive(base, 4),
        }
    }
}

impl Society<'_> {
    /// One evaluation of this society as `eftb eval` runs it: with `proposed`, the observation
    /// episode and inference first (seeded by `seeds.observe`; `self.infer.seed` should be
    /// `seeds.infer`), then the evaluated episode of at most `steps` steps (`seeds.episode`).
    pub fn evaluate(
        &self,
        env: &mut dyn Env,
        seeds: EvalSeeds,
        steps: usize,
    ) -> Result<SocietyResult, EnvError> {
        self.evaluate_watched(env, seeds, steps, &mut |_| Ok(()))
    }

    /// [`Society::evaluate`], with `on_state` called on the evaluated episode's states (after
    /// its reset and after every step; not during the observation episode).
    pub fn evaluate_watched(
        &self,
        env: &mut dyn Env,
        seeds: EvalSeeds,
        steps: usize,
        on_state: OnState<'_>,
    ) -> Result<SocietyResult, EnvError> {
        let (inferred, flat) = if self.method == Method::Proposed {
            let (c, flat) = self.infer_characters_and_flat(env, seeds.observe, || {})?;
            (Some(c), flat)
        } else {
            (None, Vec::new())
        };
        let mut r =
            self.run_episode_watched(env, seeds.episode, steps, inferred.as_ref(), on_state)?;
        r.flat = flat;
        Ok(r)
    }
}

/// The observation episode: everyone on the policy with its true character, the thinkers'
/// observers recording what they see.
struct Watch<'s, 'a> {
    soc: &'s Society<'a>,
    observers: Vec<Observer>,
    scratch: Scratch,
    memory: Memory,
}

impl EpisodeAgent for Watch<'_, '_> {
    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        for (i, a) in actions.iter_mut().enumerate() {
            if view.active[i] {
                *a = self.soc.policy.act_with_hidden(
                    i,
                    &view.obs[i],
                    &self.soc.characters[i],
                    self.memory.agent_mut(i),
                    None,
                    &mut self.scratch,
                );
            }
        }
        for o in self.observers.iter_mut() {
            o.record(view.env, actions);
        }
        Ok(())
    }
}

/// An evaluated episode: the thinkers think ahead (Algorithm 3), the others act on the policy.
///
/// A recurrent policy's hidden states follow what really happens: every agent's state advances
/// with its plain action on its real observation. A predicted action under an assumed character
/// and the thinker's action on its imagined observation are mental simulation, so each starts
/// from a copy of the state before the step (`fork`) and is discarded after.
struct Think<'s, 'a> {
    soc: &'s Society<'a>,
    inferred: Option<&'s BTreeMap<usize, Vec<f32>>>,
    thinking: &'s [bool],
    unseen: std::collections::BTreeSet<usize>,
    visible: Vec<usize>,
    imagined: Vec<f32>,
    scratch: Scratch,
    /// Every agent's hidden state under the shared policy.
    memory: Memory,
    /// The would-be thinkers' hidden states under `without_policy`.
    without_memory: Option<Memory>,
    /// `memory` before this step.
    fork: Memory,
    /// One forked state, advanced by an imagined action and dropped.
    imagined_hidden: Vec<f32>,
}

impl EpisodeAgent for Think<'_, '_> {
    fn act(&mut self, view: &StepView, chosen: &mut [Action]) -> Result<(), EnvError> {
        let soc = self.soc;
        let env = view.env;
        let n = view.obs.len();
        let s = &mut self.scratch;
        // Everyone's plain action first: the non-thinkers act on it, and it is also the
        // prediction when the assumed character equals the true one.
        let mut actions = chosen.to_vec();
        self.fork.clone_from(&self.memory);
        for (i, a) in actions.iter_mut().enumerate() {
            if view.active[i] {
                let h = self.memory.agent_mut(i);
                *a = soc
                    .policy
                    .act_with_hidden(i, &view.obs[i], &soc.characters[i], h, None, s);
            }
        }
        chosen.clone_from_slice(&actions);
        if let (Method::Without, Some(wp)) = (soc.method, soc.without_policy) {
            let wm = self
                .without_memory
                .get_or_insert_with(|| Memory::for_policy(wp));
            for (i, a) in chosen.iter_mut().enumerate() {
                if soc.is_thinker(i) && view.active[i] {
                    let h = wm.agent_mut(i);
                    *a = wp.act_with_hidden(i, &view.obs[i], &soc.characters[i], h, None, s);
                }
            }
        }
        #[allow(clippy::needless_range_loop)] // `chosen[i]` is written after reading others
        for i in 0..n {
            if !self.thinking[i] || !view.active[i] {
                continue;
            }
            env.visible_agents(i, &mut self.visible);
            let mut predicted = Vec::with_capacity(self.visible.len());
            for &j in &self.visible {
                if env.status(j).done() {
                    continue;
                }
                let c_hat: &[f32] = match soc.method {
                    Method::Oracle => &soc.characters[j],
                    Method::Fce => &soc.characters[i],
                    Method::Proposed => match self.inferred.and_then(|m| m.get(&j)) {
                        Some(c) => c,
                        None => {
                            self.unseen.insert(j);
                            &soc.characters[i]
                        }
                    },
                    Method::Without => unreachable!("without does not think"),
                };
                let a = if c_hat == soc.characters[j].as_slice() {
                    actions[j].clone()
                } else {
                    self.imagined_hidden.clear();
                    self.imagined_hidden.extend_from_slice(self.fork.agent(j));
                    let h = &mut self.imagined_hidden;
                    soc.policy
                        .act_with_hidden(j, &view.obs[j], c_hat, h, None, s)
                };
                predicted.push((j, a));
            }
            self.imagined.resize(soc.policy.obs_dim(i), 0.0);
            soc.imagination
                .imagine(env, i, &predicted, &mut self.imagined)?;
            if let Some(k) = self.imagined.iter().position(|v| !v.is_finite()) {
                return Err(EnvError::NonFiniteOutput {
                    step: view.step,
                    agent: i,
                    quantity: format!(
                        "imagined next observation[{k}] ({} imagination)",
                        soc.imagination.name()
                    ),
                    value: self.imagined[k],
                });
            }
            self.imagined_hidden.clear();
            self.imagined_hidden.extend_from_slice(self.fork.agent(i));
            chosen[i] = soc.policy.act_with_hidden(
                i,
                &self.imagined,
                &soc.characters[i],
                &mut self.imagined_hidden,
                None,
                s,
            );
        }
        Ok(())
    }
}
