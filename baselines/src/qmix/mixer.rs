//! The mixers: QMIX's monotonic mixing network (Rashid et al. 2018) and VDN's sum, with
//! hand-written forward and backward passes.
//!
//! QMIX, per batch row with agent utilities `q` (`m` values) and global state `s`
//! (EPyMARL's `QMixer` with `hypernet_layers = 2`):
//! ```text
//! w1 = |hyper_w1(s)|            (m x E; hyper_w1 = Linear(s, H) -> ReLU -> Linear(H, m E))
//! b1 = hyper_b1(s)              (E;     Linear(s, E))
//! h  = ELU(q . w1 + b1)         (E)
//! wf = |hyper_w_final(s)|       (E;     Linear(s, H) -> ReLU -> Linear(H, E))
//! Q_tot = h . wf + V(s)         (V = Linear(s, E) -> ReLU -> Linear(E, 1))
//! ```
//! The absolute values make every weight on the path from `q_i` to `Q_tot` non-negative and ELU
//! is increasing, so `dQ_tot / dq_i >= 0`: the arg-max of `Q_tot` is the agents' own arg-maxes.

use serde::{Deserialize, Serialize};

use super::config::MixerKind;
use crate::nn::{Activation, Mlp, MlpCache};

/// The four hypernetworks of a QMIX mixer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HyperNets {
    /// `s -> H -> m E`: the first layer's weights (their absolute values).
    pub hyper_w1: Mlp,
    /// `s -> E`: the first layer's bias.
    pub hyper_b1: Mlp,
    /// `s -> H -> E`: the final layer's weights (their absolute values).
    pub hyper_wf: Mlp,
    /// `s -> E -> 1`: the state-value offset `V(s)`.
    pub v: Mlp,
}

/// A team's mixer: QMIX (hypernetworks), VDN (sum) or none (IQL).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mixer {
    /// QMIX, VDN or none (IQL).
    pub kind: MixerKind,
    /// Agents mixed (the team's size).
    pub n_agents: usize,
    /// Mixing embedding `E` (QMIX only).
    pub embed: usize,
    /// The hypernetworks (`Some` for QMIX only).
    pub nets: Option<HyperNets>,
}

/// Activations of the last [`Mixer::forward`].
#[derive(Clone, Debug, Default)]
pub struct MixerCache {
    batch: usize,
    q: Vec<f32>,
    pre: Vec<f32>,
    h: Vec<f32>,
    w1: MlpCache,
    b1: MlpCache,
    wf: MlpCache,
    v: MlpCache,
    d_w1: Vec<f32>,
    d_b1: Vec<f32>,
    d_wf: Vec<f32>,
    d_v: Vec<f32>,
}

fn elu(x: f32) -> f32 {
    if x > 0.0 {
        x
    } else {
        x.exp() - 1.0
    }
}

fn elu_deriv(x: f32) -> f32 {
    if x > 0.0 {
        1.0
    } else {
        x.exp()
    }
}

/// The derivative of `|x|` as PyTorch takes it (0 at 0).
fn abs_deriv(x: f32) -> f32 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl Mixer {
    /// A mixer for `n_agents` agents over a state of `state_dim` values.
    pub fn new(
        kind: MixerKind,
        n_agents: usize,
        state_dim: usize,
        embed: usize,
        hyper_hidden: usize,
        seed: u64,
    ) -> Self {
        let nets = (kind == MixerKind::Qmix).then(|| {
            let (sd, e, h) = (state_dim.max(1), embed, hyper_hidden);
            let lin = Activation::Identity;
            HyperNets {
                hyper_w1: Mlp::new(&[sd, h, n_agents * e], Activation::Relu, lin, seed ^ 0x11),
                hyper_b1: Mlp::new(&[sd, e], lin, lin, seed ^ 0x12),
                hyper_wf: Mlp::new(&[sd, h, e], Activation::Relu, lin, seed ^ 0x13),
                v: Mlp::new(&[sd, e, 1], Activation::Relu, lin, seed ^ 0x14),
            }
        });
        Self {
            kind,
            n_agents,
            embed,
            nets,
        }
    }

    /// The state length the hypernetworks read (0 without them).
    pub fn state_dim(&self) -> usize {
        self.nets.as_ref().map_or(0, |n| n.v.input_dim())
    }

    /// The networks in parameter order (the gradient buffer's layout).
    pub fn mlps(&self) -> Vec<&Mlp> {
        match &self.nets {
            Some(n) => vec![&n.hyper_w1, &n.hyper_b1, &n.hyper_wf, &n.v],
            None => Vec::new(),
        }
    }

    /// The networks in parameter order, mutably (for the optimiser steps).
    pub fn mlps_mut(&mut self) -> Vec<&mut Mlp> {
        match &mut self.nets {
            Some(n) => vec![&mut n.hyper_w1, &mut n.hyper_b1, &mut n.hyper_wf, &mut n.v],
            None => Vec::new(),
        }
    }

    /// Parameters over all hypernetworks (0 for VDN and IQL).
    pub fn n_params(&self) -> usize {
        self.mlps().iter().map(|m| m.n_params()).sum()
    }

    /// `Q_tot` for a batch: `q` is `batch x n_agents`, `state` is `batch x state_dim` (ignored
    /// by VDN). Writes `batch` values into `out`.
    pub fn forward(
        &self,
        q: &[f32],
        state: &[f32],
        batch: usize,
        cache: &mut MixerCache,
        out: &mut Vec<f32>,
    ) {
        let m = self.n_agents;
        assert_eq!(q.len(), batch * m, "mixer input has the wrong length");
        out.clear();
        cache.batch = batch;
        cache.q.clear();
        cache.q.extend_from_slice(q);
        let Some(n) = &self.nets else {
            out.extend((0..batch).map(|r| q[r * m..(r + 1) * m].iter().sum::<f32>()));
            return;
        };
        let e = self.embed;
        let w1 = n.hyper_w1.forward(state, batch, &mut cache.w1);
        let b1 = n.hyper_b1.forward(state, batch, &mut cache.b1);
        let wf = n.hyper_wf.forward(state, batch, &mut cache.wf);
        let v = n.v.forward(state, batch, &mut cache.v);
        cache.pre.resize(batch * e, 0.0);
        cache.h.resize(batch * e, 0.0);
        for r in 0..batch {
            let mut tot = v[r];
            for j in 0..e {
                let mut pre = b1[r * e + j];
                for i in 0..m {
                    pre += q[r * m + i] * w1[r * m * e + i * e + j].abs();
                }
                let h = elu(pre);
                cache.pre[r * e + j] = pre;
                cache.h[r * e + j] = h;
                tot += h * wf[r * e + j].abs();
            }
            out.push(tot);
        }
    }

    /// Backward pass for the last [`Mixer::forward`] in `cache`: given `dL/dQ_tot` (`batch`),
    /// adds `dL/dparams` into `grad` (length [`Mixer::n_params`], the networks in
    /// [`Mixer::mlps`] order) and writes `dL/dq` (`batch x n_agents`) into `dq`.
    pub fn backward(&self, cache: &mut MixerCache, dtot: &[f32], grad: &mut [f32], dq: &mut [f32]) {
        let (batch, m) = (cache.batch, self.n_agents);
        assert_eq!(dtot.len(), batch);
        assert_eq!(dq.len(), batch * m);
        let Some(n) = &self.nets else {
            for r in 0..batch {
                dq[r * m..(r + 1) * m].fill(dtot[r]);
            }
            return;
        };
        let e = self.embed;
        // Borrowed, not copied: at a QMIX batch on the ring (32 episodes x 3000 steps x 21
        // agents x 32) `w1` is a quarter of a gigabyte.
        let w1 = cache.w1.output();
        let wf = cache.wf.output();
        cache.d_w1.clear();
        cache.d_w1.resize(batch * m * e, 0.0);
        cache.d_b1.clear();
        cache.d_b1.resize(batch * e, 0.0);
        cache.d_wf.clear();
        cache.d_wf.resize(batch * e, 0.0);
        cache.d_v.clear();
        cache.d_v.extend_from_slice(dtot);
        dq.fill(0.0);
        for r in 0..batch {
            let g = dtot[r];
            for j in 0..e {
                let k = r * e + j;
                // Q_tot = sum_j h_j |wf_j| + V
                cache.d_wf[k] = g * cache.h[k] * abs_deriv(wf[k]);
                let dpre = g * wf[k].abs() * elu_deriv(cache.pre[k]);
                cache.d_b1[k] = dpre;
                for i in 0..m {
                    let wi = r * m * e + i * e + j;
                    cache.d_w1[wi] = cache.q[r * m + i] * dpre * abs_deriv(w1[wi]);
                    dq[r * m + i] += w1[wi].abs() * dpre;
                }
            }
        }
        let mut at = 0;
        let parts: [(&Mlp, &mut MlpCache, &Vec<f32>); 4] = [
            (&n.hyper_w1, &mut cache.w1, &cache.d_w1),
            (&n.hyper_b1, &mut cache.b1, &cache.d_b1),
            (&n.hyper_wf, &mut cache.wf, &cache.d_wf),
            (&n.v, &mut cache.v, &cache.d_v),
        ];
        for (net, c, d) in parts {
            let np = net.n_params();
            net.backward(c, d, Some(&mut grad[at..at + np]), None);
            at += np;
        }
    }
}
