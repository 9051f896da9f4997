//! The actor's step of one unit ([`actor_loss`]): its own action reparameterised through the
//! squashed Gaussian, the exact expectation over its choices, the other agents' actions held
//! fixed.

use super::policy::{expectation_backward, masked_softmax, squashed_backward, squashed_sample};
use super::SacActor;
use crate::nn::{Mlp, MlpCache};

/// What [`actor_loss`] reads: `rows` actor inputs `x` and, per row, the critic input `q_in`
/// (agent `i`'s continuous slot at `slot[r]` is overwritten by the sample), the standard
/// normal noise of the continuous part, the discrete mask and the row's weight.
pub struct ActorBatch<'a> {
    /// Actor inputs, `rows x actor.input_dim()`.
    pub x: &'a [f32],
    /// Rows.
    pub rows: usize,
    /// Critic inputs, `rows x critic.input_dim()`.
    pub q_in: &'a [f32],
    /// Per row, where agent `i`'s continuous part starts in its critic input.
    pub slot: &'a [usize],
    /// Noise, `rows x cont_dim`.
    pub noise: &'a [f32],
    /// Masks, `rows x n_choices` (an all-false row allows everything).
    pub masks: &'a [bool],
    /// Row weights (1 for agents that acted, 0 else); their sum must be positive.
    pub w: &'a [f32],
    /// Continuous temperature.
    pub alpha_c: f32,
    /// Discrete temperature.
    pub alpha_d: f32,
}

/// Reusable buffers of [`actor_loss`].
#[derive(Default)]
pub struct ActorScratch {
    cache_a: MlpCache,
    cache_q: [MlpCache; 2],
    z: Vec<f32>,
    a: Vec<f32>,
    lpc: Vec<f32>,
    p: Vec<f32>,
    logp: Vec<f32>,
    q_in: Vec<f32>,
    q: [Vec<f32>; 2],
    dq: [Vec<f32>; 2],
    dx: [Vec<f32>; 2],
    dz: Vec<f32>,
    g: Vec<f32>,
}

/// What [`actor_loss`] measured (weighted means over the rows).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ActorStats {
    /// The loss.
    pub loss: f32,
    /// Mean `ln pi` of the continuous samples (0 without a continuous part).
    pub log_prob: f32,
    /// Mean `sum_k p_k ln p_k`, minus the discrete part's entropy (0 without one).
    pub neg_entropy: f32,
}

/// The actor loss `sum_r w_r L_r / sum_r w_r` with
/// `L_r = alpha_c ln pi_c(a_r) + sum_k p_k (alpha_d ln p_k - min(Q_1, Q_2)(q_in_r with a_r, k))`
/// (without a discrete part `alpha_c ln pi_c(a_r) - min(Q_1, Q_2)(q_in_r with a_r)`), `a_r` the
/// reparameterised squashed-Gaussian sample of the row's noise: forward and backward through
/// both critics (their weights fixed) into the actor; adds the gradient into `grad` (zeroed
/// first).
pub fn actor_loss(
    actor: &SacActor,
    critics: &[Mlp; 2],
    b: &ActorBatch,
    ws: &mut ActorScratch,
    grad: &mut [f32],
) -> ActorStats {
    let (rows, cd, nc, od) = (b.rows, actor.cont_dim(), actor.n_choices(), actor.out_dim());
    let (lo, hi) = (actor.log_std_min, actor.log_std_max);
    let q_dim = critics[0].input_dim();
    let nq = critics[0].output_dim();
    let wsum: f32 = b.w.iter().sum();
    let z = actor.actor.forward(b.x, rows, &mut ws.cache_a);
    ws.z.clear();
    ws.z.extend_from_slice(z);
    ws.a.clear();
    ws.a.resize(rows * cd, 0.0);
    ws.lpc.clear();
    ws.lpc.resize(rows, 0.0);
    ws.p.clear();
    ws.p.resize(rows * nc, 0.0);
    ws.logp.clear();
    ws.logp.resize(rows * nc, 0.0);
    ws.q_in.clear();
    ws.q_in.extend_from_slice(b.q_in);
    for r in 0..rows {
        let zr = &ws.z[r * od..(r + 1) * od];
        let a = &mut ws.a[r * cd..(r + 1) * cd];
        ws.lpc[r] = squashed_sample(
            &zr[..cd],
            &zr[cd..2 * cd],
            &b.noise[r * cd..(r + 1) * cd],
            lo,
            hi,
            a,
        );
        let s = r * q_dim + b.slot[r];
        ws.q_in[s..s + cd].copy_from_slice(a);
        if nc > 0 {
            masked_softmax(
                &zr[2 * cd..],
                &b.masks[r * nc..(r + 1) * nc],
                &mut ws.p[r * nc..(r + 1) * nc],
                &mut ws.logp[r * nc..(r + 1) * nc],
            );
        }
    }
    for (c, critic) in critics.iter().enumerate() {
        let q = critic.forward(&ws.q_in, rows, &mut ws.cache_q[c]);
        ws.q[c].clear();
        ws.q[c].extend_from_slice(q);
        ws.dq[c].clear();
        ws.dq[c].resize(rows * nq, 0.0);
    }
    let mut st = ActorStats::default();
    ws.dz.clear();
    ws.dz.resize(rows * od, 0.0);
    ws.g.resize(nq, 0.0);
    for r in 0..rows {
        let wr = b.w[r] / wsum;
        let (q1, q2) = (
            &ws.q[0][r * nq..(r + 1) * nq],
            &ws.q[1][r * nq..(r + 1) * nq],
        );
        let mut l = b.alpha_c * ws.lpc[r];
        if nc > 0 {
            let (p, lp) = (&ws.p[r * nc..(r + 1) * nc], &ws.logp[r * nc..(r + 1) * nc]);
            let mut ne = 0.0;
            for k in 0..nc {
                let m = q1[k].min(q2[k]);
                ws.g[k] = b.alpha_d * lp[k] - m;
                if p[k] > 0.0 {
                    l += p[k] * ws.g[k];
                    ne += p[k] * lp[k];
                }
                let c = usize::from(q2[k] < q1[k]);
                ws.dq[c][r * nq + k] = -wr * p[k];
            }
            st.neg_entropy += wr * ne;
            expectation_backward(p, &ws.g[..nc], &mut ws.dz[r * od + 2 * cd..(r + 1) * od]);
            for d in &mut ws.dz[r * od + 2 * cd..(r + 1) * od] {
                *d *= wr;
            }
        } else {
            l -= q1[0].min(q2[0]);
            let c = usize::from(q2[0] < q1[0]);
            ws.dq[c][r * nq] = -wr;
        }
        st.loss += wr * l;
        st.log_prob += wr * ws.lpc[r];
    }
    if cd > 0 {
        for (c, critic) in critics.iter().enumerate() {
            ws.dx[c].clear();
            ws.dx[c].resize(rows * q_dim, 0.0);
            critic.backward(&mut ws.cache_q[c], &ws.dq[c], None, Some(&mut ws.dx[c]));
        }
        let mut da = vec![0.0; cd];
        for r in 0..rows {
            let wr = b.w[r] / wsum;
            let s = r * q_dim + b.slot[r];
            for (j, d) in da.iter_mut().enumerate() {
                *d = ws.dx[0][s + j] + ws.dx[1][s + j];
            }
            let zr = &ws.z[r * od..(r + 1) * od];
            let (dm, rest) = ws.dz[r * od..(r + 1) * od].split_at_mut(cd);
            squashed_backward(
                &zr[cd..2 * cd],
                &b.noise[r * cd..(r + 1) * cd],
                lo,
                hi,
                &ws.a[r * cd..(r + 1) * cd],
                &da,
                wr * b.alpha_c,
                dm,
                &mut rest[..cd],
            );
        }
    }
    grad.fill(0.0);
    actor
        .actor
        .backward(&mut ws.cache_a, &ws.dz, Some(grad), None);
    st
}
