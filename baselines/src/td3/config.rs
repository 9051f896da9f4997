//! TD3 hyperparameters (defaults: the paper's Appendix C) and their checks.

use serde::{Deserialize, Serialize};

use crate::learner::LearnerError;
use crate::per::{PerSettings, ReplayKind};

/// Hyperparameters; defaults follow the paper's Appendix C.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Td3Config {
    /// Hidden layer widths of the actor and of both critics (Appendix C: 64, 64).
    pub hidden: Vec<usize>,
    /// Adam step size of the actor (5e-4).
    pub actor_lr: f32,
    /// Adam step size of each critic (5e-4).
    pub critic_lr: f32,
    /// Discount; `None` takes the environment's `spec().gamma`.
    pub gamma: Option<f32>,
    /// Polyak rate of the soft target updates, `target <- tau * online + (1 - tau) * target` (1e-3).
    pub tau: f32,
    /// Critic updates per actor and target update (2, Fujimoto et al.).
    pub policy_delay: usize,
    /// Std of the target-policy smoothing noise, in actor space `[-1, 1]` (0.2).
    pub target_noise: f32,
    /// The smoothing noise is clipped to `[-clip, clip]` (0.5).
    pub target_noise_clip: f32,
    /// Exploration noise std on the continuous part (actor space `[-1, 1]`).
    pub explore_noise: f32,
    /// Exploration noise std on the proto-action.
    pub proto_noise: f32,
    /// Transitions per minibatch (128).
    pub batch_size: usize,
    /// Replay capacity in transitions, per team (4e6; checked against memory before allocating).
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
    /// Exploration-noise scale reached after `explore_scale_steps` (RLlib `GaussianNoise`'s
    /// `final_scale`); the scale starts at 1 once `random_transitions` have been collected and
    /// moves linearly. 1 (the default): no decay.
    pub explore_final_scale: f32,
    /// Environment steps over which the exploration scale moves from 1 to
    /// `explore_final_scale` (RLlib `scale_timesteps`); 0 (the default): no decay.
    pub explore_scale_steps: usize,
    /// Explore the discrete part epsilon-greedily instead of by `proto_noise`: with probability
    /// `explore_scale` (the same schedule) the proto-action is a uniformly drawn value's bin
    /// centre, else the actor's own (the authors' `gaussian_noise.py` does this for the lane
    /// change). False (the default): Gaussian `proto_noise`.
    pub proto_epsilon_greedy: bool,
    /// `uniform` (the default) or `prioritized` replay.
    pub replay: ReplayKind,
    /// PER priority exponent (RLlib default 0.6).
    pub per_alpha: f64,
    /// PER importance-weight exponent at the start (RLlib default 0.4).
    pub per_beta: f64,
    /// PER importance-weight exponent after `per_beta_steps`, `[0, 1]` (default 1, Schaul et al.).
    pub per_beta_final: f64,
    /// Environment steps of the linear `beta` schedule (RLlib default 20000).
    pub per_beta_steps: usize,
    /// Added to `|TD error|` (RLlib default 1e-6).
    pub per_eps: f64,
}

impl Default for Td3Config {
    fn default() -> Self {
        let d = PerSettings::default();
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
            explore_final_scale: 1.0,
            explore_scale_steps: 0,
            proto_epsilon_greedy: false,
            replay: ReplayKind::Uniform,
            per_alpha: d.alpha,
            per_beta: d.beta,
            per_beta_final: d.beta_final,
            per_beta_steps: d.beta_steps,
            per_eps: d.eps,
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
        if !(self.explore_final_scale.is_finite() && self.explore_final_scale >= 0.0) {
            return bad(
                "explore_final_scale",
                ">= 0",
                self.explore_final_scale.to_string(),
            );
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

    /// The exploration-noise scale after `env_steps` steps: 1 through the random phase, then
    /// linear from 1 to `explore_final_scale` over `explore_scale_steps` (RLlib's
    /// `GaussianNoise` schedule, `PiecewiseSchedule([(random, 1), (random + steps, final)])`).
    pub fn explore_scale(&self, env_steps: usize) -> f32 {
        if self.explore_scale_steps == 0 {
            return 1.0;
        }
        let t = env_steps.saturating_sub(self.random_transitions);
        if t >= self.explore_scale_steps {
            return self.explore_final_scale;
        }
        let f = t as f64 / self.explore_scale_steps as f64;
        (1.0 + f * (self.explore_final_scale as f64 - 1.0)) as f32
    }
}

/// Help texts for `eftb algos`.
pub fn help() -> Vec<(&'static str, &'static str)> {
    let mut h = vec![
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
        (
            "explore_final_scale",
            "exploration-noise scale after explore_scale_steps (1: no decay; RLlib GaussianNoise final_scale)",
        ),
        (
            "explore_scale_steps",
            "env steps after the random phase over which the noise scale goes 1 -> explore_final_scale (0: constant)",
        ),
        (
            "proto_epsilon_greedy",
            "discrete part: a random value with probability = the noise scale instead of proto_noise (the authors' lane-change exploration)",
        ),
    ];
    h.extend(crate::per::help());
    h
}
