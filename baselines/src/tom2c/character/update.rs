//! The character variant's two updates, on segments of `a2c_steps` steps as the code's
//! `optimize_Policy` / `optimize_ToM` loop over `A2C_steps` segments (`train.py:139-269,
//! 34-137`; CN's single segment is its whole 10-decision episode).
//!
//! * **A2C** on one segment index of every episode of the batch: the ToM GRU re-run from the
//!   segment's stored states with the current weights (the code re-runs the batch,
//!   `train.py:192-207`, with the hidden state carried, the fix of its `hToM` typo), the
//!   acting-time Gumbel noise reused, the log-probabilities of the recorded actions; `R`
//!   bootstrapped from the value of the step after the segment (detached), 0 at the episode's
//!   end (`train.py:209-218`); `(sum_t [-sum_i log pi_i gae_t - c_H sum_i H_i] + c_V sum_t
//!   sum_i 0.5 A_t^2) / (4 E)`, clipped to `max_grad_norm`, one AMSGrad step.
//! * **ToM** every `tom_frozen` segments, over those segments unrolled from the first one's
//!   stored states (truncated backpropagation through time at that start): the squared error of
//!   every sensed pair's character estimate against the true character plus `obs_est_coef`
//!   times the action-estimation loss (squared error of the continuous part in the normalised
//!   space, cross-entropy of the choice), summed and divided by the episodes; clipped to
//!   `tom_max_grad_norm`, one AMSGrad step.

use super::super::update::{step_group, PolicyStats};
use super::super::Tom2cConfig;
use super::net::{CharNet, CharTomStep};
use super::pass::{CharInputs, CharPass};
use super::policy::{CharPolicy, StepBufs, StepRecord};
use super::rollout::EpisodeData;
use crate::adam::Adam;
use crate::mappo::{backprop, softmax};
use crate::nn::MlpCache;

/// What one ToM step measured.
#[derive(Clone, Copy, Debug, Default)]
pub struct CharTomStats {
    /// Squared error of the character estimates per sensed pair.
    pub char_loss: f32,
    /// Action-estimation loss per sensed pair.
    pub act_loss: f32,
    /// Mean absolute error of the character estimates per pair and dimension.
    pub char_l1: f32,
    /// The same for the constant guess: the mean character of the batch's agents.
    pub char_l1_mean: f32,
    /// The group's gradient norm before clipping.
    pub grad_norm: f32,
}

/// The states of `e`'s agents at the start of segment `seg`, one row per agent.
fn snapshot(policy: &CharPolicy, e: &EpisodeData, seg: usize) -> Vec<Vec<f32>> {
    e.snapshots[seg]
        .chunks_exact(policy.state_len())
        .map(<[f32]>::to_vec)
        .collect()
}

/// Re-run the ToM side of `e` over steps `t0..t_end` from segment `seg`'s stored states with the
/// current weights: the policy's inputs of each step.
fn replay(
    policy: &CharPolicy,
    e: &EpisodeData,
    seg: usize,
    t0: usize,
    t_end: usize,
    bufs: &mut StepBufs,
) -> Vec<CharInputs> {
    let mut states = snapshot(policy, e, seg);
    let mut out = Vec::with_capacity(t_end - t0);
    for t in t0..t_end {
        let rec = &e.steps[t];
        let mut x = CharInputs {
            obs: rec.inputs.obs.clone(),
            sensed: rec.inputs.sensed.clone(),
            noise: rec.inputs.noise.clone(),
            ..Default::default()
        };
        let mut rows: Vec<&mut [f32]> = states.iter_mut().map(|s| s.as_mut_slice()).collect();
        policy.tom_forward(&mut x, &mut rows, bufs);
        remember_actions(policy, rec, &mut states);
        out.push(x);
    }
    out
}

/// The A2C step on segment `seg` of `episodes` with their (normalised) rewards at discount
/// `gamma`; `None` when no episode is that long.
#[allow(clippy::too_many_arguments)]
pub fn policy_update(
    pass: &mut CharPass,
    policy: &mut CharPolicy,
    opt: &mut [Adam],
    cfg: &Tom2cConfig,
    episodes: &[(&EpisodeData, Vec<f32>)],
    seg: usize,
    gamma: f32,
    nan_fault: bool,
) -> Option<PolicyStats> {
    let s = policy.net.shape.clone();
    let (n, cd, od) = (s.agents, s.cont, s.action());
    let seg_len = cfg.a2c_steps;
    let mut all = CharInputs::default();
    let mut blocks = Vec::new();
    let mut bufs = StepBufs::default();
    for (ei, (e, _)) in episodes.iter().enumerate() {
        let len = e.steps.len();
        let t0 = seg * seg_len;
        if t0 >= len {
            continue;
        }
        let t1 = (t0 + seg_len).min(len);
        let boot = t1 < len;
        for x in replay(policy, e, seg, t0, t1 + usize::from(boot), &mut bufs) {
            all.extend(&x);
        }
        blocks.push((ei, t0, t1, boot));
    }
    if blocks.is_empty() {
        return None;
    }
    let net = &policy.net;
    pass.forward(net, &all, policy.gumbel_tau, true, true);
    let instances = pass.values.len();
    let mut d_out = vec![0.0; instances * n * od];
    let mut d_values = vec![0.0; instances];
    let mut d_log_std = vec![0.0; cd];
    let mut probs = Vec::new();
    let scale = 1.0 / (4.0 * blocks.len() as f32);
    let mut stats = PolicyStats::default();
    let (mut at, mut rows_seen) = (0, 0usize);
    for &(ei, t0, t1, boot) in &blocks {
        let (e, rewards) = &episodes[ei];
        let steps = t1 - t0;
        let mut r_acc = if boot { pass.values[at + steps] } else { 0.0 };
        let mut v_next = r_acc;
        let mut gae = 0.0f32;
        for t in (t0..t1).rev() {
            let inst = at + (t - t0);
            let v = pass.values[inst];
            r_acc = gamma * r_acc + rewards[t];
            let adv = r_acc - v;
            stats.value_loss += cfg.value_coef * n as f32 * 0.5 * adv * adv * scale;
            d_values[inst] = cfg.value_coef * n as f32 * (v - r_acc) * scale;
            let delta = rewards[t] + gamma * v_next - v;
            gae = gamma * cfg.gae_lambda * gae + delta;
            v_next = v;
            let rec = &e.steps[t];
            for i in 0..n {
                if !rec.active[i] {
                    continue;
                }
                let row = inst * n + i;
                let k = policy.choice(rec, i).map(|k| k as usize);
                let (lp, h) = backprop(
                    &pass.out[row * od..(row + 1) * od],
                    &net.log_std,
                    rec.mask(i, s.choices),
                    &rec.u[i * cd..(i + 1) * cd],
                    k,
                    -gae * scale,
                    -cfg.entropy_coef * scale,
                    &mut d_out[row * od..(row + 1) * od],
                    &mut d_log_std,
                    &mut probs,
                );
                stats.entropy += h;
                rows_seen += 1;
                stats.actor_loss += (-lp * gae - cfg.entropy_coef * h) * scale;
            }
        }
        at += steps + usize::from(boot);
    }
    stats.entropy /= rows_seen.max(1) as f32;
    if nan_fault {
        stats.actor_loss = f32::NAN;
        return Some(stats);
    }
    let mut g = net.zeros_like();
    pass.backward(net, &all, &d_out, &d_values, policy.gumbel_tau, &mut g);
    for (a, b) in g.log_std.iter_mut().zip(&d_log_std) {
        *a += b;
    }
    stats.grad_norm = step_group(
        policy.net.policy_params_mut(),
        g.policy_params_mut(),
        opt,
        cfg.max_grad_norm,
    );
    Some(stats)
}

/// The ToM step over segments `seg0..seg1` of `episodes`; `None` when no episode reaches
/// `seg0`.
pub fn tom_update(
    policy: &mut CharPolicy,
    opt: &mut [Adam],
    cfg: &Tom2cConfig,
    episodes: &[&EpisodeData],
    seg0: usize,
    seg1: usize,
) -> Option<CharTomStats> {
    let (_, mut g, mut stats) = tom_loss(policy, cfg, episodes, seg0, seg1)?;
    stats.grad_norm = step_group(
        policy.net.tom_params_mut(),
        g.tom_params_mut(),
        opt,
        cfg.tom_max_grad_norm,
    );
    Some(stats)
}

/// The squared error, the L1 error and the constant guess's L1 error of one character estimate
/// `est` against `truth`; `d` gets the squared error's gradient over `count`.
fn char_error(
    est: &[f32],
    truth: &[f32],
    guess: &[f32],
    count: f32,
    d: &mut [f32],
) -> (f32, f32, f32) {
    let (mut se, mut l1, mut l1m) = (0.0f32, 0.0f32, 0.0f32);
    for q in 0..est.len() {
        let diff = est[q] - truth[q];
        se += diff * diff;
        l1 += diff.abs();
        l1m += (guess[q] - truth[q]).abs();
        d[q] = 2.0 * diff / count;
    }
    (se, l1, l1m)
}

/// The action-estimation loss of one output row `out` (means, then logits) against the
/// action taken (`u` clamped to `[-1, 1]`, choice `k`): squared error plus cross-entropy; `d`
/// gets its gradient times `scale`.
fn action_error(
    out: &[f32],
    u: &[f32],
    k: Option<usize>,
    scale: f32,
    d: &mut [f32],
    probs: &mut [f32],
) -> f32 {
    let cd = u.len();
    let mut al = 0.0f32;
    for q in 0..cd {
        let diff = out[q] - u[q].clamp(-1.0, 1.0);
        al += diff * diff;
        d[q] = scale * 2.0 * diff;
    }
    if let Some(kj) = k {
        softmax(&out[cd..], &[], probs);
        al -= probs[kj].max(1e-30).ln();
        for (q, &pq) in probs.iter().enumerate() {
            let ind = if q == kj { 1.0 } else { 0.0 };
            d[cd + q] = scale * (pq - ind);
        }
    }
    al
}

/// Record every agent's action of step `rec` in its state (`states`, one per agent).
fn remember_actions(policy: &CharPolicy, rec: &StepRecord, states: &mut [Vec<f32>]) {
    let cd = policy.net.shape.cont;
    for (i, st) in states.iter_mut().enumerate() {
        policy.remember_action(st, &rec.u[i * cd..(i + 1) * cd], policy.choice(rec, i));
    }
}

/// One step's gathered pairs: `(episode, i, j)`.
type Pairs = Vec<(usize, usize, usize)>;

/// The ToM loss over segments `seg0..seg1` of `episodes`, its gradient (a
/// [`CharNet::zeros_like`] holding it) and the statistics.
pub fn tom_loss(
    policy: &CharPolicy,
    cfg: &Tom2cConfig,
    episodes: &[&EpisodeData],
    seg0: usize,
    seg1: usize,
) -> Option<(f64, CharNet, CharTomStats)> {
    let net = &policy.net;
    let s = &net.shape;
    let (n, h, k, p, d, cd, nd) = (
        s.agents,
        net.hidden(),
        s.character,
        s.pairs,
        s.obs,
        s.cont,
        s.choices,
    );
    let a_dim = s.action();
    let seg_len = cfg.a2c_steps;
    let t0 = seg0 * seg_len;
    let live: Vec<&EpisodeData> = episodes
        .iter()
        .copied()
        .filter(|e| e.steps.len() > t0)
        .collect();
    if live.is_empty() {
        return None;
    }
    let count = live.len() as f32;
    let span = live
        .iter()
        .map(|e| e.steps.len().min(seg1 * seg_len) - t0)
        .max()
        .unwrap_or(0);
    let mut states: Vec<Vec<Vec<f32>>> = live.iter().map(|e| snapshot(policy, e, seg0)).collect();
    // The constant guess: the mean character of the batch's agents.
    let mut mean_c = vec![0.0f32; k];
    for e in &live {
        for c in &e.characters {
            for (m, v) in mean_c.iter_mut().zip(c) {
                *m += v / (live.len() * e.characters.len()) as f32;
            }
        }
    }
    let mut steps: Vec<(CharTomStep, Pairs, Vec<f32>, Vec<f32>)> = Vec::with_capacity(span);
    let mut fcache = MlpCache::default();
    let mut stats = CharTomStats::default();
    let mut total = 0.0f64;
    let mut seen = 0usize;
    let mut probs = vec![0.0; nd];
    for dt in 0..span {
        let (mut x, mut hs, mut fp) = (Vec::new(), Vec::new(), Vec::new());
        let mut pairs: Pairs = Vec::new();
        for (ei, e) in live.iter().enumerate() {
            let t = t0 + dt;
            if t >= e.steps.len() || t >= seg1 * seg_len {
                continue;
            }
            let rec = &e.steps[t];
            let f = net.encoder.forward(&rec.inputs.obs, n, &mut fcache);
            for i in 0..n {
                for q in 0..rec.inputs.used(i, p) {
                    let j = rec.inputs.sensed[i * p + q] as usize;
                    x.extend_from_slice(&rec.inputs.obs[j * d..(j + 1) * d]);
                    x.extend_from_slice(&states[ei][j][n * h..n * h + a_dim]);
                    hs.extend_from_slice(&states[ei][i][j * h..(j + 1) * h]);
                    fp.extend_from_slice(&f[i * h..(i + 1) * h]);
                    pairs.push((ei, i, j));
                }
            }
        }
        let mut c = CharTomStep::default();
        net.tom_step(&x, &mut hs, &fp, true, &mut c);
        let mut d_chat = vec![0.0; pairs.len() * k];
        let mut d_act = vec![0.0; pairs.len() * a_dim];
        let act = c.act_out().to_vec();
        for (r, &(ei, i, j)) in pairs.iter().enumerate() {
            let e = live[ei];
            let rec = &e.steps[t0 + dt];
            states[ei][i][j * h..(j + 1) * h].copy_from_slice(&hs[r * h..(r + 1) * h]);
            let (se, l1, l1m) = char_error(
                &c.chat[r * k..(r + 1) * k],
                &e.characters[j],
                &mean_c,
                count,
                &mut d_chat[r * k..(r + 1) * k],
            );
            stats.char_loss += se;
            stats.char_l1 += l1 / k as f32;
            stats.char_l1_mean += l1m / k as f32;
            let al = action_error(
                &act[r * a_dim..(r + 1) * a_dim],
                &rec.u[j * cd..(j + 1) * cd],
                (nd > 0).then(|| rec.k[j] as usize),
                cfg.obs_est_coef / count,
                &mut d_act[r * a_dim..(r + 1) * a_dim],
                &mut probs,
            );
            stats.act_loss += al;
            total += ((se + cfg.obs_est_coef * al) / count) as f64;
            seen += 1;
        }
        for (ei, e) in live.iter().enumerate() {
            let t = t0 + dt;
            if t < e.steps.len() && t < seg1 * seg_len {
                remember_actions(policy, &e.steps[t], &mut states[ei]);
            }
        }
        steps.push((c, pairs, d_chat, d_act));
    }
    let mut g = net.zeros_like();
    let mut d_tab: Vec<Vec<f32>> = vec![vec![0.0; n * n * h]; live.len()];
    for (c, pairs, d_chat, d_act) in steps.iter_mut().rev() {
        let mut d_h = vec![0.0; pairs.len() * h];
        for (r, &(ei, i, j)) in pairs.iter().enumerate() {
            let at = (i * n + j) * h;
            d_h[r * h..(r + 1) * h].copy_from_slice(&d_tab[ei][at..at + h]);
        }
        net.tom_step_backward(c, d_chat, d_act, &mut d_h, &mut g);
        for (r, &(ei, i, j)) in pairs.iter().enumerate() {
            let at = (i * n + j) * h;
            d_tab[ei][at..at + h].copy_from_slice(&d_h[r * h..(r + 1) * h]);
        }
    }
    let seen_f = seen.max(1) as f32;
    stats.char_loss /= seen_f;
    stats.act_loss /= seen_f;
    stats.char_l1 /= seen_f;
    stats.char_l1_mean /= seen_f;
    Some((total, g, stats))
}
