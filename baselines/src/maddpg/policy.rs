//! The MADDPG actor head and policy: one deterministic actor per unit (a team, or one agent
//! without parameter sharing) whose raw outputs `z` split into the continuous part, squashed by
//! `tanh` onto `[-1, 1]` and scaled onto the action box, and the logits of the discrete part,
//! read through a straight-through Gumbel-softmax (Jang et al. 2017; EPyMARL's `gumbel_softmax(hard
//! = True)`): forward the one-hot of `argmax (z + g) / T`, backward the gradient of the soft sample
//! `softmax((z + g) / T)`.
//!
//! The *action vector* the critics read is `[u, onehot]`: `u` the continuous part in `[-1, 1]`,
//! `onehot` the discrete choice (`n` values).

use eftb_api::Action;
use rand::{Rng, RngCore};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::nn::Mlp;
use crate::policy::{Policy, Scratch};
use crate::team::{ActionLayout, InputLayout, Teams};

/// A standard Gumbel draw `-ln(-ln(U + eps) + eps)` (EPyMARL's `sample_gumbel`, eps = 1e-20).
pub fn gumbel(rng: &mut (impl RngCore + ?Sized)) -> f32 {
    let u: f32 = rng.gen();
    -(-(u + 1e-20).ln() + 1e-20).ln()
}

/// The index of the largest of `x` among the allowed entries (`mask[k]`; all when `None`); ties
/// go to the first. An all-false mask allows everything.
pub fn argmax_masked(x: &[f32], mask: Option<&[bool]>) -> usize {
    let mut best: Option<(usize, f32)> = None;
    for (k, &v) in x.iter().enumerate() {
        if allows(mask, k) && best.is_none_or(|(_, b)| v > b) {
            best = Some((k, v));
        }
    }
    best.map_or(0, |(k, _)| k)
}

/// Whether choice `k` is allowed by `mask` (an absent or all-false mask allows everything).
fn allows(mask: Option<&[bool]>, k: usize) -> bool {
    match mask {
        Some(m) if m.iter().any(|&b| b) => m[k],
        _ => true,
    }
}

/// Straight-through Gumbel-softmax forward. `logits` and `noise` (Gumbel draws; zeros give the
/// plain softmax) have `n` values; writes the soft sample `softmax((logits + noise) / t)` over
/// the allowed choices (masked ones get 0) into `soft` and its one-hot arg-max into `hard`.
pub fn gumbel_softmax_forward(
    logits: &[f32],
    noise: &[f32],
    t: f32,
    mask: Option<&[bool]>,
    soft: &mut [f32],
    hard: &mut [f32],
) {
    let mut max = f32::NEG_INFINITY;
    for k in 0..logits.len() {
        soft[k] = (logits[k] + noise[k]) / t;
        if allows(mask, k) {
            max = max.max(soft[k]);
        }
    }
    let mut sum = 0.0;
    for (k, s) in soft.iter_mut().enumerate() {
        *s = if allows(mask, k) {
            (*s - max).exp()
        } else {
            0.0
        };
        sum += *s;
    }
    for s in soft.iter_mut() {
        *s /= sum;
    }
    hard.fill(0.0);
    hard[argmax_masked(soft, mask)] = 1.0;
}

/// Straight-through backward: `d logits = J^T d hard` where `J` is the Jacobian of the soft
/// sample, `(1/t) soft_k (dy_k - sum_j soft_j dy_j)`.
pub fn gumbel_softmax_backward(soft: &[f32], t: f32, dhard: &[f32], dlogits: &mut [f32]) {
    let dot: f32 = soft.iter().zip(dhard).map(|(s, d)| s * d).sum();
    for ((g, &s), &d) in dlogits.iter_mut().zip(soft).zip(dhard) {
        *g = s * (d - dot) / t;
    }
}

/// One unit's actor (a team's, or one agent's) and its action space. Inputs are `[o, id]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitActor {
    /// The actor network, `[o, id] -> z` (the raw outputs).
    pub actor: Mlp,
    /// The `[o, id]` input.
    #[serde(flatten)]
    pub input: InputLayout,
    /// The unit's action space.
    #[serde(flatten)]
    pub action: ActionLayout,
}

impl UnitActor {
    /// Continuous action dimensions.
    pub fn cont_dim(&self) -> usize {
        self.action.cont_dim()
    }

    /// Number of discrete choices (0 without a discrete part).
    pub fn n_choices(&self) -> usize {
        self.action.n_choices()
    }

    /// Width of the action vector `[u, onehot]` (also the actor's output width).
    pub fn act_dim(&self) -> usize {
        self.cont_dim() + self.n_choices()
    }

    /// Width of `[o, id]`.
    pub fn input_dim(&self) -> usize {
        self.input.input_dim()
    }

    /// Append `[o, id]` to `out`.
    pub fn input(&self, obs: &[f32], agent: usize, out: &mut Vec<f32>) {
        self.input.input(obs, agent, out);
    }

    /// The deterministic action vector of raw outputs `z`: `tanh` on the continuous part, the
    /// one-hot arg-max of the allowed logits on the discrete part (EPyMARL's
    /// `onehot_from_logits`, used for target actions and evaluation).
    pub fn greedy(&self, z: &[f32], mask: Option<&[bool]>, out: &mut [f32]) {
        let cd = self.cont_dim();
        for j in 0..cd {
            out[j] = z[j].tanh();
        }
        if self.action.discrete.is_some() {
            let hard = &mut out[cd..];
            hard.fill(0.0);
            hard[argmax_masked(&z[cd..], mask)] = 1.0;
        }
    }

    /// The exploring action vector: `tanh` plus Gaussian noise (clamped to `[-1, 1]`) on the
    /// continuous part, a Gumbel-max sample of the allowed choices on the discrete part.
    pub fn explore(
        &self,
        z: &[f32],
        mask: Option<&[bool]>,
        noise: f32,
        rng: &mut (impl RngCore + ?Sized),
        out: &mut [f32],
    ) {
        let cd = self.cont_dim();
        for j in 0..cd {
            let e: f32 = StandardNormal.sample(&mut *rng);
            out[j] = (z[j].tanh() + noise * e).clamp(-1.0, 1.0);
        }
        if self.action.discrete.is_some() {
            // Gumbel-max: the arg-max of the perturbed logits is a sample of softmax(z).
            let hard = &mut out[cd..];
            for (h, &l) in hard.iter_mut().zip(&z[cd..]) {
                *h = l + gumbel(&mut *rng);
            }
            let k = argmax_masked(hard, mask);
            hard.fill(0.0);
            hard[k] = 1.0;
        }
    }

    /// The environment's action for an action vector `[u, onehot]`.
    pub fn to_action(&self, v: &[f32]) -> Action {
        let cont = self.action.scale_continuous(v);
        let disc = self
            .action
            .discrete
            .map(|d| d.value_at(argmax_masked(&v[self.cont_dim()..], None)));
        Action::new(cont, disc)
    }
}

/// The MADDPG (or IDDPG) policy for every agent: one [`UnitActor`] per unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MaddpgPolicy {
    /// `maddpg` or `iddpg`.
    pub algo: String,
    /// The actors and each agent's unit (in JSON `units` and `unit_of`).
    #[serde(flatten, with = "as_units")]
    pub units: Teams<UnitActor>,
    /// Exploration noise std on the continuous part.
    pub explore_noise: f32,
}

impl MaddpgPolicy {
    /// The actor of agent `agent`'s unit.
    pub fn actor_of(&self, agent: usize) -> &UnitActor {
        self.units.actor_of(agent)
    }
}

/// MADDPG's checkpoints name a policy's teams `units` and `unit_of` (a unit is a team or, without
/// parameter sharing, one agent).
mod as_units {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    use super::UnitActor;
    use crate::team::Teams;

    #[derive(Serialize)]
    struct Out<'a> {
        units: &'a [UnitActor],
        unit_of: &'a [usize],
    }

    #[derive(Deserialize)]
    struct In {
        units: Vec<UnitActor>,
        unit_of: Vec<usize>,
    }

    pub fn serialize<S: Serializer>(t: &Teams<UnitActor>, s: S) -> Result<S::Ok, S::Error> {
        Out {
            units: &t.teams,
            unit_of: &t.team_of,
        }
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Teams<UnitActor>, D::Error> {
        let In { units, unit_of } = In::deserialize(d)?;
        Ok(Teams {
            teams: units,
            team_of: unit_of,
        })
    }
}

impl Policy for MaddpgPolicy {
    fn algo(&self) -> &str {
        &self.algo
    }

    fn n_agents(&self) -> usize {
        self.units.n_agents()
    }

    fn obs_dim(&self, agent: usize) -> usize {
        self.actor_of(agent).input.obs_dim
    }

    fn act(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        explore: Option<&mut dyn RngCore>,
        s: &mut Scratch,
    ) -> Action {
        let a = self.actor_of(agent);
        s.input.clear();
        a.input(obs, agent, &mut s.input);
        let z = a.actor.forward(&s.input, 1, &mut s.cache);
        s.output.clear();
        s.output.resize(a.act_dim(), 0.0);
        match explore {
            Some(rng) => a.explore(z, None, self.explore_noise, rng, &mut s.output),
            None => a.greedy(z, None, &mut s.output),
        }
        a.to_action(&s.output)
    }

    /// `tanh` on the continuous part and the arg-max of the allowed logits.
    fn act_masked(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        mask: &[bool],
        s: &mut Scratch,
    ) -> Action {
        let a = self.actor_of(agent);
        s.input.clear();
        a.input(obs, agent, &mut s.input);
        let z = a.actor.forward(&s.input, 1, &mut s.cache);
        s.output.clear();
        s.output.resize(a.act_dim(), 0.0);
        a.greedy(z, Some(mask), &mut s.output);
        a.to_action(&s.output)
    }

    fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("policy serialises")
    }
}
