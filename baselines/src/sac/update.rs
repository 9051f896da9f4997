//! One SAC / ISAC / MASAC update, top to bottom, from one minibatch of joint transitions shared
//! by every unit:
//! 1. every agent's next action, sampled from its current actor at `o'` (SAC has no target
//!    actor), with each choice's probability and the continuous part's `ln pi`;
//! 2. each unit's twin critics: the soft target
//!    `y = r + gamma (1 - term) [sum_k p'_k (min_c Q'_c(.., k) - alpha_d ln p'_k) - alpha_c ln pi'_c]`
//!    ([`soft_value`]) and the squared error of the stored choice's output ([`critic_loss`]);
//! 3. each unit's actor ([`actor_loss`]): the other agents' actions sampled at `o` from their
//!    current actors (held fixed), its own reparameterised;
//! 4. both temperatures ([`crate::sac::alpha_loss`]) from the actor step's `ln pi` and entropy;
//! 5. Polyak steps of the target critics.
//!
//! Each unit's critics read agent `i`'s continuous part only (its discrete slot of the joint
//! action is zero) and give one value per choice of agent `i`.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::actor::{actor_loss, ActorBatch};
use super::policy::{masked_softmax, squashed_sample};
use super::{Layout, Sac, SacPolicy, Unit, Variant, Work};
use crate::maddpg::{argmax_masked, gumbel, JointBuffer};
use crate::nn::{clip_grad_norm, Mlp, MlpCache};
use crate::team::push_id;

/// What one update measured (means over units; the temperatures before their step).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Critic loss: the mean of the two critics' mean squared TD errors.
    pub critic: f32,
    /// Actor loss ([`actor_loss`]).
    pub actor: f32,
    /// Mean `Q_1(s, a)` of the replayed actions, before the critics' step.
    pub q: f32,
    /// Continuous temperature.
    pub alpha_c: f32,
    /// Discrete temperature.
    pub alpha_d: f32,
    /// Mean `ln pi` of the continuous part's samples in the actor step (0 without one).
    pub log_prob: f32,
    /// Mean entropy of the discrete part in the actor step (0 without one).
    pub entropy_d: f32,
    /// Critics' gradient norm before clipping (mean of the two).
    pub critic_norm: f32,
    /// Actor's gradient norm before clipping.
    pub actor_norm: f32,
}

impl UpdateStats {
    fn fields(&self) -> [f32; 9] {
        [
            self.critic,
            self.actor,
            self.q,
            self.alpha_c,
            self.alpha_d,
            self.log_prob,
            self.entropy_d,
            self.critic_norm,
            self.actor_norm,
        ]
    }

    /// Whether every statistic is finite.
    pub fn all_finite(&self) -> bool {
        self.fields().iter().all(|v| v.is_finite())
    }

    /// Add `o` field by field.
    pub(super) fn add(&mut self, o: &UpdateStats) {
        self.critic += o.critic;
        self.actor += o.actor;
        self.q += o.q;
        self.alpha_c += o.alpha_c;
        self.alpha_d += o.alpha_d;
        self.log_prob += o.log_prob;
        self.entropy_d += o.entropy_d;
        self.critic_norm += o.critic_norm;
        self.actor_norm += o.actor_norm;
    }
}

/// Append the critic input of agent `i` at buffer row `b` to `out`: `[s, joint action with
/// i's discrete slot zeroed, id]` (`centralised`) or `[o_i, id, a^c_i]`; `next` reads `s'` /
/// `o'_i`. Returns the offset of agent `i`'s continuous part inside the row.
#[allow(clippy::too_many_arguments)]
fn critic_input(
    lay: &Layout,
    centralised: bool,
    id_dim: usize,
    buf: &JointBuffer,
    b: usize,
    i: usize,
    next: bool,
    joint_act: &[f32],
    out: &mut Vec<f32>,
) -> usize {
    let start = out.len();
    let cd = lay.act_dim[i] - lay.n_choices[i];
    let own = lay.act_off[i];
    if centralised {
        out.extend_from_slice(if next {
            buf.next_state(b)
        } else {
            buf.state(b)
        });
        let at = out.len();
        out.extend_from_slice(joint_act);
        out[at + own + cd..at + own + lay.act_dim[i]].fill(0.0);
        push_id(i, id_dim, out);
        at - start + own
    } else {
        let o = if next { buf.next_obs(b) } else { buf.obs(b) };
        out.extend_from_slice(lay.obs(o, i));
        push_id(i, id_dim, out);
        let slot = out.len() - start;
        out.extend_from_slice(&joint_act[own..own + cd]);
        slot
    }
}

/// Every agent's action sampled from its current actor at `o'` (`next`) or `o`, for the rows
/// `wk.idx`: the joint action vectors into `wk.joint` (zero for agents that do not act there),
/// each choice's probability and log-probability into `wk.jp` / `wk.jlogp` and the continuous
/// part's `ln pi` into `wk.jlpc` (for every agent, acting or not).
fn sample_joint(
    units: &mut [Unit],
    policy: &SacPolicy,
    lay: &Layout,
    buf: &JointBuffer,
    next: bool,
    rng: &mut ChaCha8Rng,
    wk: &mut Work,
) {
    let (bs, ta, tm, n) = (
        wk.idx.len(),
        lay.total_act,
        lay.total_mask,
        lay.act_off.len(),
    );
    wk.joint.clear();
    wk.joint.resize(bs * ta, 0.0);
    wk.jp.clear();
    wk.jp.resize(bs * tm, 0.0);
    wk.jlogp.clear();
    wk.jlogp.resize(bs * tm, 0.0);
    wk.jlpc.clear();
    wk.jlpc.resize(bs * n, 0.0);
    let mut a = Vec::new();
    for (u, unit) in units.iter_mut().enumerate() {
        let actor = &policy.units[u];
        let (od, cd, nc, na) = (
            actor.out_dim(),
            actor.cont_dim(),
            actor.n_choices(),
            unit.agents.len(),
        );
        let (lo, hi) = (actor.log_std_min, actor.log_std_max);
        wk.x.clear();
        for &b in &wk.idx {
            let o = if next { buf.next_obs(b) } else { buf.obs(b) };
            for &i in &unit.agents {
                actor.input(lay.obs(o, i), i, &mut wk.x);
            }
        }
        let z = actor.actor.forward(&wk.x, bs * na, &mut wk.cache);
        a.resize(cd, 0.0);
        for (k, &b) in wk.idx.iter().enumerate() {
            let masks = if next { buf.next_mask(b) } else { buf.mask(b) };
            for (r, &i) in unit.agents.iter().enumerate() {
                let zr = &z[(k * na + r) * od..(k * na + r + 1) * od];
                wk.noise.clear();
                for _ in 0..cd {
                    wk.noise.push(StandardNormal.sample(&mut *rng));
                }
                wk.jlpc[k * n + i] =
                    squashed_sample(&zr[..cd], &zr[cd..2 * cd], &wk.noise, lo, hi, &mut a);
                let acts = if next {
                    buf.next_active(b, i)
                } else {
                    buf.active(b, i)
                };
                let o = k * ta + lay.act_off[i];
                if acts {
                    wk.joint[o..o + cd].copy_from_slice(&a);
                }
                if nc > 0 {
                    let m = lay.mask_off[i];
                    let mask = &masks[m..m + nc];
                    let (p, lp) = (
                        &mut wk.jp[k * tm + m..k * tm + m + nc],
                        &mut wk.jlogp[k * tm + m..k * tm + m + nc],
                    );
                    masked_softmax(&zr[2 * cd..], mask, p, lp);
                    let g = &mut wk.joint[o + cd..o + cd + nc];
                    for (h, &l) in g.iter_mut().zip(&zr[2 * cd..]) {
                        *h = l + gumbel(&mut *rng);
                    }
                    let c = argmax_masked(g, Some(mask));
                    g.fill(0.0);
                    if acts {
                        g[c] = 1.0;
                    }
                }
            }
        }
    }
}

/// The soft state value of one row from the target critics' outputs `q1`, `q2` (one per choice,
/// or one), the choices' probabilities `p` and log-probabilities `logp` (empty without a
/// discrete part) and the continuous part's `ln pi` `lpc`:
/// `sum_k p_k (min(q1_k, q2_k) - alpha_d ln p_k) - alpha_c lpc`.
pub fn soft_value(
    q1: &[f32],
    q2: &[f32],
    p: &[f32],
    logp: &[f32],
    lpc: f32,
    alpha_c: f32,
    alpha_d: f32,
) -> f32 {
    let v = if p.is_empty() {
        q1[0].min(q2[0])
    } else {
        (0..p.len())
            .filter(|&k| p[k] > 0.0)
            .map(|k| p[k] * (q1[k].min(q2[k]) - alpha_d * logp[k]))
            .sum()
    };
    v - alpha_c * lpc
}

/// One critic's loss `sum_r w_r (Q(x_r)[choice_r] - y_r)^2 / sum_r w_r` over `rows` inputs `x`,
/// forward and backward: adds its gradient into `grad` (zeroed first) and returns the loss and
/// the weighted mean of `Q(x_r)[choice_r]`.
#[allow(clippy::too_many_arguments)]
pub fn critic_loss(
    critic: &Mlp,
    x: &[f32],
    rows: usize,
    choice: &[usize],
    y: &[f32],
    w: &[f32],
    cache: &mut MlpCache,
    grad: &mut [f32],
) -> (f32, f32) {
    let nq = critic.output_dim();
    let wsum: f32 = w.iter().sum();
    let q = critic.forward(x, rows, cache);
    let mut dq = vec![0.0; rows * nq];
    let (mut loss, mut qm) = (0.0, 0.0);
    for r in 0..rows {
        let qr = q[r * nq + choice[r]];
        let d = qr - y[r];
        loss += w[r] * d * d / wsum;
        qm += w[r] * qr / wsum;
        dq[r * nq + choice[r]] = 2.0 * w[r] * d / wsum;
    }
    grad.fill(0.0);
    critic.backward(cache, &dq, Some(grad), None);
    (loss, qm)
}

impl Sac {
    /// One update of every unit from a minibatch (training calls it every `update_every`
    /// frames; public for benchmarks). The buffer must not be empty.
    pub fn update(&mut self) -> UpdateStats {
        let Self {
            config: cfg,
            policy,
            variant,
            units,
            layout: lay,
            buffer: buf,
            gamma,
            rng,
            work: wk,
            ..
        } = self;
        let cent = *variant == Variant::Masac;
        let n = lay.act_off.len();
        let (ta, tm) = (lay.total_act, lay.total_mask);
        wk.idx.clear();
        for _ in 0..cfg.batch_size {
            wk.idx.push(rng.gen_range(0..buf.len()));
        }
        let bs = wk.idx.len();
        let nu = units.len() as f32;
        let mut st = UpdateStats::default();

        // ---- 1. every agent's next action, from its current actor at o'
        sample_joint(units, policy, lay, buf, true, rng, wk);
        let next = std::mem::take(&mut wk.joint);
        let (np, nlogp, nlpc) = (
            std::mem::take(&mut wk.jp),
            std::mem::take(&mut wk.jlogp),
            std::mem::take(&mut wk.jlpc),
        );
        // The actor step's other agents: sampled at o from their current actors (before any
        // unit's actor moves in this update).
        sample_joint(units, policy, lay, buf, false, rng, wk);

        for (u, unit) in units.iter_mut().enumerate() {
            let actor = &mut policy.units[u];
            let (id_dim, cd, nc) = (actor.input.id_dim, actor.cont_dim(), actor.n_choices());
            let na = unit.agents.len();
            let rows = bs * na;
            let [ac, ad] = unit.log_alpha.map(f32::exp);
            wk.w.clear();
            for &b in &wk.idx {
                for &i in &unit.agents {
                    wk.w.push(if buf.active(b, i) { 1.0 } else { 0.0 });
                }
            }
            if wk.w.iter().sum::<f32>() == 0.0 {
                continue;
            }

            // ---- 2. critics: the soft target, the stored choice's squared error
            wk.x.clear();
            for (k, &b) in wk.idx.iter().enumerate() {
                for &i in &unit.agents {
                    let ja = &next[k * ta..(k + 1) * ta];
                    critic_input(lay, cent, id_dim, buf, b, i, true, ja, &mut wk.x);
                }
            }
            for c in 0..2 {
                unit.targets[c].forward(&wk.x, rows, &mut unit.cache_t[c]);
            }
            let nq = nc.max(1);
            wk.y.clear();
            for (k, &b) in wk.idx.iter().enumerate() {
                for (r, &i) in unit.agents.iter().enumerate() {
                    let row = k * na + r;
                    let q1 = &unit.cache_t[0].output()[row * nq..(row + 1) * nq];
                    let q2 = &unit.cache_t[1].output()[row * nq..(row + 1) * nq];
                    let m = k * tm + lay.mask_off[i];
                    let (p, lp) = if nc > 0 {
                        (&np[m..m + nc], &nlogp[m..m + nc])
                    } else {
                        (&[][..], &[][..])
                    };
                    let v = soft_value(q1, q2, p, lp, nlpc[k * n + i], ac, ad);
                    let not_done = if buf.terminal(b, i) { 0.0 } else { 1.0 };
                    wk.y.push(buf.reward(b, i) + *gamma * not_done * v);
                }
            }
            wk.x.clear();
            wk.choice.clear();
            for &b in &wk.idx {
                for &i in &unit.agents {
                    critic_input(lay, cent, id_dim, buf, b, i, false, buf.act(b), &mut wk.x);
                    let o = lay.act_off[i] + cd;
                    wk.choice.push(if nc > 0 {
                        argmax_masked(&buf.act(b)[o..o + nc], None)
                    } else {
                        0
                    });
                }
            }
            for c in 0..2 {
                let (l, q) = critic_loss(
                    &unit.critics[c],
                    &wk.x,
                    rows,
                    &wk.choice,
                    &wk.y,
                    &wk.w,
                    &mut unit.cache_q[c],
                    &mut unit.grad_q[c],
                );
                let norm = clip_grad_norm(&mut unit.grad_q[c], cfg.grad_clip);
                unit.critic_opts[c].step(&mut unit.critics[c].params, &unit.grad_q[c]);
                st.critic += l / 2.0 / nu;
                st.critic_norm += norm / 2.0 / nu;
                if c == 0 {
                    st.q += q / nu;
                }
            }

            // ---- 3. actor: the others' current samples, its own reparameterised
            wk.x.clear();
            wk.q_in.clear();
            wk.slots.clear();
            wk.noise.clear();
            wk.masks.clear();
            for (k, &b) in wk.idx.iter().enumerate() {
                for &i in &unit.agents {
                    actor.input(lay.obs(buf.obs(b), i), i, &mut wk.x);
                    let at = wk.q_in.len();
                    let ja = &wk.joint[k * ta..(k + 1) * ta];
                    let s = critic_input(lay, cent, id_dim, buf, b, i, false, ja, &mut wk.q_in);
                    wk.slots.push(s);
                    debug_assert_eq!(wk.q_in.len() - at, unit.critics[0].input_dim());
                    for _ in 0..cd {
                        wk.noise.push(StandardNormal.sample(&mut *rng));
                    }
                    if let Some(m) = lay.mask(buf.mask(b), i) {
                        wk.masks.extend_from_slice(m);
                    }
                }
            }
            let batch = ActorBatch {
                x: &wk.x,
                rows,
                q_in: &wk.q_in,
                slot: &wk.slots,
                noise: &wk.noise,
                masks: &wk.masks,
                w: &wk.w,
                alpha_c: ac,
                alpha_d: ad,
            };
            let a = actor_loss(
                actor,
                &unit.critics,
                &batch,
                &mut wk.actor,
                &mut unit.grad_a,
            );
            let anorm = clip_grad_norm(&mut unit.grad_a, cfg.grad_clip);
            unit.actor_opt.step(&mut actor.actor.params, &unit.grad_a);

            // ---- 4. temperatures: -log_alpha (ln pi + target), exact over the choices
            for (part, present, x) in [(0, cd > 0, a.log_prob), (1, nc > 0, a.neg_entropy)] {
                if present {
                    let (_, g) =
                        super::alpha_loss(unit.log_alpha[part], x, unit.target_entropy[part]);
                    let mut la = [unit.log_alpha[part]];
                    unit.alpha_opts[part].step(&mut la, &[g]);
                    unit.log_alpha[part] = la[0];
                }
            }

            // ---- 5. target critics
            for c in 0..2 {
                unit.targets[c].soft_update(&unit.critics[c], cfg.tau);
            }

            st.actor += a.loss / nu;
            st.actor_norm += anorm / nu;
            // A part the unit's actions lack reports 0.
            st.alpha_c += if cd > 0 { ac / nu } else { 0.0 };
            st.alpha_d += if nc > 0 { ad / nu } else { 0.0 };
            st.log_prob += a.log_prob / nu;
            st.entropy_d += -a.neg_entropy / nu;
        }
        wk.jp = np;
        wk.jlogp = nlogp;
        wk.jlpc = nlpc;
        st
    }
}
