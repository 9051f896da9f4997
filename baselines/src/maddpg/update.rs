//! One MADDPG / IDDPG update, top to bottom, from one minibatch of joint transitions shared by
//! every unit (as Lowe et al. sample one index set for all agents):
//! 1. the target joint action at `s'`: every agent's target actor, greedy (`tanh`, one-hot
//!    arg-max), zero for agents that no longer act;
//! 2. each unit's critic: `y_i = r_i + gamma (1 - term_i) Q'_i(s', a'_1..a'_N)` and the mean
//!    squared TD error over the rows of agents that acted;
//! 3. each unit's actor: `-Q_i(s, a_1..pi_i(o_i)..a_N)` (the others' actions from the replay),
//!    through the straight-through Gumbel-softmax for discrete parts, plus `reg` times the mean
//!    squared pre-activation; gradients clipped by norm, Adam;
//! 4. Polyak updates of every target network.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{Layout, Maddpg, MaddpgConfig, MaddpgPolicy, Unit, UnitActor, Work};
use crate::maddpg::buffer::JointBuffer;
use crate::maddpg::policy::{gumbel, gumbel_softmax_backward, gumbel_softmax_forward};
use crate::nn::clip_grad_norm;
use crate::per::Prioritized;
use crate::team::push_id;

/// What one update measured (means over units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Critic loss: mean squared TD error over the rows of agents that acted (importance-weighted
    /// under prioritized replay).
    pub critic: f32,
    /// Actor loss: `-Q_i(s, a_1..pi_i(o_i)..a_N)`, averaged over the rows of agents that acted.
    pub actor: f32,
    /// The regulariser's term: `reg` times the mean squared pre-activation of the actor's output.
    pub reg: f32,
    /// Mean `Q_i(s, a)` of the replayed actions, before the critic's step.
    pub q: f32,
    /// Critics' gradient norm before clipping.
    pub critic_norm: f32,
    /// Actors' gradient norm before clipping.
    pub actor_norm: f32,
}

/// Append the critic input of agent `i` at buffer row `b` to `out`: `[s, joint action, id]`
/// (centralised) or `[o_i, id, a_i]`; `next` reads `s'` / `o'_i`. Returns the offset of agent
/// `i`'s action inside the row.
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
    let id = |out: &mut Vec<f32>| push_id(i, id_dim, out);
    let own = &joint_act[lay.act_off[i]..lay.act_off[i] + lay.act_dim[i]];
    if centralised {
        out.extend_from_slice(if next {
            buf.next_state(b)
        } else {
            buf.state(b)
        });
        let slot = out.len() - start + lay.act_off[i];
        out.extend_from_slice(joint_act);
        id(out);
        slot
    } else {
        let o = if next { buf.next_obs(b) } else { buf.obs(b) };
        out.extend_from_slice(lay.obs(o, i));
        id(out);
        let slot = out.len() - start;
        out.extend_from_slice(own);
        slot
    }
}

/// What the per-unit steps read besides the unit: the joint-row layout, the replay, whether
/// the critics are centralised and whether replay is prioritized.
struct Shared<'a> {
    lay: &'a Layout,
    buf: &'a JointBuffer,
    cent: bool,
    prioritized: bool,
}

/// The minibatch's buffer rows into `wk.idx`: uniform draws, or prioritized ones with their
/// importance weights in `wk.iw` (and the TD-error sums zeroed).
fn sample(
    per: &mut Option<Prioritized>,
    buf: &JointBuffer,
    bs: usize,
    env_steps: usize,
    rng: &mut ChaCha8Rng,
    wk: &mut Work,
) {
    match per {
        None => {
            wk.idx.clear();
            for _ in 0..bs {
                wk.idx.push(rng.gen_range(0..buf.len()));
            }
        }
        Some(p) => {
            p.sample(bs, buf.len(), env_steps, rng, &mut wk.idx, &mut wk.iw);
            wk.td_sum.clear();
            wk.td_sum.resize(bs, 0.0);
            wk.td_n.clear();
            wk.td_n.resize(bs, 0.0);
        }
    }
}

/// Step 1: the target joint action at `s'` into `wk.next_act` (`bs` rows of `total_act`):
/// every acting agent's target actor, greedy; zero for agents that no longer act.
fn target_actions(units: &mut [Unit], policy: &MaddpgPolicy, sh: &Shared, wk: &mut Work) {
    let (lay, buf) = (sh.lay, sh.buf);
    let (bs, ta) = (wk.idx.len(), lay.total_act);
    wk.next_act.clear();
    wk.next_act.resize(bs * ta, 0.0);
    for (u, unit) in units.iter_mut().enumerate() {
        let actor = &policy.units[u];
        let (ad, na) = (actor.act_dim(), unit.agents.len());
        wk.x.clear();
        for &b in &wk.idx {
            for &i in &unit.agents {
                actor.input(lay.obs(buf.next_obs(b), i), i, &mut wk.x);
            }
        }
        let z = unit.actor_target.forward(&wk.x, bs * na, &mut unit.cache_a);
        for (k, &b) in wk.idx.iter().enumerate() {
            for (r, &i) in unit.agents.iter().enumerate() {
                if buf.next_active(b, i) {
                    let row = k * na + r;
                    let o = k * ta + lay.act_off[i];
                    let mask = lay.mask(buf.next_mask(b), i);
                    actor.greedy(
                        &z[row * ad..(row + 1) * ad],
                        mask,
                        &mut wk.next_act[o..o + ad],
                    );
                }
            }
        }
    }
}

/// Step 2, one unit's critic: `y = r + gamma (1 - term) Q'(s', a')` and one Adam step on the
/// squared TD error weighted by `wk.w` (the agents that acted, summing to `wsum`; times the
/// importance weights under prioritized replay, whose TD-error sums it adds to). Returns the
/// weighted loss sum, the weighted sum of `Q(s, a)` and the gradient norm before clipping.
fn critic_step(
    unit: &mut Unit,
    id_dim: usize,
    wsum: f32,
    gamma: f32,
    cfg: &MaddpgConfig,
    sh: &Shared,
    wk: &mut Work,
) -> (f32, f32, f32) {
    let (lay, buf, cent, prioritized) = (sh.lay, sh.buf, sh.cent, sh.prioritized);
    let ta = lay.total_act;
    let na = unit.agents.len();
    let rows = wk.idx.len() * na;
    wk.x.clear();
    for (k, &b) in wk.idx.iter().enumerate() {
        for &i in &unit.agents {
            let ja = &wk.next_act[k * ta..(k + 1) * ta];
            critic_input(lay, cent, id_dim, buf, b, i, true, ja, &mut wk.x);
        }
    }
    let qn = unit.critic_target.forward(&wk.x, rows, &mut unit.cache_t);
    wk.y.clear();
    for (k, &b) in wk.idx.iter().enumerate() {
        for (r, &i) in unit.agents.iter().enumerate() {
            let not_done = if buf.terminal(b, i) { 0.0 } else { 1.0 };
            wk.y.push(buf.reward(b, i) + gamma * not_done * qn[k * na + r]);
        }
    }
    wk.x.clear();
    for &b in &wk.idx {
        for &i in &unit.agents {
            critic_input(lay, cent, id_dim, buf, b, i, false, buf.act(b), &mut wk.x);
        }
    }
    let q = unit.critic.forward(&wk.x, rows, &mut unit.cache_q);
    let (mut closs, mut qmean) = (0.0f32, 0.0f32);
    wk.dq.clear();
    for (j, ((&qr, &yr), &wr)) in q.iter().zip(&wk.y).zip(&wk.w).enumerate() {
        let d = qr - yr;
        // Prioritized replay: the row's importance weight scales its squared error,
        // and its agents' |TD error|s (of those that acted) make its new priority.
        qmean += wr * qr;
        let wr = if prioritized {
            let k = j / na;
            wk.td_sum[k] += wr * d.abs();
            wk.td_n[k] += wr;
            wr * wk.iw[k]
        } else {
            wr
        };
        closs += wr * d * d;
        wk.dq.push(2.0 * wr * d / wsum);
    }
    unit.grad_q.fill(0.0);
    unit.critic
        .backward(&mut unit.cache_q, &wk.dq, Some(&mut unit.grad_q), None);
    let cnorm = clip_grad_norm(&mut unit.grad_q, cfg.grad_clip);
    unit.critic_opt.step(&mut unit.critic.params, &unit.grad_q);
    (closs, qmean, cnorm)
}

/// Step 3, one unit's actor: `-Q(s, a_1..pi_i(o_i)..a_N) + reg * mean(z^2)` over the agents
/// that acted (weights `wk.w`, summing to `wsum`), through `tanh` and the straight-through
/// Gumbel-softmax (one Gumbel draw per choice, row by row), and one Adam step. Returns the
/// actor loss, the regulariser's term and the gradient norm before clipping.
#[allow(clippy::too_many_arguments)]
fn actor_step(
    unit: &mut Unit,
    actor: &mut UnitActor,
    id_dim: usize,
    wsum: f32,
    cfg: &MaddpgConfig,
    sh: &Shared,
    rng: &mut ChaCha8Rng,
    wk: &mut Work,
) -> (f32, f32, f32) {
    let (lay, buf, cent) = (sh.lay, sh.buf, sh.cent);
    let na = unit.agents.len();
    let rows = wk.idx.len() * na;
    let (ad, cd, nc) = (actor.act_dim(), actor.cont_dim(), actor.n_choices());
    wk.x.clear();
    for &b in &wk.idx {
        for &i in &unit.agents {
            actor.input(lay.obs(buf.obs(b), i), i, &mut wk.x);
        }
    }
    let z = actor.actor.forward(&wk.x, rows, &mut unit.cache_a);
    wk.z.clear();
    wk.z.extend_from_slice(z);
    wk.a.clear();
    wk.a.resize(rows * ad, 0.0);
    wk.soft.clear();
    wk.soft.resize(rows * nc, 0.0);
    wk.noise.resize(nc, 0.0);
    for (k, &b) in wk.idx.iter().enumerate() {
        for (r, &i) in unit.agents.iter().enumerate() {
            let row = k * na + r;
            let (zr, ar) = (
                &wk.z[row * ad..(row + 1) * ad],
                &mut wk.a[row * ad..(row + 1) * ad],
            );
            for j in 0..cd {
                ar[j] = zr[j].tanh();
            }
            if nc > 0 {
                for g in wk.noise.iter_mut() {
                    *g = gumbel(&mut *rng);
                }
                gumbel_softmax_forward(
                    &zr[cd..],
                    &wk.noise,
                    cfg.gumbel_temperature,
                    lay.mask(buf.mask(b), i),
                    &mut wk.soft[row * nc..(row + 1) * nc],
                    &mut ar[cd..],
                );
            }
        }
    }
    wk.x.clear();
    wk.slots.clear();
    for (k, &b) in wk.idx.iter().enumerate() {
        for (r, &i) in unit.agents.iter().enumerate() {
            let at = wk.x.len();
            let slot = critic_input(lay, cent, id_dim, buf, b, i, false, buf.act(b), &mut wk.x);
            wk.slots.push(slot);
            let row = k * na + r;
            wk.x[at + slot..at + slot + ad].copy_from_slice(&wk.a[row * ad..(row + 1) * ad]);
        }
    }
    let q_in = unit.critic.input_dim();
    let q = unit.critic.forward(&wk.x, rows, &mut unit.cache_q);
    let aloss = -(0..rows).map(|r| wk.w[r] * q[r]).sum::<f32>() / wsum;
    wk.dq.clear();
    wk.dq.extend(wk.w.iter().map(|w| -w / wsum));
    wk.dx.resize(rows * q_in, 0.0);
    unit.critic
        .backward(&mut unit.cache_q, &wk.dq, None, Some(&mut wk.dx));
    let reg = actor_output_grad(rows, ad, cd, nc, wsum, cfg, wk);
    unit.grad_a.fill(0.0);
    actor
        .actor
        .backward(&mut unit.cache_a, &wk.dz, Some(&mut unit.grad_a), None);
    let anorm = clip_grad_norm(&mut unit.grad_a, cfg.grad_clip);
    unit.actor_opt.step(&mut actor.actor.params, &unit.grad_a);
    (aloss, reg, anorm)
}

/// The actor loss's gradient with respect to the actor's raw outputs into `wk.dz`: the critic's
/// action gradient (at `wk.slots` in each row of `wk.dx`) through `tanh` and the Gumbel-softmax,
/// plus the regulariser's; returns the regulariser's term.
fn actor_output_grad(
    rows: usize,
    ad: usize,
    cd: usize,
    nc: usize,
    wsum: f32,
    cfg: &MaddpgConfig,
    wk: &mut Work,
) -> f32 {
    let q_in = wk.dx.len() / rows;
    wk.dz.clear();
    wk.dz.resize(rows * ad, 0.0);
    let mut reg = 0.0f32;
    let reg_scale = cfg.reg / (wsum * ad as f32);
    for row in 0..rows {
        let slot = wk.slots[row];
        let da = &wk.dx[row * q_in + slot..row * q_in + slot + ad];
        let (zr, ar) = (
            &wk.z[row * ad..(row + 1) * ad],
            &wk.a[row * ad..(row + 1) * ad],
        );
        let dzr = &mut wk.dz[row * ad..(row + 1) * ad];
        for j in 0..cd {
            dzr[j] = da[j] * (1.0 - ar[j] * ar[j]);
        }
        if nc > 0 {
            gumbel_softmax_backward(
                &wk.soft[row * nc..(row + 1) * nc],
                cfg.gumbel_temperature,
                &da[cd..],
                &mut dzr[cd..],
            );
        }
        let w = wk.w[row];
        for j in 0..ad {
            reg += reg_scale * w * zr[j] * zr[j];
            dzr[j] += 2.0 * reg_scale * w * zr[j];
        }
    }
    reg
}

impl Maddpg {
    /// One update of every unit from a minibatch (training calls it every `update_every`
    /// frames; public for benchmarks). The buffer must not be empty.
    pub fn update(&mut self) -> UpdateStats {
        let Self {
            config: cfg,
            policy,
            centralised,
            units,
            layout: lay,
            buffer: buf,
            per,
            gamma,
            rng,
            work: wk,
            count,
            ..
        } = self;
        let bs = cfg.batch_size;
        sample(per, buf, bs, count.env_steps, rng, wk);
        let sh = Shared {
            lay,
            buf,
            cent: *centralised,
            prioritized: per.is_some(),
        };

        // ---- 1. target joint action at s'
        target_actions(units, policy, &sh, wk);

        let nu = units.len() as f32;
        let mut st = UpdateStats::default();
        for (u, unit) in units.iter_mut().enumerate() {
            let id_dim = policy.units[u].input.id_dim;
            wk.w.clear();
            for &b in &wk.idx {
                for &i in &unit.agents {
                    wk.w.push(if buf.active(b, i) { 1.0 } else { 0.0 });
                }
            }
            let wsum: f32 = wk.w.iter().sum();
            if wsum == 0.0 {
                continue;
            }

            // ---- 2. critic: y = r + gamma (1 - term) Q'(s', a'), weighted MSE
            let (closs, qmean, cnorm) = critic_step(unit, id_dim, wsum, *gamma, cfg, &sh, wk);

            // ---- 3. actor: -Q(s, a_1..pi_i(o_i)..a_N) + reg * mean(z^2)
            let actor = &mut policy.units[u];
            let (aloss, reg, anorm) = actor_step(unit, actor, id_dim, wsum, cfg, &sh, rng, wk);

            // ---- 4. targets
            unit.actor_target.soft_update(&actor.actor, cfg.tau);
            unit.critic_target.soft_update(&unit.critic, cfg.tau);

            st.critic += closs / wsum / nu;
            st.q += qmean / wsum / nu;
            st.actor += aloss / nu;
            st.reg += reg / nu;
            st.critic_norm += cnorm / nu;
            st.actor_norm += anorm / nu;
        }
        if let Some(p) = per {
            // A row's priority: the mean |TD error| over every unit's agents that acted in
            // it (a row where none acted keeps its priority).
            for (s, n) in wk.td_sum.iter_mut().zip(&wk.td_n) {
                *s = if *n > 0.0 { *s / n } else { f32::NAN };
            }
            p.update(&wk.idx, &wk.td_sum);
        }
        st
    }
}
