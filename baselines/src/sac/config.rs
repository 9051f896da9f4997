//! SAC / ISAC / MASAC hyperparameters, where each default comes from, and their checks.

use serde::{Deserialize, Serialize};

use crate::learner::LearnerError;

/// Hyperparameters. Sources: the SAC paper (Haarnoja et al. 2018, "Soft Actor-Critic
/// Algorithms and Applications", Table 1), BenchMARL 1.5.2's `masac.yaml` and off-policy
/// experiment defaults, CleanRL's `sac_continuous_action.py`, or chosen here (said per field).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Hidden layers of actors and critics (chosen here: 128 x 2 as this harness's MADDPG and
    /// EPyMARL's `hidden_dim: 128`; the SAC paper and BenchMARL use 256 x 2, about 3x the
    /// multiply-adds per update).
    pub hidden: Vec<usize>,
    /// Actor Adam learning rate (SAC paper 3e-4).
    pub actor_lr: f32,
    /// Critic Adam learning rate (SAC paper 3e-4).
    pub critic_lr: f32,
    /// Adam learning rate of the log-temperatures (SAC paper 3e-4).
    pub alpha_lr: f32,
    /// Discount; `None` takes the environment's (`spec().gamma`, 0.99 on MPE; SAC paper 0.99).
    pub gamma: Option<f32>,
    /// Polyak rate of the target critics (SAC paper and BenchMARL 0.005).
    pub tau: f32,
    /// Joint transitions per minibatch (BenchMARL's `off_policy_train_batch_size`, 128; the
    /// SAC paper 256).
    pub batch_size: usize,
    /// Replay capacity in joint transitions (SAC paper 1e6, BenchMARL `off_policy_memory_size`).
    pub buffer_size: usize,
    /// Joint transitions stored before the first update (chosen here, as MADDPG's 1000).
    pub learning_starts: usize,
    /// Environment steps (frames) between two updates (chosen here as MADDPG's 4; BenchMARL
    /// makes 1000 updates per 6000 frames, one per 6; the SAC paper one per frame).
    pub update_every: usize,
    /// Initial temperature of both entropy terms (BenchMARL `alpha_init: 1.0`; the SAC paper's
    /// code starts `log_alpha` at 0, the same).
    pub alpha_init: f32,
    /// Target entropy of the continuous part; `None` is the SAC paper's `-dim(A)` (BenchMARL
    /// `target_entropy: auto`), of the tanh-squashed action in `[-1, 1]^dim`.
    pub target_entropy: Option<f32>,
    /// The discrete part's target entropy is this times `ln(n)` for `n` choices (BenchMARL
    /// `discrete_target_entropy_weight: 0.2`; Christodoulou 2019 uses 0.98, close to the
    /// uniform policy's entropy, which keeps MPE's policies near uniform).
    pub discrete_target_entropy_weight: f32,
    /// Lower bound of the actor's log-std (CleanRL `LOG_STD_MIN = -5`; the raw output is
    /// squashed onto `[log_std_min, log_std_max]` by `tanh`).
    pub log_std_min: f32,
    /// Upper bound of the actor's log-std (CleanRL `LOG_STD_MAX = 2`).
    pub log_std_max: f32,
    /// Gradient-norm clip of every network update (BenchMARL `clip_grad_norm: True`,
    /// `clip_grad_val: 5`; the SAC paper clips nothing).
    pub grad_clip: f32,
    /// Whether actors and critics also read a one-hot agent id (EPyMARL `obs_agent_id: True`,
    /// as every parameter-sharing learner here); `isac`, whose networks are each one agent's,
    /// reads none.
    pub agent_id: bool,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: vec![128, 128],
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            gamma: None,
            tau: 0.005,
            batch_size: 128,
            buffer_size: 1_000_000,
            learning_starts: 1_000,
            update_every: 4,
            alpha_init: 1.0,
            target_entropy: None,
            discrete_target_entropy_weight: 0.2,
            log_std_min: -5.0,
            log_std_max: 2.0,
            grad_clip: 5.0,
            agent_id: true,
        }
    }
}

impl SacConfig {
    /// Check ranges, naming the field (`algo` is `sac`, `isac` or `masac`).
    pub fn validate(&self, algo: &str) -> Result<(), LearnerError> {
        let bad = |field: &str, allowed: &str, value: String| {
            Err(LearnerError::Config {
                algo: algo.into(),
                field: field.into(),
                allowed: allowed.into(),
                value,
            })
        };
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
            ("alpha_lr", self.alpha_lr),
            ("alpha_init", self.alpha_init),
            ("grad_clip", self.grad_clip),
        ] {
            if !(v.is_finite() && v > 0.0) {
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
        if let Some(t) = self.target_entropy {
            if !t.is_finite() {
                return bad(
                    "target_entropy",
                    "a finite value (or none: -dim)",
                    t.to_string(),
                );
            }
        }
        let w = self.discrete_target_entropy_weight;
        if !(0.0..=1.0).contains(&w) {
            return bad("discrete_target_entropy_weight", "[0, 1]", w.to_string());
        }
        for (f, v) in [
            ("log_std_min", self.log_std_min),
            ("log_std_max", self.log_std_max),
        ] {
            if !v.is_finite() {
                return bad(f, "a finite value", v.to_string());
            }
        }
        if self.log_std_min >= self.log_std_max {
            return bad(
                "log_std_max",
                &format!("a value > log_std_min ({})", self.log_std_min),
                self.log_std_max.to_string(),
            );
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
        Ok(())
    }
}

/// Help texts for `eftb algos`.
pub fn help() -> Vec<(&'static str, &'static str)> {
    vec![
        (
            "hidden",
            "hidden layer sizes of actors and critics (chosen here, as MADDPG; SAC paper 256x2)",
        ),
        ("actor_lr", "actor Adam learning rate (SAC paper 3e-4)"),
        ("critic_lr", "critic Adam learning rate (SAC paper 3e-4)"),
        (
            "alpha_lr",
            "log-temperature Adam learning rate (SAC paper 3e-4)",
        ),
        (
            "gamma",
            "discount (none: the environment's; SAC paper 0.99)",
        ),
        (
            "tau",
            "Polyak rate of the target critics, (0, 1] (SAC paper, BenchMARL 0.005)",
        ),
        (
            "batch_size",
            "joint transitions per minibatch (BenchMARL 128; SAC paper 256)",
        ),
        (
            "buffer_size",
            "replay capacity in joint transitions (SAC paper, BenchMARL 1e6)",
        ),
        (
            "learning_starts",
            "joint transitions stored before updates start (chosen here)",
        ),
        (
            "update_every",
            "environment steps between two updates (chosen here; BenchMARL 6, SAC paper 1)",
        ),
        (
            "alpha_init",
            "initial temperature of both entropy terms, > 0 (BenchMARL 1.0)",
        ),
        (
            "target_entropy",
            "continuous target entropy, finite (none: -dim(A), SAC paper)",
        ),
        (
            "discrete_target_entropy_weight",
            "discrete target entropy = weight * ln(n), [0, 1] (BenchMARL 0.2; Christodoulou 0.98)",
        ),
        ("log_std_min", "lower log-std bound (CleanRL -5)"),
        (
            "log_std_max",
            "upper log-std bound, > log_std_min (CleanRL 2)",
        ),
        ("grad_clip", "gradient-norm clip (BenchMARL 5)"),
        (
            "agent_id",
            "one-hot agent id as an extra actor and critic input (EPyMARL; isac, sharing nothing, reads none)",
        ),
    ]
}
