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
use eftb_baselines::nn::MlpCache;
use eftb_baselines::td3::Policy;
use eftb_baselines::CharacterSpace;
use serde::{Deserialize, Serialize};

use super::infer::{infer_character, InferConfig, Observer};

/// Which characters the thinking agent assigns to the others.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    Proposed,
    Fce,
    Without,
    Oracle,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Proposed => "proposed",
            Method::Fce => "fce",
            Method::Without => "without",
            Method::Oracle => "oracle",
        }
    }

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

/// One evaluation of a society: true characters, who thinks, and how.
pub struct Society<'a> {
    pub policy: &'a Policy,
    /// True character of every agent.
    pub characters: Vec<Vec<f32>>,
    pub thinkers: Thinkers,
    pub method: Method,
    pub imagination: &'a dyn Imagination,
    /// Where inferred characters are projected (the training space).
    pub space: &'a CharacterSpace,
    pub infer: InferConfig,
    /// Steps of the observation episode that feeds inference (`proposed` only).
    pub observe_steps: usize,
    /// Std of the Gaussian noise on observed observations.
    pub noise: f32,
    /// With `without`, the would-be thinkers act with this policy instead of the shared
    /// multi-character one (e.g. plain TD3, the paper's "without EFT" learner).
    pub without_policy: Option<&'a Policy>,
}

/// What an evaluated episode produced.
#[derive(Clone, Debug, PartialEq)]
pub struct SocietyResult {
    /// Return of every agent under its own character.
    pub returns: Vec<f32>,
    /// Whether each agent thought ahead.
    pub thinking: Vec<bool>,
    /// The characters the thinkers assigned to each agent (`proposed`: inferred).
    pub assumed: BTreeMap<usize, Vec<f32>>,
    /// Agents never seen in the observation episode (given my own character instead).
    pub unseen: usize,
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
        mut on_iteration: impl FnMut(),
    ) -> Result<BTreeMap<usize, Vec<f32>>, EnvError> {
        env.reset(seed)?;
        let n = env.n_agents();
        let mut observers: Vec<Observer> = (0..n)
            .filter(|&i| self.is_thinker(i))
            .map(|i| Observer::new(i, self.noise, crate::seed::derive(seed, 1000 + i as u64)))
            .collect();
        let mut obs = vec![0.0; self.policy.obs_dim];
        let mut cache = MlpCache::default();
        let mut steps = 0;
        while !env.is_finished() && steps < self.observe_steps {
            let actions: Vec<Action> = (0..n)
                .map(|i| {
                    if env.status(i).done() {
                        env.null_action(i)
                    } else {
                        env.observe(i, &mut obs);
                        self.policy.act(&obs, &self.characters[i], &mut cache)
                    }
                })
                .collect();
            for o in observers.iter_mut() {
                o.record(env, self.policy, &actions);
            }
            env.step(&actions)?;
            steps += 1;
        }
        // Pool each observed agent's trajectory: the first thinker that saw it most.
        let mut pooled: BTreeMap<usize, super::infer::Trajectory> = BTreeMap::new();
        for o in observers {
            for (j, t) in o.trajectories {
                let better = pooled.get(&j).is_none_or(|p| t.len() > p.len());
                if better {
                    pooled.insert(j, t);
                }
            }
        }
        let mut out = BTreeMap::new();
        for (j, traj) in pooled {
            let cfg = InferConfig {
                seed: crate::seed::derive(self.infer.seed, j as u64),
                ..self.infer.clone()
            };
            let r = infer_character(self.policy, &traj, self.space, &cfg, &mut on_iteration)
                .map_err(|e| EnvError::state("inference", e))?;
            out.insert(j, r.character);
        }
        Ok(out)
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
        env.reset(seed)?;
        let n = env.n_agents();
        let od = self.policy.obs_dim;
        let mut obs = vec![0.0; od];
        let mut imagined = vec![0.0; od];
        let mut cache = MlpCache::default();
        let mut returns = vec![0.0; n];
        let mut visible = Vec::new();
        let mut unseen = std::collections::BTreeSet::new();
        let thinking: Vec<bool> = (0..n)
            .map(|i| self.method != Method::Without && self.is_thinker(i))
            .collect();
        let mut steps = 0;
        while !env.is_finished() && steps < max_steps {
            // Everyone's plain action first: the non-thinkers act on it, and it is also the
            // prediction when the assumed character equals the true one.
            let mut actions = Vec::with_capacity(n);
            for i in 0..n {
                if env.status(i).done() {
                    actions.push(env.null_action(i));
                } else {
                    env.observe(i, &mut obs);
                    actions.push(self.policy.act(&obs, &self.characters[i], &mut cache));
                }
            }
            let mut chosen = actions.clone();
            if let (Method::Without, Some(wp)) = (self.method, self.without_policy) {
                for (i, a) in chosen.iter_mut().enumerate() {
                    if self.is_thinker(i) && !env.status(i).done() {
                        env.observe(i, &mut obs);
                        *a = wp.act(&obs, &self.characters[i], &mut cache);
                    }
                }
            }
            for i in 0..n {
                if !thinking[i] || env.status(i).done() {
                    continue;
                }
                env.visible_agents(i, &mut visible);
                let mut predicted = Vec::with_capacity(visible.len());
                for &j in &visible {
                    if env.status(j).done() {
                        continue;
                    }
                    let c_hat: &[f32] = match self.method {
                        Method::Oracle => &self.characters[j],
                        Method::Fce => &self.characters[i],
                        Method::Proposed => match inferred.and_then(|m| m.get(&j)) {
                            Some(c) => c,
                            None => {
                                unseen.insert(j);
                                &self.characters[i]
                            }
                        },
                        Method::Without => unreachable!("without does not think"),
                    };
                    let a = if c_hat == self.characters[j].as_slice() {
                        actions[j].clone()
                    } else {
                        env.observe(j, &mut obs);
                        self.policy.act(&obs, c_hat, &mut cache)
                    };
                    predicted.push((j, a));
                }
                self.imagination
                    .imagine(env, i, &predicted, &mut imagined)?;
                chosen[i] = self.policy.act(&imagined, &self.characters[i], &mut cache);
            }
            env.step(&chosen)?;
            steps += 1;
            for (i, r) in returns.iter_mut().enumerate() {
                *r += env.reward_with(i, &self.characters[i]);
            }
        }
        Ok(SocietyResult {
            returns,
            thinking,
            assumed: inferred.cloned().unwrap_or_default(),
            unseen: unseen.len(),
        })
    }
}

/// Characters for `n_agents` agents in `groups` groups of (nearly) equal size, each group's
/// character drawn from `space` (the paper's diversity study). Returns the characters and each
/// agent's group.
pub fn group_characters(
    n_agents: usize,
    groups: usize,
    space: &CharacterSpace,
    rng: &mut impl rand::Rng,
) -> (Vec<Vec<f32>>, Vec<usize>) {
    let groups = groups.max(1);
    let chars: Vec<Vec<f32>> = (0..groups).map(|_| space.sample_vec(rng)).collect();
    let group: Vec<usize> = (0..n_agents).map(|i| i * groups / n_agents).collect();
    (group.iter().map(|&g| chars[g].clone()).collect(), group)
}
