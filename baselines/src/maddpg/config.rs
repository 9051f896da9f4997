//! MADDPG / IDDPG hyperparameters, where each default comes from, and their checks.

use serde::{Deserialize, Serialize};

use crate::learner::LearnerError;
use crate::per::{PerSettings, ReplayKind};

/// Hyperparameters. Sources: EPyMARL's `maddpg.yaml` and `default.yaml` (Papoudakis et al.
/// 2021), BenchMARL 1.5.2's off-policy defaults, or chosen here (said per field).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MaddpgConfig {
    /// Hidden layers of actors and critics (EPyMARL: `hidden_dim: 128`, two hidden layers).
    pub hidden: Vec<usize>,
    /// Actor Adam learning rate (EPyMARL `lr: 0.0005`).
    pub actor_lr: f32,
    /// Critic Adam learning rate (EPyMARL `lr: 0.0005`).
    pub critic_lr: f32,
    /// Discount; `None` takes the environment's (`spec().gamma`, 0.99 on MPE).
    pub gamma: Option<f32>,
    /// Polyak rate of the target networks (EPyMARL `target_update_interval_or_tau: 0.01`).
    pub tau: f32,
    /// Joint transitions per minibatch (BenchMARL's off-policy minibatch, 128).
    pub batch_size: usize,
    /// Replay capacity in joint transitions (EPyMARL `buffer_size: 50000`).
    pub buffer_size: usize,
    /// Joint transitions stored before the first update (chosen here).
    pub learning_starts: usize,
    /// Environment steps (frames) between two updates (chosen here: 4 frames per update of 128
    /// joint transitions replays each transition about 32 times, close to EPyMARL's one update
    /// of 32 episodes per episode).
    pub update_every: usize,
    /// Weight of the actor's output regulariser, mean of the squared pre-activations
    /// (EPyMARL `reg: 0.001`, from Lowe et al.'s code).
    pub reg: f32,
    /// Gradient-norm clip of every update (EPyMARL `grad_norm_clip: 10`).
    pub grad_clip: f32,
    /// Gumbel-softmax temperature of the discrete head (EPyMARL: 1).
    pub gumbel_temperature: f32,
    /// Std of the Gaussian exploration noise on the continuous part, in the actor's `[-1, 1]`
    /// scale (chosen here, as TD3's 0.1; the discrete part explores by Gumbel sampling).
    pub explore_noise: f32,
    /// One actor and one critic per team, shared by its agents (EPyMARL and BenchMARL's
    /// parameter sharing); `false`: one of each per agent.
    pub share_params: bool,
    /// Whether actors and critics also read a one-hot agent id (EPyMARL `obs_agent_id: True`).
    pub agent_id: bool,
    /// `uniform` (the default) or `prioritized` replay (`crate::per`).
    pub replay: ReplayKind,
    /// PER priority exponent, `[0, 1]` (RLlib default 0.6).
    pub per_alpha: f64,
    /// PER importance-weight exponent at the start, `[0, 1]` (RLlib default 0.4).
    pub per_beta: f64,
    /// PER importance-weight exponent after `per_beta_steps`, `[0, 1]` (default 1, Schaul et al.).
    pub per_beta_final: f64,
    /// Environment steps of the linear `beta` schedule (RLlib default 20000).
    pub per_beta_steps: usize,
    /// Added to `|TD error|`, `> 0` (RLlib default 1e-6).
    pub per_eps: f64,
}

impl Default for MaddpgConfig {
    fn default() -> Self {
        let d = PerSettings::default();
        Self {
            hidden: vec![128, 128],
            actor_lr: 5e-4,
            critic_lr: 5e-4,
            gamma: None,
            tau: 0.01,
            batch_size: 128,
            buffer_size: 50_000,
            learning_starts: 1_000,
            update_every: 4,
            reg: 1e-3,
            grad_clip: 10.0,
            gumbel_temperature: 1.0,
            explore_noise: 0.1,
            share_params: true,
            agent_id: true,
            replay: ReplayKind::Uniform,
            per_alpha: d.alpha,
            per_beta: d.beta,
            per_beta_final: d.beta_final,
            per_beta_steps: d.beta_steps,
            per_eps: d.eps,
        }
    }
}

impl MaddpgConfig {
    /// Check ranges, naming the field (`algo` is `maddpg` or `iddpg`).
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
            ("grad_clip", self.grad_clip),
            ("gumbel_temperature", self.gumbel_temperature),
        ] {
            if !pos(v) {
                return bad(f, "a finite value > 0", v.to_string());
            }
        }
        if let Some(g) = self.gamma {
            if !(0.0..=1.0).contains(&g) {
                return bad("gamma", "[0, 1]", g.to_string());
            }
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "(0, 1]", self.tau.to_string());
        }
        for (f, v) in [("reg", self.reg), ("explore_noise", self.explore_noise)] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "a finite value >= 0", v.to_string());
            }
        }
        for (f, v) in [
            ("batch_size", self.batch_size),
            ("buffer_size", self.buffer_size),
            ("learning_starts", self.learning_starts),
            ("update_every", self.update_every),
        ] {
            if v == 0 {
                return bad(f, ">= 1", "0".into());
            }
        }
        if let Err((f, allowed, v)) = self.per().check() {
            return bad(f, allowed, v);
        }
        Ok(())
    }

    /// The prioritized-replay settings of the `per_*` keys.
    pub fn per(&self) -> PerSettings {
        PerSettings {
            alpha: self.per_alpha,
            beta: self.per_beta,
            beta_final: self.per_beta_final,
            beta_steps: self.per_beta_steps,
            eps: self.per_eps,
        }
    }
}

/// Help texts for `eftb algos`.
pub fn help() -> Vec<(&'static str, &'static str)> {
    let mut h = vec![
        (
            "hidden",
            "hidden layer sizes of actors and critics (EPyMARL 128)",
        ),
        ("actor_lr", "actor Adam learning rate (EPyMARL 5e-4)"),
        ("critic_lr", "critic Adam learning rate (EPyMARL 5e-4)"),
        ("gamma", "discount (none: the environment's)"),
        (
            "tau",
            "Polyak rate of the target networks, (0, 1] (EPyMARL 0.01)",
        ),
        (
            "batch_size",
            "joint transitions per minibatch (BenchMARL 128)",
        ),
        (
            "buffer_size",
            "replay capacity in joint transitions (EPyMARL 50000)",
        ),
        (
            "learning_starts",
            "joint transitions stored before updates start",
        ),
        ("update_every", "environment steps between two updates"),
        (
            "reg",
            "actor pre-activation regulariser weight (EPyMARL 0.001)",
        ),
        ("grad_clip", "gradient-norm clip (EPyMARL 10)"),
        (
            "gumbel_temperature",
            "Gumbel-softmax temperature of the discrete head (EPyMARL 1)",
        ),
        (
            "explore_noise",
            "Gaussian exploration std on the continuous part (actor space [-1, 1])",
        ),
        (
            "share_params",
            "one actor and critic per team (true, EPyMARL) or per agent (false)",
        ),
        (
            "agent_id",
            "one-hot agent id as an extra actor and critic input",
        ),
    ];
    h.extend(crate::per::help());
    h
}
