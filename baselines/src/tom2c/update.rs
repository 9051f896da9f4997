//! ToM2C's two updates (`train.py`): the A2C step of the policy group on a batch of episodes
//! (`optimize_Policy`, `train.py:139-269`) and the supervised step of the ToM group
//! (`optimize_ToM`, `train.py:34-137`).
//!
//! * **A2C**: every decision of the batch through the current policy side at once (the beliefs
//!   and the Gumbel noise are those of acting time: the ToM group has not changed since, and
//!   reusing the noise fixes the code's re-sampling, `train.py:192-207`); backward over each
//!   episode `R <- gamma R + r_t`, `A_t = R - V_t`, `delta_t = r_t + gamma V_{t+1} - V_t`,
//!   `gae <- gamma lambda gae + delta_t`, the episode's end terminal (`R = 0` after the last
//!   decision, `train.py:209-218`); the loss `(sum_t [-sum_i log pi_i(a_i) gae_t - c_H sum_i
//!   H_i] + c_V sum_t sum_i 0.5 A_t^2) / (4 E)` over `E` episodes (`train.py:231-255`: the team
//!   value repeated for every agent, the `/ (workers * 4)`), its gradient clipped to
//!   `max_grad_norm` over the group, one AMSGrad step.
//! * **ToM**: the ToM GRU unrolled over each episode from zero states (perception from the
//!   current weights, read as constants), the goal loss `-log P_i(j, a_j)` over every sensed
//!   pair, and `obs_est_coef` times the binary cross-entropy of the observation estimate against
//!   `j`'s covered target, summed and divided by the episodes (`train.py:107-113`); clipped to
//!   `tom_max_grad_norm`, one AMSGrad step. The labels are the targets the agents chose: the code
//!   draws fresh ones from the current policy at update time (`train.py:94-99`), which the
//!   recorded choices equal in distribution when the policy has not moved; stated, a deviation.

use super::net::{Perception, Tom2cNet, TomStep};
use super::pass::{PolicyPass, StepInputs};
use super::policy::Decision;
use super::rollout::EpisodeData;
use super::Tom2cConfig;
use crate::adam::Adam;

/// What one A2C step measured.
#[derive(Clone, Copy, Debug, Default)]
pub struct PolicyStats {
    /// The policy-gradient part of the loss (with the entropy bonus).
    pub actor_loss: f32,
    /// The value part.
    pub value_loss: f32,
    /// Mean entropy of the agents' target policies.
    pub entropy: f32,
    /// The group's gradient norm before clipping.
    pub grad_norm: f32,
}

/// What one ToM step measured.
#[derive(Clone, Copy, Debug, Default)]
pub struct TomStats {
    /// Goal cross-entropy per sensed pair and decision.
    pub goal_loss: f32,
    /// Observation-estimation cross-entropy per sensed pair, target and decision.
    pub obs_loss: f32,
    /// How often the belief's arg-max is the target the agent chose.
    pub accuracy: f32,
    /// The group's gradient norm before clipping.
    pub grad_norm: f32,
}

fn concat(decisions: &[&Decision]) -> (StepInputs, Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut x = StepInputs::default();
    let (mut tom, mut p, mut noise) = (Vec::new(), Vec::new(), Vec::new());
    for d in decisions {
        x.rel.extend_from_slice(&d.inputs.rel);
        x.others.extend_from_slice(&d.inputs.others);
        x.visible.extend_from_slice(&d.inputs.visible);
        x.cover.extend_from_slice(&d.inputs.cover);
        tom.extend_from_slice(&d.tom);
        p.extend_from_slice(&d.p);
        noise.extend_from_slice(&d.noise);
    }
    (x, tom, p, noise)
}

/// Clip the group's gradient to `max_norm` (one norm over all its vectors) and step.
pub fn step_group(
    params: Vec<&mut Vec<f32>>,
    grads: Vec<&mut Vec<f32>>,
    opt: &mut [Adam],
    max_norm: f32,
) -> f32 {
    let norm = grads
        .iter()
        .flat_map(|g| g.iter())
        .map(|&v| (v as f64) * (v as f64))
        .sum::<f64>()
        .sqrt() as f32;
    let scale = if norm.is_finite() && norm > max_norm {
        max_norm / (norm + 1e-6)
    } else {
        1.0
    };
    for ((p, g), o) in params.into_iter().zip(grads).zip(opt) {
        if scale != 1.0 {
            for v in g.iter_mut() {
                *v *= scale;
            }
        }
        o.step(p, g);
    }
    norm
}

/// The A2C step on `episodes` with their (normalised) rewards at discount `gamma`; `pass`
/// holds the buffers (kept between updates so that they are not allocated again).
#[allow(clippy::too_many_arguments)]
pub fn policy_update(
    pass: &mut PolicyPass,
    net: &mut Tom2cNet,
    opt: &mut [Adam],
    cfg: &Tom2cConfig,
    episodes: &[(&EpisodeData, Vec<f32>)],
    gamma: f32,
    nan_fault: bool,
) -> PolicyStats {
    let (n, m) = (net.agents, net.targets);
    let decisions: Vec<&Decision> = episodes
        .iter()
        .flat_map(|(e, _)| e.decisions.iter())
        .collect();
    let (x, tom, p, noise) = concat(&decisions);
    pass.forward(net, &x, &tom, &p, &noise, cfg.gumbel_tau, true, true);
    let instances = decisions.len();
    let mut d_scores = vec![0.0; instances * n * m];
    let mut d_values = vec![0.0; instances];
    let scale = 1.0 / (4.0 * episodes.len() as f32);
    let mut stats = PolicyStats::default();
    let mut at = 0;
    for (e, rewards) in episodes {
        let t_len = e.decisions.len();
        let (mut r_acc, mut gae) = (0.0f32, 0.0f32);
        for t in (0..t_len).rev() {
            let inst = at + t;
            let v = pass.values[inst];
            let v_next = if t + 1 < t_len {
                pass.values[inst + 1]
            } else {
                0.0
            };
            r_acc = gamma * r_acc + rewards[t];
            let adv = r_acc - v;
            stats.value_loss += cfg.value_coef * n as f32 * 0.5 * adv * adv * scale;
            d_values[inst] = cfg.value_coef * n as f32 * (v - r_acc) * scale;
            let delta = rewards[t] + gamma * v_next - v;
            gae = gamma * cfg.gae_lambda * gae + delta;
            for i in 0..n {
                let row = inst * n + i;
                let pi = &pass.pi[row * m..(row + 1) * m];
                let a = e.decisions[t].targets[i];
                let logp = pi[a].max(1e-30).ln();
                let h: f32 = -pi
                    .iter()
                    .map(|&q| if q > 0.0 { q * q.ln() } else { 0.0 })
                    .sum::<f32>();
                stats.entropy += h;
                stats.actor_loss += (-logp * gae - cfg.entropy_coef * h) * scale;
                let ds = &mut d_scores[row * m..(row + 1) * m];
                for k in 0..m {
                    let ind = if k == a { 1.0 } else { 0.0 };
                    let lq = if pi[k] > 0.0 { pi[k].ln() } else { 0.0 };
                    ds[k] = (-gae * (ind - pi[k]) + cfg.entropy_coef * pi[k] * (lq + h)) * scale;
                }
            }
        }
        at += t_len;
    }
    stats.entropy /= (instances * n).max(1) as f32;
    if nan_fault {
        stats.actor_loss = f32::NAN;
        return stats;
    }
    let mut g = net.zeros_like();
    pass.backward(net, &x, &d_scores, &d_values, cfg.gumbel_tau, &mut g);
    stats.grad_norm = step_group(
        net.policy_params_mut(),
        g.policy_params_mut(),
        opt,
        cfg.max_grad_norm,
    );
    stats
}

/// The ToM step on `episodes` (every decision of each, unrolled from zero states).
pub fn tom_update(
    net: &mut Tom2cNet,
    opt: &mut [Adam],
    cfg: &Tom2cConfig,
    episodes: &[&EpisodeData],
) -> TomStats {
    let (_, mut g, mut s) = tom_loss(net, cfg, episodes);
    s.grad_norm = step_group(
        net.tom_params_mut(),
        g.tom_params_mut(),
        opt,
        cfg.tom_max_grad_norm,
    );
    s
}

/// The ToM loss of `episodes`, its gradient (a [`Tom2cNet::zeros_like`] holding it) and the
/// statistics; episodes of equal length are unrolled together.
pub fn tom_loss(
    net: &Tom2cNet,
    cfg: &Tom2cConfig,
    episodes: &[&EpisodeData],
) -> (f64, Tom2cNet, TomStats) {
    let (n, m, h) = (net.agents, net.targets, net.hidden());
    let mut g = net.zeros_like();
    let mut stats = TomStats::default();
    let count = episodes.len().max(1) as f32;
    let mut lengths: Vec<usize> = episodes.iter().map(|e| e.decisions.len()).collect();
    lengths.sort_unstable();
    lengths.dedup();
    let (mut pairs_seen, mut est_seen, mut hits) = (0usize, 0usize, 0usize);
    let mut total = 0.0f64;
    for &t_len in lengths.iter().filter(|&&l| l > 0) {
        let group: Vec<&EpisodeData> = episodes
            .iter()
            .copied()
            .filter(|e| e.decisions.len() == t_len)
            .collect();
        let rows = group.len() * n;
        let mut hs = vec![0.0; rows * n * h];
        let mut steps: Vec<TomStep> = vec![TomStep::default(); t_len];
        let mut d_logits: Vec<Vec<f32>> = Vec::with_capacity(t_len);
        let mut d_est: Vec<Vec<f32>> = Vec::with_capacity(t_len);
        let mut perception = Perception::default();
        for (t, step) in steps.iter_mut().enumerate() {
            let ds: Vec<&Decision> = group.iter().map(|e| &e.decisions[t]).collect();
            let (x, ..) = concat(&ds);
            let tom_x: Vec<f32> = ds.iter().flat_map(|d| d.tom_x.iter().copied()).collect();
            net.perceive(&x.rel, rows, &mut perception);
            let pc = &perception.attention;
            net.tom_step(&tom_x, &mut hs, &pc.z, &pc.global, rows, true, step);
            let mut dl = vec![0.0; rows * n * m];
            let mut de = vec![0.0; rows * n * m];
            let est = step.est_logits();
            for (b, d) in ds.iter().enumerate() {
                for i in 0..n {
                    let a = b * n + i;
                    for j in 0..n {
                        if j == i || !d.inputs.visible[i * n + j] {
                            continue;
                        }
                        let pr = &step.p[(a * n + j) * m..(a * n + j + 1) * m];
                        let label = d.targets[j];
                        let ce = -pr[label].max(1e-30).ln();
                        total += ce as f64 / count as f64;
                        stats.goal_loss += ce;
                        pairs_seen += 1;
                        let best = (0..m).fold(0, |bk, k| if pr[k] > pr[bk] { k } else { bk });
                        hits += usize::from(best == label);
                        for k in 0..m {
                            let ind = if k == label { 1.0 } else { 0.0 };
                            dl[(a * n + j) * m + k] = (pr[k] - ind) / count;
                            let l = est[(a * n + j) * m + k];
                            let y = if d.inputs.cover[j] == k { 1.0 } else { 0.0 };
                            let s = 1.0 / (1.0 + (-l).exp());
                            // BCE with logits, stable form.
                            let bce = l.max(0.0) - l * y + (-l.abs()).exp().ln_1p();
                            total += (cfg.obs_est_coef * bce) as f64 / count as f64;
                            stats.obs_loss += bce;
                            est_seen += 1;
                            de[(a * n + j) * m + k] = cfg.obs_est_coef * (s - y) / count;
                        }
                    }
                }
            }
            d_logits.push(dl);
            d_est.push(de);
        }
        let mut d_h = vec![0.0; rows * n * h];
        for t in (0..t_len).rev() {
            net.tom_step_backward(&mut steps[t], &d_logits[t], &d_est[t], &mut d_h, &mut g);
        }
    }
    stats.goal_loss /= pairs_seen.max(1) as f32;
    stats.obs_loss /= est_seen.max(1) as f32;
    stats.accuracy = hits as f32 / pairs_seen.max(1) as f32;
    (total, g, stats)
}
