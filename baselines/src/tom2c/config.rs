//! ToM2C's hyperparameters and their checks.
//!
//! Defaults are the authors' cooperative-navigation run (`UnrealTracking/ToM2C` at `a0bdb5c`,
//! `README.md:26`: `--env CN --num-agents 7 --num-targets 7 --workers 12 --env-steps 10
//! --A2C-steps 10 --norm-reward`, with `main.py`'s argparse defaults for the rest; every line
//! number is in `docs/tom2c_reference.md`), except `keep` (see [`Tom2cConfig::keep`]).

use serde::{Deserialize, Serialize};

use crate::learner::LearnerError;

/// Hyperparameters (see the module docs and `eftb algos tom2c` for their sources).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Tom2cConfig {
    /// Width of every small layer: the target encoder, the attention, the ToM GRU, the heads
    /// (`--lstm-out` 32, `main.py:53`).
    pub hidden: usize,
    /// Hidden width of the message sender's graph network; `None`: 3 x its node input, the
    /// code's rule (`model.py:358-378`: 3 x 64 = 192 on CN, the same on simple_spread here; 3 x
    /// (H + K) in the character variant).
    pub prop_hidden: Option<usize>,
    /// Propagation steps of the sender's graph network (2, `model.py:358-378`).
    pub pstep: usize,
    /// Temperature of the sender's hard Gumbel-softmax (0.5, `model.py:386-392`).
    pub gumbel_tau: f32,
    /// Adam step size of the policy group: encoder, attention, sender, actor, critic (1e-3,
    /// `main.py:20`).
    pub lr: f32,
    /// Adam step size of the ToM group: the ToM GRU and its two heads (`lr * 10` = 1e-2,
    /// `main.py:127`).
    pub tom_lr: f32,
    /// Adam's `eps` (1e-3, `SharedAdam`, `shared_optim.py:90-99`; AMSGrad as there).
    pub adam_eps: f32,
    /// Environment copies, one episode each per iteration (`--workers` 12, `README.md:26`).
    pub n_envs: usize,
    /// Environment steps the scripted executor moves toward the chosen target per decision.
    /// The authors' CN wrapper takes 10 MPE steps a decision over 10 decisions
    /// (`environment.py:38-78`, `--env-steps 10`); simple_spread's episode is 25 steps, so 5
    /// gives 5 decisions an episode.
    pub keep: usize,
    /// Starting discount (`--gamma` 0.1, `main.py:21`), raised on the code's curriculum
    /// (`train.py:515-529`) toward [`Tom2cConfig::gamma_final`].
    pub gamma: f32,
    /// The curriculum's growth rate: `gamma *= 1 + rate` every `tom_frozen` iterations while
    /// `gamma <= 0.4`, `1 + rate / 2` after (`--gamma-rate` 0.002, `main.py:22`; 0 keeps
    /// `gamma` fixed).
    pub gamma_rate: f32,
    /// Where the curriculum stops (`--gamma-final` 0.9, `main.py:23`).
    pub gamma_final: f32,
    /// The curriculum starts after `start_eps * 20 * n_envs` decisions over all copies
    /// (`--start-eps` 2000, `main.py:31`; the 20 is the code's, `train.py:515`).
    pub start_eps: usize,
    /// GAE's `lambda` (`--tau` 1.0, `main.py:24`).
    pub gae_lambda: f32,
    /// Entropy bonus weight (`--entropy` 0.005, `main.py:25`).
    pub entropy_coef: f32,
    /// Weight of the value loss `sum_agents 0.5 A^2` (0.5, `train.py:254`).
    pub value_coef: f32,
    /// Gradient-norm clip of the policy group (5, `train.py:258`).
    pub max_grad_norm: f32,
    /// Gradient-norm clip of the ToM group (20, `train.py:116-122`).
    pub tom_max_grad_norm: f32,
    /// The ToM group is updated every this many policy updates, on the last this many
    /// iterations' episodes (`--ToM-frozen` 5, `main.py:35`, `train.py:496-512`).
    pub tom_frozen: usize,
    /// Weight of the observation-estimation loss in the ToM loss (0.5, `train.py:112-113`).
    pub obs_est_coef: f32,
    /// Standardise the rewards by a running mean and standard deviation per environment copy
    /// (`--norm-reward`, on: `main.py:44`, `player_util.py:106-107, 200-213`).
    pub reward_norm: bool,
    /// The character variant (environments without targets): steps per A2C segment, one
    /// policy update per segment index over the batch's episodes (the code's `--A2C-steps`,
    /// `train.py:139-269`; CN's 10 is its whole episode; 20 here, the ring's episode being 3000
    /// steps).
    pub a2c_steps: usize,
    /// The character variant: the sensed agents a row keeps at most, the first in agent order
    /// (6: the ring's leader and follower in three lanes).
    pub max_pairs: usize,
    /// The character variant: the actor (and the critic, which reads the actor's rows) also
    /// reads a one-hot agent id (off: the code's CN has none, `model.py:691-1008`; BenchMARL and
    /// EPyMARL offer it for parameter sharing). With it the shared network can behave per
    /// agent, and so per group of a society, which is what lets the others' characters show in
    /// their behaviour.
    pub agent_id: bool,
    /// Testing only: make update N's actor loss NaN (none).
    pub fault_nan_at_update: Option<usize>,
}

impl Default for Tom2cConfig {
    fn default() -> Self {
        Self {
            hidden: 32,
            prop_hidden: None,
            pstep: 2,
            gumbel_tau: 0.5,
            lr: 1e-3,
            tom_lr: 1e-2,
            adam_eps: 1e-3,
            n_envs: 12,
            keep: 5,
            gamma: 0.1,
            gamma_rate: 0.002,
            gamma_final: 0.9,
            start_eps: 2000,
            gae_lambda: 1.0,
            entropy_coef: 0.005,
            value_coef: 0.5,
            max_grad_norm: 5.0,
            tom_max_grad_norm: 20.0,
            tom_frozen: 5,
            obs_est_coef: 0.5,
            reward_norm: true,
            a2c_steps: 20,
            max_pairs: 6,
            agent_id: false,
            fault_nan_at_update: None,
        }
    }
}

impl Tom2cConfig {
    /// The sender's hidden width for nodes `node_width` wide.
    pub fn prop_hidden_for(&self, node_width: usize) -> usize {
        self.prop_hidden.unwrap_or(3 * node_width)
    }

    /// Every value in its allowed range, else the key and the range.
    pub fn validate(&self) -> Result<(), LearnerError> {
        let bad = |field: &str, allowed: &str, value: String| {
            Err(LearnerError::Config {
                algo: "tom2c".into(),
                field: field.into(),
                allowed: allowed.into(),
                value,
            })
        };
        for (f, v, hi) in [
            ("hidden", self.hidden, 4096),
            ("prop_hidden", self.prop_hidden.unwrap_or(1), 4096),
            ("pstep", self.pstep, 16),
            ("n_envs", self.n_envs, 4096),
            ("keep", self.keep, 100_000),
            ("tom_frozen", self.tom_frozen, 100_000),
            ("a2c_steps", self.a2c_steps, 100_000),
            ("max_pairs", self.max_pairs, 4096),
        ] {
            if !(1..=hi).contains(&v) {
                return bad(f, &format!("an integer in 1..={hi}"), v.to_string());
            }
        }
        for (f, v) in [
            ("lr", self.lr),
            ("tom_lr", self.tom_lr),
            ("adam_eps", self.adam_eps),
            ("gumbel_tau", self.gumbel_tau),
            ("max_grad_norm", self.max_grad_norm),
            ("tom_max_grad_norm", self.tom_max_grad_norm),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, "a finite number > 0", v.to_string());
            }
        }
        for (f, v) in [
            ("entropy_coef", self.entropy_coef),
            ("value_coef", self.value_coef),
            ("obs_est_coef", self.obs_est_coef),
            ("gamma_rate", self.gamma_rate),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "a finite number >= 0", v.to_string());
            }
        }
        for (f, v) in [
            ("gamma", self.gamma),
            ("gamma_final", self.gamma_final),
            ("gae_lambda", self.gae_lambda),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(f, "[0, 1]", v.to_string());
            }
        }
        if self.gamma_final < self.gamma {
            return bad(
                "gamma_final",
                &format!("[gamma = {}, 1]", self.gamma),
                self.gamma_final.to_string(),
            );
        }
        Ok(())
    }
}

/// Help texts for `eftb algos`.
pub fn help() -> Vec<(&'static str, &'static str)> {
    vec![
        ("hidden", "width of the encoder, attention, ToM GRU and heads (ToM2C --lstm-out 32)"),
        ("prop_hidden", "hidden width of the sender's graph network; none: 3 x its node input (ToM2C PropNet 3 x 64 = 192 on CN and simple_spread; 3 x (hidden + K) in the character variant)"),
        ("pstep", "propagation steps of the sender's graph network (ToM2C 2)"),
        ("gumbel_tau", "temperature of the sender's hard Gumbel-softmax (ToM2C 0.5)"),
        ("lr", "Adam step of encoder, attention, sender, actor and critic (ToM2C --lr 1e-3)"),
        ("tom_lr", "Adam step of the ToM GRU and its heads (ToM2C lr x 10 = 1e-2)"),
        ("adam_eps", "AMSGrad epsilon, SharedAdam form (ToM2C shared_optim.py 1e-3)"),
        ("n_envs", "environment copies, one episode each per iteration (ToM2C CN --workers 12)"),
        ("keep", "target variant: steps the scripted executor moves toward a chosen target per decision (ToM2C CN 10 of 100; here 5 of simple_spread's 25); the character variant decides every step"),
        ("gamma", "starting discount of the curriculum (ToM2C --gamma 0.1)"),
        ("gamma_rate", "curriculum growth every tom_frozen iterations, halved above 0.4 (ToM2C --gamma-rate 0.002; 0: fixed)"),
        ("gamma_final", "the curriculum's end (ToM2C --gamma-final 0.9)"),
        ("start_eps", "the curriculum starts after start_eps x 20 x n_envs decisions (ToM2C --start-eps 2000)"),
        ("gae_lambda", "GAE lambda (ToM2C --tau 1.0)"),
        ("entropy_coef", "entropy bonus (ToM2C --entropy 0.005)"),
        ("value_coef", "value-loss weight (ToM2C train.py 0.5)"),
        ("max_grad_norm", "gradient-norm clip of the policy group (ToM2C 5)"),
        ("tom_max_grad_norm", "gradient-norm clip of the ToM group (ToM2C 20)"),
        ("tom_frozen", "ToM update every N policy updates on the last N iterations' episodes (character variant: the last N segments) (ToM2C --ToM-frozen 5)"),
        ("obs_est_coef", "weight of the observation-estimation BCE in the ToM loss (ToM2C 0.5)"),
        ("reward_norm", "running mean/std reward normalisation per environment copy (ToM2C --norm-reward)"),
        ("a2c_steps", "character variant: steps per A2C segment, one policy update per segment (ToM2C --A2C-steps; CN 10 = its episode; here 20)"),
        ("max_pairs", "character variant: sensed agents kept per agent, first in agent order (6: the ring's leader and follower in 3 lanes)"),
        ("agent_id", "character variant: the actor and critic also read a one-hot agent id (ToM2C: none; BenchMARL/EPyMARL offer it)"),
        ("fault_nan_at_update", "testing only: make update N's actor loss NaN (none)"),
    ]
}
