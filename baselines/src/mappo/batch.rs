//! What a team's PPO update consumes: the batch of agent steps (built by
//! [`super::Mappo`]'s `team_batch` from the rollouts) and the running normaliser of its value
//! targets.

use serde::{Deserialize, Serialize};

/// Running mean and variance of the value targets (Yu et al.'s `ValueNorm`: exponential moving
/// averages with `beta = 0.99999` and a debiasing term); the critic predicts normalised values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueNorm {
    /// False (`value_norm = false`): the statistics stay `(0, 1)` and nothing is normalised.
    pub enabled: bool,
    mean: f64,
    mean_sq: f64,
    debias: f64,
}

impl ValueNorm {
    const BETA: f64 = 0.99999;

    /// A normaliser with no targets seen yet.
    pub fn new(enabled: bool) -> Self {
        Self {
            enabled,
            mean: 0.0,
            mean_sq: 0.0,
            debias: 0.0,
        }
    }

    /// Fold in one batch of value targets (no-op when disabled or empty).
    pub fn update(&mut self, xs: &[f32]) {
        if !self.enabled || xs.is_empty() {
            return;
        }
        let n = xs.len() as f64;
        let m = xs.iter().map(|&x| x as f64).sum::<f64>() / n;
        let m2 = xs.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>() / n;
        let b = Self::BETA;
        self.mean = self.mean * b + m * (1.0 - b);
        self.mean_sq = self.mean_sq * b + m2 * (1.0 - b);
        self.debias = self.debias * b + (1.0 - b);
    }

    /// `(mean, std)` of the targets seen so far (`(0, 1)` before any, or when disabled).
    pub fn stats(&self) -> (f32, f32) {
        if !self.enabled || self.debias <= 0.0 {
            return (0.0, 1.0);
        }
        let d = self.debias.max(1e-5);
        let mean = self.mean / d;
        let var = (self.mean_sq / d - mean * mean).max(1e-2);
        (mean as f32, var.sqrt() as f32)
    }

    /// A value target in the critic's space: `(x - mean) / std`.
    pub fn normalise(&self, x: f32) -> f32 {
        let (m, s) = self.stats();
        (x - m) / s
    }

    /// A critic output back in return units: `x * std + mean`.
    pub fn denormalise(&self, x: f32) -> f32 {
        let (m, s) = self.stats();
        x * s + m
    }
}

/// One team's batch of agent steps, flattened (rows in rollout, agent, step order).
#[derive(Clone, Debug, Default)]
pub struct TeamBatch {
    /// Rows (agent steps) in the batch.
    pub n: usize,
    /// `n x actor input` rows (`[o, id]`).
    pub actor_in: Vec<f32>,
    /// `n x critic input` rows (`[s, id]` for MAPPO, `[o, id]` for IPPO).
    pub critic_in: Vec<f32>,
    /// `n x cont_dim` Gaussian draws (normalised space; empty without a continuous part).
    pub u: Vec<f32>,
    /// `n` choice indices (empty without a discrete part).
    pub k: Vec<usize>,
    /// `n x n_choices` action masks (empty without a discrete part).
    pub mask: Vec<bool>,
    /// `n` log-probabilities of the taken actions at collection time (the ratio's denominator).
    pub logp: Vec<f32>,
    /// Critic outputs at collection time (normalised space).
    pub v_old: Vec<f32>,
    /// `n` GAE advantages (normalised in place by the update when `adv_norm`).
    pub adv: Vec<f32>,
    /// Value targets (not normalised).
    pub ret: Vec<f32>,
    /// `agent = "rnn"`: the data chunks, `(first row, steps)`, each within one agent trajectory
    /// (empty for MLP networks).
    pub chunks: Vec<(usize, usize)>,
    /// `agent = "rnn"`: the actor's hidden state entering each chunk (`chunks x H`), as the
    /// rollout stored it.
    pub actor_h0: Vec<f32>,
    /// `agent = "rnn"`: the critic's hidden state entering each chunk (`chunks x H`), from the
    /// pass that gave [`TeamBatch::v_old`].
    pub critic_h0: Vec<f32>,
}

impl TeamBatch {
    /// Empty every field, keeping the allocations (the next batch refills them).
    pub fn clear(&mut self) {
        let Self {
            n,
            actor_in,
            critic_in,
            u,
            k,
            mask,
            logp,
            v_old,
            adv,
            ret,
            chunks,
            actor_h0,
            critic_h0,
        } = self;
        *n = 0;
        for v in [
            actor_in, critic_in, u, logp, v_old, adv, ret, actor_h0, critic_h0,
        ] {
            v.clear();
        }
        k.clear();
        mask.clear();
        chunks.clear();
    }
}
