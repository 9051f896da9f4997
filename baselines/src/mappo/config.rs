//! MAPPO / IPPO hyperparameters and their checks.
//!
//! Defaults follow the on-policy MAPPO code of Yu et al. 2022 for MPE spread (`train_mpe.sh`,
//! `config.py`) unless noted: hidden 64 x 2 (ReLU), lr 7e-4 for actor and critic, Adam eps 1e-5,
//! 10 PPO epochs over 1 minibatch, clip 0.2, clipped value loss with the same 0.2, Huber value
//! loss (delta 10), value normalisation, entropy 0.01, gamma 0.99, GAE lambda 0.95, grad-norm 10,
//! log-std initialised at 0 and the actor's output layer scaled by 0.01. One deviation: 32
//! parallel episodes per batch instead of 128 rollout threads, so that the 300k-frame budget of
//! `../shared/BASELINES.md` is 375 iterations rather than 94 (see the module docs).

use serde::{Deserialize, Serialize};

use crate::learner::LearnerError;
use crate::rnn::AgentKind;

/// Hyperparameters (see the module docs for their sources).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MappoConfig {
    /// The actor and critic networks: `mlp` (the default) or `rnn` (the MAPPO paper's recurrent
    /// variant: the `hidden` fc layers, a GRU as wide as the last of them (recurrent N 1), then
    /// the output layer; trained on chunks of `data_chunk_length` steps).
    pub agent: AgentKind,
    /// Steps per training chunk of `agent = "rnn"` (Yu et al.'s `data_chunk_length`, 10): the
    /// GRU is unrolled over each chunk from the hidden state stored at its start.
    pub data_chunk_length: usize,
    /// Hidden layer widths of actor and critic, ReLU (64, 64).
    pub hidden: Vec<usize>,
    /// Adam step size of the actor and its log-std (7e-4).
    pub actor_lr: f32,
    /// Adam step size of the critic (7e-4).
    pub critic_lr: f32,
    /// Adam's `eps` for all three optimisers (1e-5, Yu et al.'s `opti_eps`).
    pub adam_eps: f32,
    /// Episodes collected in parallel per iteration (one environment copy each).
    pub n_envs: usize,
    /// PPO epochs over each batch.
    pub epochs: usize,
    /// Minibatches per epoch (ignored when `minibatch_size` is set).
    pub minibatches: usize,
    /// Samples (agent steps) per minibatch; `None`: the team's batch split into `minibatches`.
    pub minibatch_size: Option<usize>,
    /// Surrogate clip epsilon.
    pub clip: f32,
    /// Value clipping around the value at collection time (`None`: no clipping).
    pub value_clip: Option<f32>,
    /// Huber delta of the value loss (`None`: squared error).
    pub huber_delta: Option<f32>,
    /// Running mean/std normalisation of the value targets (Yu et al.'s ValueNorm).
    pub value_norm: bool,
    /// Weight of the entropy bonus in the actor's loss (0.01).
    pub entropy_coef: f32,
    /// Weight of the value loss (1).
    pub value_coef: f32,
    /// Discount (0.99; unlike the off-policy learners, not taken from the environment).
    pub gamma: f32,
    /// GAE's `lambda` (0.95).
    pub gae_lambda: f32,
    /// Gradient-norm clip of each network, applied separately to actor and critic (10).
    pub max_grad_norm: f32,
    /// One-hot agent id as an extra actor and critic input.
    pub agent_id: bool,
    /// Initial log-std of the Gaussian (continuous part).
    pub log_std_init: f32,
    /// Scale of the actor's initial output layer (Yu et al. use an orthogonal init of gain 0.01).
    pub actor_out_gain: f32,
    /// Normalise advantages over each team's batch.
    pub adv_norm: bool,
    /// Testing only: make this update's actor loss NaN (fault injection for the NaN guard).
    pub fault_nan_at_update: Option<usize>,
}

impl Default for MappoConfig {
    fn default() -> Self {
        Self {
            agent: AgentKind::Mlp,
            data_chunk_length: 10,
            hidden: vec![64, 64],
            actor_lr: 7e-4,
            critic_lr: 7e-4,
            adam_eps: 1e-5,
            n_envs: 32,
            epochs: 10,
            minibatches: 1,
            minibatch_size: None,
            clip: 0.2,
            value_clip: Some(0.2),
            huber_delta: Some(10.0),
            value_norm: true,
            entropy_coef: 0.01,
            value_coef: 1.0,
            gamma: 0.99,
            gae_lambda: 0.95,
            max_grad_norm: 10.0,
            agent_id: true,
            log_std_init: 0.0,
            actor_out_gain: 0.01,
            adv_norm: true,
            fault_nan_at_update: None,
        }
    }
}

impl MappoConfig {
    /// Check ranges, naming the field and what is allowed.
    pub fn validate(&self, algo: &str) -> Result<(), LearnerError> {
        let bad = |field: &str, allowed: &str, value: String| {
            Err(LearnerError::Config {
                algo: algo.into(),
                field: field.into(),
                allowed: allowed.into(),
                value,
            })
        };
        let pos = |v: f32| v.is_finite() && v > 0.0;
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                "non-empty, every size > 0",
                format!("{:?}", self.hidden),
            );
        }
        for (f, v) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("adam_eps", self.adam_eps),
            ("clip", self.clip),
            ("max_grad_norm", self.max_grad_norm),
            ("actor_out_gain", self.actor_out_gain),
        ] {
            if !pos(v) {
                return bad(f, "a finite number > 0", v.to_string());
            }
        }
        if let Some(v) = self.value_clip {
            if !pos(v) {
                return bad("value_clip", "a finite number > 0, or none", v.to_string());
            }
        }
        if let Some(v) = self.huber_delta {
            if !pos(v) {
                return bad("huber_delta", "a finite number > 0, or none", v.to_string());
            }
        }
        for (f, v) in [
            ("n_envs", self.n_envs),
            ("epochs", self.epochs),
            ("data_chunk_length", self.data_chunk_length),
        ] {
            if v == 0 {
                return bad(f, "an integer >= 1", v.to_string());
            }
        }
        if self.minibatch_size.is_none() && self.minibatches == 0 {
            return bad("minibatches", "an integer >= 1", "0".into());
        }
        if self.minibatch_size == Some(0) {
            return bad("minibatch_size", "an integer >= 1, or none", "0".into());
        }
        for (f, v) in [
            ("entropy_coef", self.entropy_coef),
            ("value_coef", self.value_coef),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "a finite number >= 0", v.to_string());
            }
        }
        for (f, v) in [("gamma", self.gamma), ("gae_lambda", self.gae_lambda)] {
            if !(0.0..=1.0).contains(&v) {
                return bad(f, "[0, 1]", v.to_string());
            }
        }
        if !self.log_std_init.is_finite() || self.log_std_init.abs() > 10.0 {
            return bad("log_std_init", "[-10, 10]", self.log_std_init.to_string());
        }
        Ok(())
    }

    /// Samples per minibatch and minibatches per epoch for a team batch of `n` samples; refuses
    /// a minibatch larger than the batch.
    pub fn split(&self, algo: &str, n: usize) -> Result<(usize, usize), LearnerError> {
        split_in(
            self.minibatch_size,
            self.minibatches,
            algo,
            n,
            "agent steps",
        )
    }

    /// `agent = "rnn"`: `(chunks per minibatch, minibatches per epoch)` over a team's `n` data
    /// chunks; `minibatch_size` (agent steps) rounds down to whole chunks of
    /// `data_chunk_length`, at least one.
    pub fn split_chunks(&self, algo: &str, n: usize) -> Result<(usize, usize), LearnerError> {
        let size = self
            .minibatch_size
            .map(|m| (m / self.data_chunk_length).max(1));
        split_in(size, self.minibatches, algo, n, "data chunks")
    }
}

/// `(size, count)` of the minibatches over `n` samples (`unit`): `size` given, or `n` split
/// into `count`.
fn split_in(
    size: Option<usize>,
    minibatches: usize,
    algo: &str,
    n: usize,
    unit: &str,
) -> Result<(usize, usize), LearnerError> {
    let (mb, count) = match size {
        Some(m) => (m, n / m.max(1)),
        None => (n / minibatches.max(1), minibatches),
    };
    if mb == 0 || count == 0 || mb > n {
        let (field, value) = match size {
            Some(m) => ("minibatch_size", m),
            None => ("minibatches", minibatches),
        };
        return Err(LearnerError::Config {
            algo: algo.into(),
            field: field.into(),
            allowed: format!(
                "a minibatch no larger than the rollout ({n} {unit} in this team's batch)"
            ),
            value: value.to_string(),
        });
    }
    Ok((mb, count))
}

/// Help texts for `eftb algos`.
pub fn help() -> Vec<(&'static str, &'static str)> {
    vec![
        (
            "agent",
            "mlp (feed-forward, memoryless) or rnn (Yu et al.'s recurrent actor and critic: the hidden fc layers -> GRU (recurrent N 1) -> output, data chunks)",
        ),
        (
            "data_chunk_length",
            "steps per training chunk of agent = rnn, unrolled from the stored hidden state at its start (Yu et al. 10); at most the longest agent trajectory",
        ),
        ("hidden", "hidden layer sizes of actor and critic (ReLU)"),
        ("actor_lr", "actor Adam learning rate (Yu et al. 7e-4)"),
        ("critic_lr", "critic Adam learning rate (Yu et al. 7e-4)"),
        ("adam_eps", "Adam epsilon (Yu et al. 1e-5)"),
        (
            "n_envs",
            "episodes collected in parallel per iteration (Yu et al. 128; 32 here)",
        ),
        ("epochs", "PPO epochs per batch (Yu et al. 10)"),
        ("minibatches", "minibatches per epoch (Yu et al. 1)"),
        (
            "minibatch_size",
            "agent steps per minibatch (none: the batch split into `minibatches`)",
        ),
        ("clip", "surrogate clip epsilon (0.2)"),
        (
            "value_clip",
            "value clip around the old value (0.2; none: off)",
        ),
        (
            "huber_delta",
            "Huber value-loss delta (10; none: squared error)",
        ),
        ("value_norm", "running normalisation of the value targets"),
        ("entropy_coef", "entropy bonus (Yu et al. 0.01)"),
        ("value_coef", "value-loss weight"),
        ("gamma", "discount (0.99)"),
        ("gae_lambda", "GAE lambda (0.95)"),
        (
            "max_grad_norm",
            "gradient-norm clip, actor and critic each (10)",
        ),
        (
            "agent_id",
            "one-hot agent id as an extra actor and critic input",
        ),
        (
            "log_std_init",
            "initial log-std of the Gaussian (continuous part)",
        ),
        (
            "actor_out_gain",
            "scale of the actor's initial output layer (0.01)",
        ),
        ("adv_norm", "normalise advantages over each team's batch"),
        (
            "fault_nan_at_update",
            "testing only: make update N's actor loss NaN (none)",
        ),
    ]
}
