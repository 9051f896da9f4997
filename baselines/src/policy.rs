//! What a trained learner gives back: a [`Policy`] that acts for any agent of the environment it
//! was trained on, and, for character-conditioned policies, the [`CharacterModel`] that character
//! inference (the paper's Algorithm 2) and future thinking (Algorithm 3) need.
//!
//! Consumers (`eftb eval`, `eftb infer`, the EFT agent) hold a `&dyn Policy` and never name an
//! algorithm. A policy that is not character-conditioned returns `None` from
//! [`Policy::character_model`]; commands that need one refuse it with a clear error.

use eftb_api::Action;
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::discrete_score::DiscreteScore;
use crate::nn::MlpCache;

/// Reusable buffers for acting (one per thread; a policy itself is shared read-only).
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    /// Activations of the last forward pass.
    pub cache: MlpCache,
    /// One input row as the policy builds it (`[o, id]`, and the character where it takes one).
    pub input: Vec<f32>,
    /// The policy's raw output row before it becomes an action.
    pub output: Vec<f32>,
    /// A recurrent layer's buffers for one step ([`crate::rnn::Recurrent::step`]).
    pub step: crate::rnn::StepScratch,
    /// A zero hidden state, for a recurrent policy's [`Policy::act`] (the first step).
    pub hidden: Vec<f32>,
}

impl Scratch {
    /// One agent's step of a recurrent encoder for acting: the input row in `self.input`
    /// advances `hidden` (from a zero state, discarded, when `hidden` is empty); leaves the
    /// GRU's output, the head's input, in `self.output`.
    pub fn encoder_step(&mut self, enc: &crate::rnn::RnnEncoder, hidden: &mut [f32]) {
        let z = enc.fc.forward(&self.input, 1, &mut self.cache);
        self.output.clear();
        self.output.extend_from_slice(z);
        let h: &mut [f32] = if hidden.is_empty() {
            self.hidden.clear();
            self.hidden.resize(enc.gru.state_dim(), 0.0);
            &mut self.hidden
        } else {
            hidden
        };
        enc.gru.step(&self.output, 1, h, &mut self.step);
        self.output.clear();
        self.output.extend_from_slice(&h[..enc.hidden()]);
    }
}

/// A trained policy `pi(a | o; c)` for every agent of one environment (one network per team).
pub trait Policy: Send + Sync {
    /// The registered name of the learner that made it (`eft`, `td3`, `maddpg`, ...).
    fn algo(&self) -> &str;

    /// Number of agents it acts for (the environment's `n_agents`).
    fn n_agents(&self) -> usize;

    /// Observation length of agent `agent`.
    fn obs_dim(&self, agent: usize) -> usize;

    /// `K` when the policy takes a character input, else 0.
    fn character_dim(&self) -> usize {
        0
    }

    /// The action of agent `agent` on observation `obs`. `character` is used by
    /// character-conditioned policies (length [`Policy::character_dim`]) and ignored by the
    /// others. With `explore` the policy adds its exploration (noise, sampling, epsilon);
    /// without it the action is deterministic (the mean, the arg-max).
    fn act(
        &self,
        agent: usize,
        obs: &[f32],
        character: &[f32],
        explore: Option<&mut dyn RngCore>,
        scratch: &mut Scratch,
    ) -> Action;

    /// Length of agent `agent`'s hidden state: 0 for a memoryless policy (the default). A
    /// recurrent policy acts on a hidden state that whoever runs the episode carries between
    /// steps in a [`Memory`]: zero at the agent's episode start, handed to
    /// [`Policy::act_with_hidden`] each step and updated by it in place. The state is never part
    /// of the policy (nor of its checkpoint): the policy stays shared and read-only.
    fn hidden_dim(&self, agent: usize) -> usize {
        let _ = agent;
        0
    }

    /// Whether any agent's action depends on a hidden state ([`Policy::hidden_dim`] > 0).
    fn is_recurrent(&self) -> bool {
        (0..self.n_agents()).any(|i| self.hidden_dim(i) > 0)
    }

    /// The action of agent `agent` from its hidden state `hidden` (length
    /// [`Policy::hidden_dim`]; all zeros at the agent's episode start), which the call advances
    /// to the state after this step. A memoryless policy ignores the empty `hidden` and acts as
    /// [`Policy::act`] (the default). A recurrent policy's [`Policy::act`] is the first step of
    /// an episode (a zero state, discarded after).
    fn act_with_hidden(
        &self,
        agent: usize,
        obs: &[f32],
        character: &[f32],
        hidden: &mut [f32],
        explore: Option<&mut dyn RngCore>,
        scratch: &mut Scratch,
    ) -> Action {
        let _ = hidden;
        self.act(agent, obs, character, explore, scratch)
    }

    /// [`Policy::act_masked`] from a hidden state, which the call advances (see
    /// [`Policy::act_with_hidden`]). The default calls [`Policy::act_masked`] when there is no
    /// state (a memoryless policy), else [`Policy::act_with_hidden`] without exploration,
    /// ignoring the mask as the default [`Policy::act_masked`] does.
    fn act_masked_with_hidden(
        &self,
        agent: usize,
        obs: &[f32],
        character: &[f32],
        mask: &[bool],
        hidden: &mut [f32],
        scratch: &mut Scratch,
    ) -> Action {
        if hidden.is_empty() {
            self.act_masked(agent, obs, character, mask, scratch)
        } else {
            self.act_with_hidden(agent, obs, character, hidden, None, scratch)
        }
    }

    /// The deterministic action of agent `agent` when only the discrete choices with
    /// `mask[k]` true (value `start + k`) are available now (`Env::action_mask`). Policies with
    /// a discrete head override it to choose among the allowed values; the default ignores the
    /// mask (right for policies without a discrete part and for backends that mask nothing).
    fn act_masked(
        &self,
        agent: usize,
        obs: &[f32],
        character: &[f32],
        mask: &[bool],
        scratch: &mut Scratch,
    ) -> Action {
        let _ = mask;
        self.act(agent, obs, character, None, scratch)
    }

    /// Deterministic actions for several agents at once (`obs` holds their observations one
    /// after another). The default calls [`Policy::act`] for each.
    fn act_batch(
        &self,
        agents: &[usize],
        obs: &[f32],
        characters: &[&[f32]],
        scratch: &mut Scratch,
        out: &mut Vec<Action>,
    ) {
        out.clear();
        let mut at = 0;
        for (k, &i) in agents.iter().enumerate() {
            let d = self.obs_dim(i);
            out.push(self.act(i, &obs[at..at + d], characters[k], None, scratch));
            at += d;
        }
    }

    /// Whether the society's actions of a step are chosen together ([`Policy::act_joint`]): a
    /// communicating policy, where what an agent does depends on what the others send it
    /// (ToM2C). The default is false: every agent acts on its own observation and state.
    fn acts_jointly(&self) -> bool {
        false
    }

    /// Every active agent's action of one step, chosen together: `env` is the environment
    /// before the step (who senses whom), `obs` every agent's observation and `memory` every
    /// agent's hidden state, which the call advances. Whoever runs an episode calls it instead of
    /// the per-agent methods when [`Policy::acts_jointly`]. The default acts per agent
    /// ([`Policy::act_with_hidden`]).
    #[allow(clippy::too_many_arguments)]
    fn act_joint(
        &self,
        env: &dyn eftb_api::Env,
        obs: &[Vec<f32>],
        characters: &[Vec<f32>],
        active: &[bool],
        memory: &mut Memory,
        mut explore: Option<&mut dyn RngCore>,
        scratch: &mut Scratch,
        actions: &mut [Action],
    ) {
        let _ = env;
        for (i, a) in actions.iter_mut().enumerate() {
            if active[i] {
                let rng = explore.as_mut().map(|r| &mut **r as &mut dyn RngCore);
                *a = self.act_with_hidden(
                    i,
                    &obs[i],
                    &characters[i],
                    memory.agent_mut(i),
                    rng,
                    scratch,
                );
            }
        }
    }

    /// What character inference needs, for character-conditioned policies.
    fn character_model(&self) -> Option<&dyn CharacterModel> {
        None
    }

    /// The same policy acting for a society of `trained_agent_of.len()` agents, agent `i`
    /// acting as the trained agent `trained_agent_of[i]` (one of the same team and shapes), or
    /// `None` when the policy depends on who acts (an agent-id input, a centralised part) and so
    /// cannot act for another number of agents. Lets a policy trained with one learning vehicle
    /// drive each vehicle of a larger society. The default is `None`.
    fn for_society(&self, trained_agent_of: &[usize]) -> Option<Box<dyn Policy>> {
        let _ = trained_agent_of;
        None
    }

    /// The policy as JSON, as the learner's registry entry loads it back.
    fn to_json(&self) -> serde_json::Value;
}

/// The hidden states of every agent a [`Policy`] acts for, carried between steps by whoever
/// runs the episode (the runner's [`crate::runner::PolicyAgent`], `eftb eval`, the EFT agent's
/// observation and thinking episodes). Zero at an agent's episode start ([`Memory::reset`]);
/// cloned, it is a fork (the EFT agent imagines a step from a copy and keeps its own state). For
/// a memoryless policy every state is empty and nothing is stored or copied.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Memory {
    hidden: Vec<Vec<f32>>,
}

impl Memory {
    /// Zero states, one of [`Policy::hidden_dim`] values for each of the policy's agents.
    pub fn for_policy(policy: &dyn Policy) -> Self {
        Self {
            hidden: (0..policy.n_agents())
                .map(|i| vec![0.0; policy.hidden_dim(i)])
                .collect(),
        }
    }

    /// Agent `agent`'s state back to zero (its episode starts).
    pub fn reset(&mut self, agent: usize) {
        self.hidden[agent].fill(0.0);
    }

    /// Every agent's state back to zero.
    pub fn reset_all(&mut self) {
        for h in self.hidden.iter_mut() {
            h.fill(0.0);
        }
    }

    /// Number of agents.
    pub fn n_agents(&self) -> usize {
        self.hidden.len()
    }

    /// Agent `agent`'s state (empty for a memoryless policy).
    pub fn agent(&self, agent: usize) -> &[f32] {
        &self.hidden[agent]
    }

    /// Agent `agent`'s state, to hand to [`Policy::act_with_hidden`].
    pub fn agent_mut(&mut self, agent: usize) -> &mut [f32] {
        &mut self.hidden[agent]
    }
}

/// One agent's observed trajectory: observations and the actions taken on them, in the
/// environment's own units (a policy maps them to its own action space when it scores them).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Width of one observation row.
    pub obs_dim: usize,
    /// Width of the continuous part of each action (0 when the space has none).
    pub cont_dim: usize,
    /// Whether actions have a discrete part.
    pub has_discrete: bool,
    /// `T x obs_dim`, row-major.
    pub obs: Vec<f32>,
    /// `T x cont_dim`, the continuous actions as the environment received them.
    pub cont: Vec<f32>,
    /// The discrete actions (empty when the space has none).
    pub disc: Vec<i32>,
}

impl Trajectory {
    /// An empty trajectory for observations of `obs_dim` values and actions of `cont_dim`
    /// continuous values plus a discrete choice when `has_discrete`.
    pub fn new(obs_dim: usize, cont_dim: usize, has_discrete: bool) -> Self {
        Self {
            obs_dim,
            cont_dim,
            has_discrete,
            ..Self::default()
        }
    }

    /// An empty trajectory shaped for one agent of an environment.
    pub fn for_agent(spec: &eftb_api::AgentSpec) -> Self {
        Self::new(
            spec.observation.dim(),
            spec.action.continuous.as_ref().map_or(0, |b| b.dim()),
            spec.action.discrete.is_some(),
        )
    }

    /// Steps recorded (`obs.len() / obs_dim`; 0 when `obs_dim` is 0).
    pub fn len(&self) -> usize {
        self.obs.len().checked_div(self.obs_dim).unwrap_or(0)
    }

    /// Whether no step is recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Append one step: the observation and the action taken on it.
    pub fn push(&mut self, obs: &[f32], action: &Action) {
        assert_eq!(obs.len(), self.obs_dim, "trajectory observation size");
        self.obs.extend_from_slice(obs);
        let start = self.cont.len();
        self.cont.resize(start + self.cont_dim, 0.0);
        let n = action.continuous.len().min(self.cont_dim);
        self.cont[start..start + n].copy_from_slice(&action.continuous[..n]);
        if self.has_discrete {
            self.disc.push(action.discrete.unwrap_or(0));
        }
    }

    /// Keep only the last `t` steps.
    pub fn truncate_front(&mut self, t: usize) {
        let n = self.len();
        if n > t {
            let drop = n - t;
            self.obs.drain(..drop * self.obs_dim);
            self.cont.drain(..drop * self.cont_dim);
            if self.has_discrete {
                self.disc.drain(..drop);
            }
        }
    }
}

/// The objective of character inference over one trajectory, and its gradient with respect to
/// the character, evaluated at many characters (the buffers live inside).
pub trait Likelihood {
    /// `(objective, d objective / d c)` at character `c`: the mean per step of the actions'
    /// log-likelihood under the policy with character `c`.
    fn eval(&mut self, c: &[f32], grad: &mut [f32]) -> f32;
}

/// How a character-conditioned policy scores observed behaviour.
pub trait CharacterModel: Sync {
    /// `K`.
    fn character_dim(&self) -> usize;

    /// The likelihood of `traj` as agent `agent`'s behaviour. `sigma` is the std of the
    /// Gaussian likelihood of the continuous part (in the policy's own action scale) and
    /// `discrete` how the discrete part is scored.
    fn likelihood<'a>(
        &'a self,
        agent: usize,
        traj: &'a Trajectory,
        sigma: f32,
        discrete: DiscreteScore,
    ) -> Result<Box<dyn Likelihood + 'a>, String>;

    /// The errors-in-variables likelihood of `traj` for observations seen through Gaussian noise
    /// of std `obs_noise` (per value): as [`CharacterModel::likelihood`], but continuous action
    /// dimension `d` has variance `sigma^2 + obs_noise^2 |d mu_d / d o|^2` at each step (`mu` the
    /// policy's continuous output, `o` the observation; the diagonal only, no covariance between
    /// action dimensions), and the gradient with respect to the character includes how that
    /// variance moves with it. The discrete part is scored as by
    /// [`CharacterModel::likelihood`]. With `obs_noise = 0` it equals
    /// [`CharacterModel::likelihood`] bit for bit.
    ///
    /// The default refuses: a model must give the Jacobian of its actions with respect to the
    /// observation, and its derivative with respect to the character, to offer it.
    fn likelihood_eiv<'a>(
        &'a self,
        agent: usize,
        traj: &'a Trajectory,
        sigma: f32,
        discrete: DiscreteScore,
        obs_noise: f32,
    ) -> Result<Box<dyn Likelihood + 'a>, String> {
        let _ = (agent, traj, sigma, discrete, obs_noise);
        Err("this policy does not give the Jacobian of its actions with respect to the observation (d mu / d o), which the errors-in-variables likelihood needs; use the default likelihood".into())
    }
}
