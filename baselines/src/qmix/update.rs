//! One QMIX / VDN / IQL update of one team, top to bottom (EPyMARL's `QLearner.train`):
//! sample, per-agent utilities of the taken actions, double-Q next utilities from the target
//! network (masked choices excluded), rewards (optionally standardised), mixed TD targets, mean
//! squared TD error, backward through the mixer and the agent network, joint gradient-norm
//! clipping, Adam, and hard target updates.

use rand_chacha::ChaCha8Rng;

use super::config::{MixerKind, QmixConfig};
use super::policy::{greedy, TeamQ};
use super::replay::{EpisodeBuffer, RunningMeanStd};
use super::{Team, UpdateScratch};
use crate::nn::{clip_grad_norm, Mlp};
use crate::rnn::RnnEncoder;
use crate::rnn::SeqShape;

/// What one update measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateStats {
    /// Mean squared TD error (the `critic_loss` column).
    pub loss: f32,
    /// Mean `Q_tot` (IQL: mean `Q_i`) of the taken actions.
    pub q_taken: f32,
    /// Gradient norm before clipping.
    pub grad_norm: f32,
}

/// Update `team` (whose agent network is `qnet`) from one sampled batch; `index` is this
/// update's number (1-based) for the target schedule, `frames` the frames so far (prioritized
/// replay's `beta` schedule). `None` when the buffer cannot sample yet.
///
/// Under prioritized replay each row's squared TD error is weighted by its importance weight,
/// and each sampled unit gets the mean `|TD error|` of its rows as its new priority (IQL: a
/// row's error is the mean over its agents that acted).
pub(super) fn update(
    team: &mut Team,
    qnet: &mut TeamQ,
    config: &QmixConfig,
    gamma: f32,
    index: usize,
    frames: usize,
    rng: &mut ChaCha8Rng,
) -> Option<UpdateStats> {
    if !team.buffer.can_sample(config.batch_unit, config.batch_size) {
        return None;
    }
    let s = &mut team.scratch;
    let prioritized = team.buffer.is_prioritized();
    if prioritized {
        team.buffer
            .sample_prioritized(config.batch_size, frames, rng, &mut s.idx, &mut s.iw);
    } else {
        team.buffer
            .sample(config.batch_unit, config.batch_size, rng, &mut s.idx);
    }
    let m = team.agents.len();
    let na = qnet.grid.n_actions();
    let bs = s.idx.len();
    let rows = bs * m;
    let recurrent = qnet.rnn.is_some();
    gather(s, &team.buffer, &team.agents, qnet, team.mixer.state_dim());
    if let (true, Some(target_rnn)) = (recurrent, &team.target_rnn) {
        // ---- the recurrent agent: whole episodes unrolled (utilities and next utilities)
        rnn_utilities(
            s,
            &team.buffer,
            &team.agents,
            qnet,
            (target_rnn, &team.target_net),
            config.double_q,
        );
    } else {
        next_utilities(s, &team.target_net, qnet, config.double_q, rows);

        // ---- utilities of the taken actions (0 for agents that did not act)
        let qa = qnet.net.forward(&s.x, rows, &mut s.cache);
        s.chosen.clear();
        for r in 0..rows {
            let v = qa[r * na + s.act[r]];
            s.chosen.push(if s.active[r] { v } else { 0.0 });
        }
    }

    // ---- TD targets and the loss gradient with respect to each chosen utility
    s.dq.clear();
    s.dq.resize(rows, 0.0);
    if prioritized {
        s.td_sum.clear();
        s.td_sum.resize(bs, 0.0);
        s.td_n.clear();
        s.td_n.resize(bs, 0.0);
    }
    let nq = qnet.net.n_params();
    let rnn_at = nq + team.mixer.n_params();
    s.grad.clear();
    s.grad.resize(
        rnn_at + qnet.rnn.as_ref().map_or(0, RnnEncoder::n_params),
        0.0,
    );
    let (loss, q_taken) = if config.mixer == MixerKind::None {
        independent_td(s, &mut team.rms, config, gamma, prioritized, m)
    } else {
        mixed_td(team, config, gamma, prioritized, nq)
    };
    let s = &mut team.scratch;

    if prioritized {
        for (v, &k) in s.td_sum.iter_mut().zip(&s.td_n) {
            *v = if k > 0.0 { *v / k } else { f32::NAN };
        }
        team.buffer.update_priorities(&s.td_sum);
    }

    // ---- backward through the agent network (only the taken action's output has a gradient)
    if recurrent {
        rnn_backward(s, qnet, nq, rnn_at);
    } else {
        s.dout.clear();
        s.dout.resize(rows * na, 0.0);
        for r in 0..rows {
            s.dout[r * na + s.act[r]] = s.dq[r];
        }
        qnet.net
            .backward(&mut s.cache, &s.dout, Some(&mut s.grad[..nq]), None);
    }

    // ---- one gradient-norm clip over agent network and mixer together, then Adam
    let grad_norm = clip_grad_norm(&mut s.grad, config.grad_norm_clip);
    if loss.is_finite() && grad_norm.is_finite() {
        adam_steps(team, qnet, nq);
    }

    // ---- hard target updates
    if index.is_multiple_of(config.target_update_interval) {
        team.target_net = qnet.net.clone();
        team.target_mixer = team.mixer.clone();
        if let (Some(t), Some(online)) = (&mut team.target_rnn, &qnet.rnn) {
            t.copy_from(online);
        }
    }
    Some(UpdateStats {
        loss,
        q_taken,
        grad_norm,
    })
}

/// Gather the batch into `s`: the inputs `[o, id]` at `t` and `t + 1` of every sampled
/// transition's agents (MLP agents only), the states (when the mixer reads `sd > 0` values),
/// actions, rewards, flags and next-step masks (all allowed where the episode stored none).
fn gather(
    s: &mut UpdateScratch,
    buffer: &EpisodeBuffer,
    agents: &[usize],
    qnet: &TeamQ,
    sd: usize,
) {
    let m = agents.len();
    let od = qnet.input.obs_dim;
    let nd = qnet.grid.n_disc();
    s.x.clear();
    s.xn.clear();
    s.st.clear();
    s.stn.clear();
    s.act.clear();
    s.rew.clear();
    s.active.clear();
    s.boot.clear();
    s.mask.clear();
    for &(e, t) in &s.idx {
        let ep = &buffer.episodes[e];
        for (i, &agent) in agents.iter().enumerate() {
            // The recurrent agent reads whole episodes, laid out by `rnn_utilities`.
            if qnet.rnn.is_none() {
                let now = t * m + i;
                qnet.input(&ep.obs[now * od..(now + 1) * od], agent, &mut s.x);
                let n = (t + 1) * m + i;
                qnet.input(&ep.obs[n * od..(n + 1) * od], agent, &mut s.xn);
            }
            let k = t * m + i;
            s.act.push(ep.actions[k] as usize);
            s.rew.push(ep.rewards[k]);
            s.active.push(ep.active[k]);
            s.boot.push(ep.boot[k]);
            if ep.next_mask.is_empty() {
                s.mask.extend(std::iter::repeat_n(true, nd));
            } else {
                s.mask
                    .extend_from_slice(&ep.next_mask[k * nd..(k + 1) * nd]);
            }
        }
        if sd > 0 {
            s.st.extend_from_slice(&ep.state[t * sd..(t + 1) * sd]);
            s.stn
                .extend_from_slice(&ep.state[(t + 1) * sd..(t + 2) * sd]);
        }
    }
}

/// The next utilities into `s.next_u`: the target network's value of the online arg-max
/// (`double_q`) or of its own, over the allowed actions; 0 for agents that do not bootstrap.
fn next_utilities(
    s: &mut UpdateScratch,
    target_net: &Mlp,
    qnet: &TeamQ,
    double_q: bool,
    rows: usize,
) {
    let (na, nd) = (qnet.grid.n_actions(), qnet.grid.n_disc());
    let qn_target = target_net.forward(&s.xn, rows, &mut s.cache_t);
    let qn_online = if double_q {
        qnet.net.forward(&s.xn, rows, &mut s.cache_n)
    } else {
        qn_target
    };
    s.next_u.clear();
    for r in 0..rows {
        let mask = &s.mask[r * nd..(r + 1) * nd];
        let a = greedy(&qn_online[r * na..(r + 1) * na], &qnet.grid, mask);
        let v = qn_target[r * na + a];
        s.next_u.push(if s.boot[r] { v } else { 0.0 });
    }
}

/// IQL's TD errors: one per acting agent on its own (optionally standardised) reward, their
/// loss gradients into `s.dq` (rows of `m` agents per batch row); returns the mean squared TD
/// error and the mean chosen utility.
fn independent_td(
    s: &mut UpdateScratch,
    rms: &mut RunningMeanStd,
    config: &QmixConfig,
    gamma: f32,
    prioritized: bool,
    m: usize,
) -> (f32, f32) {
    let rows = s.rew.len();
    s.target.clear();
    s.target
        .extend((0..rows).filter(|&r| s.active[r]).map(|r| s.rew[r]));
    if config.standardise_rewards {
        rms.update(&s.target);
    }
    let n = s.target.len().max(1) as f32;
    let (mut loss, mut qsum) = (0.0f64, 0.0f64);
    for r in (0..rows).filter(|&r| s.active[r]) {
        let rew = if config.standardise_rewards {
            rms.standardise(s.rew[r])
        } else {
            s.rew[r]
        };
        let td = s.chosen[r] - (rew + gamma * s.next_u[r]);
        qsum += s.chosen[r] as f64;
        if prioritized {
            let b = r / m;
            s.td_sum[b] += td.abs();
            s.td_n[b] += 1.0;
            loss += (s.iw[b] * td * td) as f64;
            s.dq[r] = 2.0 * s.iw[b] * td / n;
        } else {
            loss += (td * td) as f64;
            s.dq[r] = 2.0 * td / n;
        }
    }
    ((loss / n as f64) as f32, (qsum / n as f64) as f32)
}

/// QMIX / VDN's TD errors: the team reward is the sum of its agents' rewards (EPyMARL's common
/// reward, "sum" scalarisation); `Q_tot` of the taken actions against
/// `R + gamma * Q_tot'(next utilities, s')`, backward through the mixer (its gradient into
/// `grad[nq..]`, the chosen utilities' into `dq`, zero for agents that did not act); returns the
/// mean squared TD error and the mean `Q_tot`.
fn mixed_td(
    team: &mut Team,
    config: &QmixConfig,
    gamma: f32,
    prioritized: bool,
    nq: usize,
) -> (f32, f32) {
    let s = &mut team.scratch;
    let m = team.agents.len();
    let bs = s.idx.len();
    let rows = bs * m;
    s.target.clear();
    s.target
        .extend((0..bs).map(|b| s.rew[b * m..(b + 1) * m].iter().sum::<f32>()));
    if config.standardise_rewards {
        team.rms.update(&s.target);
        for v in s.target.iter_mut() {
            *v = team.rms.standardise(*v);
        }
    }
    team.mixer
        .forward(&s.chosen, &s.st, bs, &mut s.mcache, &mut s.qtot);
    team.target_mixer
        .forward(&s.next_u, &s.stn, bs, &mut s.mcache_t, &mut s.qtot_next);
    s.dtot.clear();
    let (mut loss, mut qsum) = (0.0f64, 0.0f64);
    for b in 0..bs {
        let boot = s.boot[b * m..(b + 1) * m].iter().any(|&x| x);
        let y = s.target[b] + if boot { gamma * s.qtot_next[b] } else { 0.0 };
        let td = s.qtot[b] - y;
        qsum += s.qtot[b] as f64;
        if prioritized {
            s.td_sum[b] = td.abs();
            s.td_n[b] = 1.0;
            loss += (s.iw[b] * td * td) as f64;
            s.dtot.push(2.0 * s.iw[b] * td / bs as f32);
        } else {
            loss += (td * td) as f64;
            s.dtot.push(2.0 * td / bs as f32);
        }
    }
    let nm = team.mixer.n_params();
    team.mixer
        .backward(&mut s.mcache, &s.dtot, &mut s.grad[nq..nq + nm], &mut s.dq);
    for r in 0..rows {
        if !s.active[r] {
            s.dq[r] = 0.0;
        }
    }
    ((loss / bs as f64) as f32, (qsum / bs as f64) as f32)
}

/// The sampled episodes as sequences: each a run of `idx` entries from `t = 0`, as
/// `(episode, first entry, steps)`.
fn sequences(idx: &[(usize, usize)], out: &mut Vec<(usize, usize, usize)>) {
    out.clear();
    for (k, &(e, t)) in idx.iter().enumerate() {
        if t == 0 {
            out.push((e, k, 0));
        }
        let last = out
            .last_mut()
            .expect("recurrent updates sample whole episodes");
        debug_assert_eq!((last.0, last.1 + last.2), (e, k));
        last.2 += 1;
    }
}

/// The recurrent agent's utilities (`agent = "rnn"`): every sampled episode unrolled from a
/// zero state over all its `T + 1` observations, by the online network (the chosen utilities
/// and, with `double_q`, the next arg-max) and the target network (the next values), into
/// `s.chosen` and `s.next_u` in the order of the rows of [`gather`].
fn rnn_utilities(
    s: &mut UpdateScratch,
    buffer: &EpisodeBuffer,
    agents: &[usize],
    qnet: &TeamQ,
    target: (&RnnEncoder, &Mlp),
    double_q: bool,
) {
    let rnn = qnet.rnn.as_ref().expect("a recurrent agent");
    let m = agents.len();
    let (na, nd) = (qnet.grid.n_actions(), qnet.grid.n_disc());
    let id = qnet.input_dim();
    let od = qnet.input.obs_dim;
    sequences(&s.idx, &mut s.seqs);
    let steps = s.seqs.iter().map(|q| q.2).max().unwrap_or(0) + 1;
    let batch = s.seqs.len() * m;
    let shape = SeqShape::new(steps, batch);
    s.seq_rows = shape.rows();
    // Time-major inputs, zero past each episode's last observation.
    s.x.clear();
    s.x.resize(shape.rows() * id, 0.0);
    for (k, &(e, _, len)) in s.seqs.iter().enumerate() {
        let ep = &buffer.episodes[e];
        for t in 0..=len {
            for (i, &agent) in agents.iter().enumerate() {
                let o = &ep.obs[(t * m + i) * od..(t * m + i + 1) * od];
                let at = (t * batch + k * m + i) * id;
                s.row.clear();
                qnet.input(o, agent, &mut s.row);
                s.x[at..at + id].copy_from_slice(&s.row);
            }
        }
    }
    let q_on = s.seq_on.forward(rnn, &qnet.net, &s.x, shape, None);
    let q_tg = s.seq_tg.forward(target.0, target.1, &s.x, shape, None);
    s.chosen.clear();
    s.next_u.clear();
    s.seq_row.clear();
    let mut r = 0;
    for (k, &(_, _, len)) in s.seqs.iter().enumerate() {
        for t in 0..len {
            for i in 0..m {
                let now = t * batch + k * m + i;
                let next = now + batch;
                s.seq_row.push(now);
                let v = q_on[now * na + s.act[r]];
                s.chosen.push(if s.active[r] { v } else { 0.0 });
                let mask = &s.mask[r * nd..(r + 1) * nd];
                let pick = if double_q { q_on } else { q_tg };
                let a = greedy(&pick[next * na..(next + 1) * na], &qnet.grid, mask);
                let u = q_tg[next * na + a];
                s.next_u.push(if s.boot[r] { u } else { 0.0 });
                r += 1;
            }
        }
    }
}

/// Backward through the recurrent agent: the chosen utilities' gradients `s.dq` at their
/// sequence rows, through the head, the GRU over every step and the fc layer, into
/// `s.grad[..nq]` (the head) and `s.grad[rnn_at..]` (fc, then GRU).
fn rnn_backward(s: &mut UpdateScratch, qnet: &TeamQ, nq: usize, rnn_at: usize) {
    let rnn = qnet.rnn.as_ref().expect("a recurrent agent");
    let na = qnet.grid.n_actions();
    let rows = s.seq_rows;
    s.dout.clear();
    s.dout.resize(rows * na, 0.0);
    for (r, &row) in s.seq_row.iter().enumerate() {
        s.dout[row * na + s.act[r]] = s.dq[r];
    }
    let (head, rest) = s.grad.split_at_mut(nq);
    let grad_rnn = &mut rest[rnn_at - nq..];
    s.seq_on
        .backward(rnn, &qnet.net, &s.dout, head, grad_rnn, &mut s.seq_back);
}

/// Adam on every part from `team.scratch.grad`: the agent network's head (`..nq`), the mixer's
/// networks after it, then the recurrent agent's fc and GRU.
fn adam_steps(team: &mut Team, qnet: &mut TeamQ, nq: usize) {
    let g = &team.scratch.grad;
    team.opt_q.step(&mut qnet.net.params, &g[..nq]);
    let mut at = nq;
    for (net, opt) in team.mixer.mlps_mut().into_iter().zip(&mut team.opt_mix) {
        let np = net.n_params();
        opt.step(&mut net.params, &g[at..at + np]);
        at += np;
    }
    if let Some(rnn) = &mut qnet.rnn {
        let nf = rnn.fc.n_params();
        team.opt_rnn[0].step(&mut rnn.fc.params, &g[at..at + nf]);
        team.opt_rnn[1].step(&mut rnn.gru.params, &g[at + nf..]);
    }
}
