//! TD3 hyperparameters (defaults: the paper's Appendix C) and their checks.

use serde::{Deserialize, Serialize};

use crate::learner::LearnerError;

/// Hyperparameters; defaults follow the paper's Appendix C.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Td3Config {
    pub hidden: Vec<usize>,
    pub actor_lr: f32,
    pub critic_lr: f32,
    /// Discount; `None` takes the environment's `spec().gamma`.
    pub gamma: Option<f32>,
    pub tau: f32,
    pub policy_delay: usize,
    pub target_noise: f32,
    pub target_noise_clip: f32,
    /// Exploration noise std on the continuous part (actor space `[-1, 1]`).
    pub explore_noise: f32,
    /// Exploration noise std on the proto-action.
    pub proto_noise: f32,
    pub batch_size: usize,
    pub buffer_size: usize,
    /// Transitions collected with uniformly random actions before the policy acts.
    pub random_transitions: usize,
    /// Transitions stored before updates start.
    pub learning_starts: usize,
    /// Gradient updates per environment step.
    pub updates_per_step: usize,
    /// Probability of relabelling a sampled transition with a fresh character.
    pub relabel: f32,
    /// Whether the character is an input (multi-character TD3) or not (plain TD3).
    pub character_input: bool,
    /// Whether the actor and critics also read a one-hot agent id (parameter sharing with ids,
    /// as EPyMARL does; off in the paper's setting).
    pub agent_id: bool,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            actor_lr: 5e-4,
            critic_lr: 5e-4,
            gamma: None,
            tau: 1e-3,
            policy_delay: 2,
            target_noise: 0.2,
            target_noise_clip: 0.5,
            explore_noise: 0.1,
            proto_noise: 0.6,
            batch_size: 128,
            buffer_size: 4_000_000,
            random_transitions: 0,
            learning_starts: 1000,
            updates_per_step: 1,
            relabel: 0.0,
            character_input: true,
            agent_id: false,
        }
    }
}

impl Td3Config {
    /// Check ranges, naming the field.
    pub fn validate(&self) -> Result<(), LearnerError> {
        let bad = |field: &'static str, allowed: &'static str, value: String| {
            Err(LearnerError::Config {
                algo: "td3".into(),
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
        if !pos(self.actor_lr) {
            return bad("actor_lr", "> 0", self.actor_lr.to_string());
        }
        if !pos(self.critic_lr) {
            return bad("critic_lr", "> 0", self.critic_lr.to_string());
        }
        if let Some(g) = self.gamma {
            if !(0.0..=1.0).contains(&g) {
                return bad("gamma", "[0, 1]", g.to_string());
            }
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "(0, 1]", self.tau.to_string());
        }
        if self.policy_delay == 0 {
            return bad("policy_delay", ">= 1", "0".into());
        }
        for (f, v) in [
            ("target_noise", self.target_noise),
            ("target_noise_clip", self.target_noise_clip),
            ("explore_noise", self.explore_noise),
            ("proto_noise", self.proto_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, ">= 0", v.to_string());
            }
        }
        if self.batch_size == 0 {
            return bad("batch_size", ">= 1", "0".into());
        }
        if self.buffer_size == 0 {
            return bad("buffer_size", ">= 1", "0".into());
        }
        if !(0.0..=1.0).contains(&self.relabel) {
            return bad("relabel", "[0, 1]", self.relabel.to_string());
        }
        Ok(())
    }
}

/// Help texts for `eftb algos`.
pub fn help() -> Vec<(&'static str, &'static str)> {
    vec![
        ("hidden", "hidden layer sizes of actor and critics"),
        ("actor_lr", "actor Adam learning rate"),
        ("critic_lr", "critic Adam learning rate"),
        ("gamma", "discount (none: the environment's)"),
        ("tau", "soft target update rate, (0, 1]"),
        ("policy_delay", "critic updates per actor update"),
        ("target_noise", "target policy smoothing noise std"),
        ("target_noise_clip", "target policy smoothing noise clip"),
        (
            "explore_noise",
            "exploration noise std, continuous part (actor space [-1, 1])",
        ),
        (
            "proto_noise",
            "exploration noise std on the discrete proto-action",
        ),
        ("batch_size", "minibatch size"),
        ("buffer_size", "replay capacity (transitions per team)"),
        (
            "random_transitions",
            "transitions with uniformly random actions before the policy acts",
        ),
        ("learning_starts", "transitions stored before updates start"),
        ("updates_per_step", "gradient updates per environment step"),
        (
            "relabel",
            "probability of relabelling a sampled transition with a fresh character",
        ),
        (
            "character_input",
            "character as a policy input (set by the algorithm: eft true, td3 false)",
        ),
        ("agent_id", "one-hot agent id as an extra input"),
    ]
}
