//! The SAC actor and policy, and the per-row pieces of its losses.
//!
//! An actor maps `[o, id]` to `z = [mean (d), raw log-std (d), logits (n)]` for a `d`-dimensional
//! continuous part and `n` discrete choices (either may be absent). The continuous part is a
//! tanh-squashed Gaussian: `log_std = lo + (hi - lo) (tanh(raw) + 1) / 2` (CleanRL's bounding),
//! `u = mean + exp(log_std) e` with `e ~ N(0, 1)`, `a = tanh(u)` in `[-1, 1]` (scaled onto the
//! action box for the environment), and
//! `log pi(a) = sum_j [-e_j^2 / 2 - log_std_j - ln(2 pi) / 2 - ln(1 - tanh(u_j)^2)]`, the last
//! term (the log-det of the squashing Jacobian) in the stable form
//! `ln(1 - tanh(u)^2) = 2 (ln 2 - u - softplus(-2u))`. The discrete part is the categorical
//! `softmax(logits)` over the allowed choices. A hybrid action is drawn from the product, so its
//! log-probability is the sum of the parts'.
//!
//! The *action vector* the replay and the critics hold is `[a, onehot]`. Evaluation is
//! deterministic: `tanh(mean)` and the arg-max of the allowed logits.

use eftb_api::Action;
use rand::RngCore;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::maddpg::{argmax_masked, gumbel};
use crate::nn::Mlp;
use crate::policy::{Policy, Scratch};
use crate::team::{ActionLayout, InputLayout, Teams};

/// `ln(2 pi) / 2`.
const HALF_LN_2PI: f32 = 0.918_938_5;

/// `ln(1 + e^x)`, without overflow.
pub fn softplus(x: f32) -> f32 {
    x.max(0.0) + (-x.abs()).exp().ln_1p()
}

/// `ln(1 - tanh(u)^2)`, the log-derivative of `tanh`, as `2 (ln 2 - u - softplus(-2u))`
/// (finite for every finite `u`, where `1 - tanh(u)^2` rounds to 0 for `|u| > 9`).
pub fn log1m_tanh2(u: f32) -> f32 {
    2.0 * (std::f32::consts::LN_2 - u - softplus(-2.0 * u))
}

/// The log-std of raw output `raw`, bounded onto `[lo, hi]` by `tanh`, and its derivative.
pub fn bounded_log_std(raw: f32, lo: f32, hi: f32) -> (f32, f32) {
    let t = raw.tanh();
    (
        lo + 0.5 * (hi - lo) * (t + 1.0),
        0.5 * (hi - lo) * (1.0 - t * t),
    )
}

/// Whether choice `k` is allowed by `mask` (an all-false mask allows everything, as
/// [`argmax_masked`]).
fn allows(mask: &[bool], any: bool, k: usize) -> bool {
    !any || mask[k]
}

/// The squashed-Gaussian sample of `mean`, raw log-std `raw` (bounds `lo`, `hi`) and standard
/// normal noise `noise` (all `d` values): writes `a = tanh(mean + exp(log_std) noise)` and
/// returns `log pi(a)` with the log-det correction.
pub fn squashed_sample(
    mean: &[f32],
    raw: &[f32],
    noise: &[f32],
    lo: f32,
    hi: f32,
    a: &mut [f32],
) -> f32 {
    let mut logp = 0.0;
    for j in 0..mean.len() {
        let (ls, _) = bounded_log_std(raw[j], lo, hi);
        let u = mean[j] + ls.exp() * noise[j];
        a[j] = u.tanh();
        logp += -0.5 * noise[j] * noise[j] - ls - HALF_LN_2PI - log1m_tanh2(u);
    }
    logp
}

/// Backward of [`squashed_sample`] (reparameterised, `noise` fixed) for a loss with gradient
/// `da` with respect to `a` and `dlogp` with respect to `log pi(a)`: writes the gradients with
/// respect to `mean` and `raw`. `a` is the sample [`squashed_sample`] wrote.
#[allow(clippy::too_many_arguments)]
pub fn squashed_backward(
    raw: &[f32],
    noise: &[f32],
    lo: f32,
    hi: f32,
    a: &[f32],
    da: &[f32],
    dlogp: f32,
    dmean: &mut [f32],
    draw: &mut [f32],
) {
    for j in 0..raw.len() {
        let (ls, dls) = bounded_log_std(raw[j], lo, hi);
        // d/du of -ln(1 - tanh(u)^2) is 2 tanh(u); u = mean + sigma e.
        let gu = da[j] * (1.0 - a[j] * a[j]) + dlogp * 2.0 * a[j];
        dmean[j] = gu;
        draw[j] = (gu * ls.exp() * noise[j] - dlogp) * dls;
    }
}

/// The categorical of `logits` over the allowed choices (an all-false mask allows all): writes
/// the probabilities `p` (0 for masked choices) and their logarithms `logp` (0 where masked).
pub fn masked_softmax(logits: &[f32], mask: &[bool], p: &mut [f32], logp: &mut [f32]) {
    let any = mask.iter().any(|&b| b);
    let mut max = f32::NEG_INFINITY;
    for (k, &l) in logits.iter().enumerate() {
        if allows(mask, any, k) {
            max = max.max(l);
        }
    }
    let mut sum = 0.0;
    for (k, &l) in logits.iter().enumerate() {
        p[k] = if allows(mask, any, k) {
            (l - max).exp()
        } else {
            0.0
        };
        sum += p[k];
    }
    let ln_sum = sum.ln();
    for (k, &l) in logits.iter().enumerate() {
        if allows(mask, any, k) {
            p[k] /= sum;
            logp[k] = l - max - ln_sum;
        } else {
            logp[k] = 0.0;
        }
    }
}

/// The gradient with respect to the logits of `E_{k ~ p}[g_k] = sum_k p_k g_k`, where `g_k`
/// may itself be `alpha ln p_k - Q_k` (the `ln p` term's own derivative, `sum_k p_k d ln p_k`,
/// is 0): `p_j (g_j - sum_k p_k g_k)`; masked choices (`p = 0`) get 0.
pub fn expectation_backward(p: &[f32], g: &[f32], dlogits: &mut [f32]) {
    let mean: f32 = p.iter().zip(g).map(|(p, g)| p * g).sum();
    for ((d, &p), &g) in dlogits.iter_mut().zip(p).zip(g) {
        *d = if p > 0.0 { p * (g - mean) } else { 0.0 };
    }
}

/// The temperature loss `-log_alpha (x + target)` of one part and its gradient with respect to
/// `log_alpha` (`x` the batch mean of `ln pi` of the continuous part, or of `sum_k p_k ln p_k`,
/// minus the entropy, of the discrete part; treated as a constant): the SAC paper's Eq. 18 in
/// the log parameterisation, and discrete SAC's (Christodoulou 2019, Eq. 11) with the
/// expectation over the choices exact.
pub fn alpha_loss(log_alpha: f32, x: f32, target: f32) -> (f32, f32) {
    (-log_alpha * (x + target), -(x + target))
}

/// One unit's actor (a team's, or one agent's) and its action space. Inputs are `[o, id]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SacActor {
    /// The actor network, `[o, id] -> [mean, raw log-std, logits]`.
    pub actor: Mlp,
    /// The `[o, id]` input.
    #[serde(flatten)]
    pub input: InputLayout,
    /// The unit's action space.
    #[serde(flatten)]
    pub action: ActionLayout,
    /// Log-std bounds `[lo, hi]` of the continuous part.
    pub log_std_min: f32,
    /// See `log_std_min`.
    pub log_std_max: f32,
}

impl SacActor {
    /// Continuous action dimensions.
    pub fn cont_dim(&self) -> usize {
        self.action.cont_dim()
    }

    /// Number of discrete choices (0 without a discrete part).
    pub fn n_choices(&self) -> usize {
        self.action.n_choices()
    }

    /// Width of the action vector `[a, onehot]`.
    pub fn act_dim(&self) -> usize {
        self.cont_dim() + self.n_choices()
    }

    /// Width of the network's output `[mean, raw log-std, logits]`.
    pub fn out_dim(&self) -> usize {
        2 * self.cont_dim() + self.n_choices()
    }

    /// Width of `[o, id]`.
    pub fn input_dim(&self) -> usize {
        self.input.input_dim()
    }

    /// Append `[o, id]` to `out`.
    pub fn input(&self, obs: &[f32], agent: usize, out: &mut Vec<f32>) {
        self.input.input(obs, agent, out);
    }

    /// The deterministic action vector of outputs `z`: `tanh(mean)` and the one-hot arg-max of
    /// the allowed logits.
    pub fn greedy(&self, z: &[f32], mask: Option<&[bool]>, out: &mut [f32]) {
        let cd = self.cont_dim();
        for j in 0..cd {
            out[j] = z[j].tanh();
        }
        if self.action.discrete.is_some() {
            let hard = &mut out[cd..];
            hard.fill(0.0);
            hard[argmax_masked(&z[2 * cd..], mask)] = 1.0;
        }
    }

    /// A sampled action vector of outputs `z`: the squashed Gaussian and a Gumbel-max draw of
    /// the allowed choices.
    pub fn sample(
        &self,
        z: &[f32],
        mask: Option<&[bool]>,
        rng: &mut (impl RngCore + ?Sized),
        out: &mut [f32],
    ) {
        let cd = self.cont_dim();
        for j in 0..cd {
            let e: f32 = StandardNormal.sample(&mut *rng);
            let (ls, _) = bounded_log_std(z[cd + j], self.log_std_min, self.log_std_max);
            out[j] = (z[j] + ls.exp() * e).tanh();
        }
        if self.action.discrete.is_some() {
            let hard = &mut out[cd..];
            for (h, &l) in hard.iter_mut().zip(&z[2 * cd..]) {
                *h = l + gumbel(&mut *rng);
            }
            let k = argmax_masked(hard, mask);
            hard.fill(0.0);
            hard[k] = 1.0;
        }
    }

    /// The environment's action for an action vector `[a, onehot]`.
    pub fn to_action(&self, v: &[f32]) -> Action {
        let cont = self.action.scale_continuous(v);
        let disc = self
            .action
            .discrete
            .map(|d| d.value_at(argmax_masked(&v[self.cont_dim()..], None)));
        Action::new(cont, disc)
    }
}

/// The SAC (ISAC, MASAC) policy for every agent: one [`SacActor`] per unit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SacPolicy {
    /// `sac`, `isac` or `masac`.
    pub algo: String,
    /// The actors and each agent's unit (in JSON `teams` and `team_of`).
    #[serde(flatten)]
    pub units: Teams<SacActor>,
}

impl SacPolicy {
    /// The actor of agent `agent`'s unit.
    pub fn actor_of(&self, agent: usize) -> &SacActor {
        self.units.actor_of(agent)
    }

    fn act_with(
        &self,
        agent: usize,
        obs: &[f32],
        mask: Option<&[bool]>,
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
            Some(rng) => a.sample(z, mask, rng, &mut s.output),
            None => a.greedy(z, mask, &mut s.output),
        }
        a.to_action(&s.output)
    }
}

impl Policy for SacPolicy {
    fn algo(&self) -> &str {
        &self.algo
    }

    fn n_agents(&self) -> usize {
        self.units.n_agents()
    }

    fn obs_dim(&self, agent: usize) -> usize {
        self.actor_of(agent).input.obs_dim
    }

    /// Deterministic (`tanh(mean)`, arg-max) without `explore`; a sample of the policy with it.
    fn act(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        explore: Option<&mut dyn RngCore>,
        s: &mut Scratch,
    ) -> Action {
        self.act_with(agent, obs, None, explore, s)
    }

    /// `tanh(mean)` and the arg-max of the allowed logits.
    fn act_masked(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        mask: &[bool],
        s: &mut Scratch,
    ) -> Action {
        self.act_with(agent, obs, Some(mask), None, s)
    }

    fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("policy serialises")
    }
}
