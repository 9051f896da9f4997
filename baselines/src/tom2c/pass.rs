//! The policy side of ToM2C on one step of a batch of society instances: perception, the
//! message sender, the receivers' aggregation, the per-target actor and the centralised critic
//! (`model.py:878-954, 981-982`), forward and backward.
//!
//! * **Sender** (`model.py:878-905`): agent `i`'s graph has a node per agent `j`,
//!   `[sum_k onehot(argmax_k P_i(j, .))_k att_ik, tom_ij]` (the diagonal node: `[sum_k att_ik,
//!   tom_ii]`), all read as constants; [`PropNet`] scores the edge `(i, j)` of it, and a hard
//!   Gumbel-softmax (temperature `gumbel_tau`) makes the gate `e_ij` ("i sends to j") with the
//!   straight-through gradient of the soft sample. `e_ii = 0`, and `e_ij = 0` when `j` is not
//!   among the agents `i` senses.
//! * **Messages** (`model.py:907-926`): `i` reports on its covered target only, and what it
//!   sends `j` is its belief that `j` goes there: at receiver `j`, for every target `k`,
//!   `msg_jk = sum_i e_ij cover_ik P_i(j, k)` and `cnt_jk = sum_i e_ij cover_ik`.
//! * **Actor** (`model.py:930-954`): per target, `[rel_ik, reduce(att_ik), others_i,
//!   max_{j sensed} P_i(j, k), msg_ik, cnt_ik]` to one leaky-ReLU score; a softmax over the
//!   targets is the policy (one target per agent).
//! * **Critic** (`model.py:739-741, 981-982`): the actor rows summed over targets, tanh
//!   attention over the instance's agents (`d_a -> 6 d_a`), summed, to one team value.

use super::net::{Perception, Tom2cNet};
use super::propnet::PropCache;
use crate::attention::{AttentionCache, AttentionGrads, SetAttention};
use crate::mappo::softmax;
use crate::nn::{Mlp, MlpCache};

/// The straight-through gradient of a hard two-channel Gumbel gate (`hard - soft.detach() +
/// soft`, `gumbel_softmax(hard=True)`): `dL/d logits` of the soft sample `y = softmax((l + g) /
/// tau)` whose "send" channel `y1` carries `d_gate`.
pub fn straight_through(y0: f32, y1: f32, tau: f32, d_gate: f32) -> [f32; 2] {
    [-y0 * y1 * d_gate / tau, y1 * (1.0 - y1) * d_gate / tau]
}

/// Backpropagate `d_values` (one per instance) through the centralised critic (its value
/// layer and its attention over the agents' rows), adding their gradients into `g`; returns
/// `dL/d` the rows (`len` values).
pub fn critic_backward(
    net: (&Mlp, &SetAttention),
    cache: (&mut MlpCache, &mut AttentionCache),
    d_values: &[f32],
    g: (&mut Mlp, &mut SetAttention),
    len: usize,
) -> Vec<f32> {
    let (critic, att) = net;
    let (g_critic, g_att) = g;
    let mut d_glob = vec![0.0; d_values.len() * att.width()];
    critic.backward(
        cache.0,
        d_values,
        Some(&mut g_critic.params),
        Some(&mut d_glob),
    );
    let mut grads = AttentionGrads {
        q: std::mem::take(&mut g_att.q.params),
        k: std::mem::take(&mut g_att.k.params),
        v: std::mem::take(&mut g_att.v.params),
    };
    let mut d_c = vec![0.0; len];
    att.backward(cache.1, &[], &d_glob, &mut grads, Some(&mut d_c));
    g_att.q.params = grads.q;
    g_att.k.params = grads.k;
    g_att.v.params = grads.v;
    d_c
}

/// One step's inputs for `rows` agent rows.
#[derive(Clone, Debug, Default)]
pub struct StepInputs {
    /// Each target's position relative to the agent, `rows x m x 2`.
    pub rel: Vec<f32>,
    /// The other agents' relative positions as observed, `rows x 2 (n - 1)`.
    pub others: Vec<f32>,
    /// Whether the row's agent senses agent `j`, `rows x n` (never itself).
    pub visible: Vec<bool>,
    /// The target each row's agent covers (its nearest), `rows`.
    pub cover: Vec<usize>,
}

/// The forward buffers and outputs of one pass.
#[derive(Clone, Debug, Default)]
pub struct PolicyPass {
    rows: usize,
    joint: bool,
    /// Perception (recomputed from the current weights).
    pub perception: Perception,
    prop: PropCache,
    reduce: MlpCache,
    actor: MlpCache,
    critic_att: AttentionCache,
    critic: MlpCache,
    nodes: Vec<f32>,
    /// Soft Gumbel samples of the edges `(i, j)`, `rows x n x 2`.
    soft: Vec<f32>,
    /// The gates `e_ij`, `rows x n`.
    pub gates: Vec<f32>,
    /// `[max_prob, msg, cnt]` per agent row and target, `rows x m x 3`.
    pub tom_in: Vec<f32>,
    /// The policies over targets, `rows x m`.
    pub pi: Vec<f32>,
    /// The team values, one per instance (empty without the critic).
    pub values: Vec<f32>,
    actor_in: Vec<f32>,
    beliefs: Vec<f32>,
}

impl PolicyPass {
    /// Forward `rows` agent rows with their beliefs `tom` (`rows x n x H`) and `p` (`rows x n x
    /// m`), read as constants. With `joint` the rows are whole instances (`rows = instances x
    /// n`, agent `a % n` in row `a`) and the sender and messages run, with the Gumbel `noise`
    /// (`rows x n x 2`; empty: the gate is the edge's arg-max, no noise); without it every row
    /// acts on no messages. With `critic` (joint only) the team values are computed.
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &mut self,
        net: &Tom2cNet,
        x: &StepInputs,
        tom: &[f32],
        p: &[f32],
        noise: &[f32],
        tau: f32,
        joint: bool,
        critic: bool,
    ) {
        let (n, m, h) = (net.agents, net.targets, net.hidden());
        let rows = x.cover.len();
        self.rows = rows;
        self.joint = joint;
        self.beliefs.clear();
        self.beliefs.extend_from_slice(p);
        net.perceive(&x.rel, rows, &mut self.perception);
        self.gates.clear();
        self.gates.resize(rows * n, 0.0);
        self.soft.clear();
        self.soft.resize(rows * n * 2, 0.0);
        self.tom_in.clear();
        self.tom_in.resize(rows * m * 3, 0.0);
        if joint {
            self.send(net, x, tom, p, noise, tau);
        }
        for a in 0..rows {
            for k in 0..m {
                let mut best = 0.0f32;
                let mut any = false;
                for j in 0..n {
                    if x.visible[a * n + j] {
                        let v = p[(a * n + j) * m + k];
                        best = if any { best.max(v) } else { v };
                        any = true;
                    }
                }
                self.tom_in[(a * m + k) * 3] = best;
            }
        }
        let att = &self.perception.attention.z;
        let sf = net.reduce.forward(att, rows * m, &mut self.reduce);
        let oth = 2 * (n - 1);
        let da = Tom2cNet::actor_dim(n, h);
        self.actor_in.clear();
        for a in 0..rows {
            for k in 0..m {
                self.actor_in
                    .extend_from_slice(&x.rel[(a * m + k) * 2..(a * m + k + 1) * 2]);
                self.actor_in
                    .extend_from_slice(&sf[(a * m + k) * h..(a * m + k + 1) * h]);
                self.actor_in
                    .extend_from_slice(&x.others[a * oth..(a + 1) * oth]);
                self.actor_in
                    .extend_from_slice(&self.tom_in[(a * m + k) * 3..(a * m + k + 1) * 3]);
            }
        }
        debug_assert_eq!(self.actor_in.len(), rows * m * da);
        let scores = net.actor.forward(&self.actor_in, rows * m, &mut self.actor);
        self.pi.resize(rows * m, 0.0);
        for (s, pi) in scores.chunks_exact(m).zip(self.pi.chunks_exact_mut(m)) {
            softmax(s, &[], pi);
        }
        self.values.clear();
        if critic {
            assert!(joint, "the critic reads whole instances");
            self.critic_forward(net);
        }
    }

    /// The sender's gates of every sensed pair and the messages each receiver gets (see the
    /// module docs), from the rows' perception and beliefs.
    fn send(
        &mut self,
        net: &Tom2cNet,
        x: &StepInputs,
        tom: &[f32],
        p: &[f32],
        noise: &[f32],
        tau: f32,
    ) {
        let (n, m, h) = (net.agents, net.targets, net.hidden());
        let rows = self.rows;
        let att = &self.perception.attention.z;
        assert_eq!(rows % n, 0, "joint rows are whole instances");
        // Graph of row a: node j.
        self.nodes.clear();
        for a in 0..rows {
            let i = a % n;
            for j in 0..n {
                let pr = &p[(a * n + j) * m..(a * n + j + 1) * m];
                let best = pr.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let start = self.nodes.len();
                self.nodes.resize(start + h, 0.0);
                for k in 0..m {
                    if j == i || pr[k] == best {
                        let ak = &att[(a * m + k) * h..(a * m + k + 1) * h];
                        for (o, v) in self.nodes[start..].iter_mut().zip(ak) {
                            *o += v;
                        }
                    }
                }
                self.nodes
                    .extend_from_slice(&tom[(a * n + j) * h..(a * n + j + 1) * h]);
            }
        }
        let focus: Vec<usize> = (0..rows).map(|a| a % n).collect();
        net.sender
            .forward(&self.nodes, rows, n, &focus, &mut self.prop);
        let logits = self.prop.logits();
        for a in 0..rows {
            let i = a % n;
            for j in 0..n {
                if j == i || !x.visible[a * n + j] {
                    continue;
                }
                let e = (a * n + j) * 2;
                let (g0, g1) = if noise.is_empty() {
                    (0.0, 0.0)
                } else {
                    (noise[(a * n + j) * 2], noise[(a * n + j) * 2 + 1])
                };
                let z0 = (logits[e] + g0) / tau;
                let z1 = (logits[e + 1] + g1) / tau;
                let mx = z0.max(z1);
                let (e0, e1) = ((z0 - mx).exp(), (z1 - mx).exp());
                let s = e0 + e1;
                self.soft[(a * n + j) * 2] = e0 / s;
                self.soft[(a * n + j) * 2 + 1] = e1 / s;
                // Hard: the arg-max channel (ties to "do not send", torch's first max).
                self.gates[a * n + j] = if z1 > z0 { 1.0 } else { 0.0 };
            }
        }
        // Receiver row b = (instance, j) gets from every sender row a = (instance, i).
        for a in 0..rows {
            let inst = a / n;
            let k = x.cover[a];
            for j in 0..n {
                let gate = self.gates[a * n + j];
                if gate == 0.0 {
                    continue;
                }
                let b = inst * n + j;
                self.tom_in[(b * m + k) * 3 + 1] += gate * p[(a * n + j) * m + k];
                self.tom_in[(b * m + k) * 3 + 2] += gate;
            }
        }
    }

    /// The team values of the instances: the actor rows summed over targets, attention over
    /// the agents, its summary to one value.
    fn critic_forward(&mut self, net: &Tom2cNet) {
        let (n, m, h) = (net.agents, net.targets, net.hidden());
        let rows = self.rows;
        let da = Tom2cNet::actor_dim(n, h);
        let mut c_in = vec![0.0; rows * da];
        for a in 0..rows {
            for k in 0..m {
                let r = &self.actor_in[(a * m + k) * da..(a * m + k + 1) * da];
                for (o, v) in c_in[a * da..(a + 1) * da].iter_mut().zip(r) {
                    *o += v;
                }
            }
        }
        net.critic_attention
            .forward(&c_in, rows / n, n, &mut self.critic_att);
        let v = net
            .critic
            .forward(&self.critic_att.global, rows / n, &mut self.critic);
        self.values.extend_from_slice(v);
    }

    /// Backpropagate `d_scores` (`rows x m`, the actor's scores before the softmax) and, with
    /// the critic, `d_values` (one per instance) through the last forward into `g`.
    pub fn backward(
        &mut self,
        net: &Tom2cNet,
        x: &StepInputs,
        d_scores: &[f32],
        d_values: &[f32],
        tau: f32,
        g: &mut Tom2cNet,
    ) {
        let (n, m, h) = (net.agents, net.targets, net.hidden());
        let rows = self.rows;
        let da = Tom2cNet::actor_dim(n, h);
        let mut d_actor_in = vec![0.0; rows * m * da];
        net.actor.backward(
            &mut self.actor,
            d_scores,
            Some(&mut g.actor.params),
            Some(&mut d_actor_in),
        );
        if !d_values.is_empty() {
            let d_c = critic_backward(
                (&net.critic, &net.critic_attention),
                (&mut self.critic, &mut self.critic_att),
                d_values,
                (&mut g.critic, &mut g.critic_attention),
                rows * da,
            );
            for a in 0..rows {
                for k in 0..m {
                    let r = &mut d_actor_in[(a * m + k) * da..(a * m + k + 1) * da];
                    for (o, v) in r.iter_mut().zip(&d_c[a * da..(a + 1) * da]) {
                        *o += v;
                    }
                }
            }
        }
        // reduce(att) is at columns 2..2+H of an actor row.
        let mut d_sf = vec![0.0; rows * m * h];
        for r in 0..rows * m {
            d_sf[r * h..(r + 1) * h].copy_from_slice(&d_actor_in[r * da + 2..r * da + 2 + h]);
        }
        let mut d_att = vec![0.0; rows * m * h];
        net.reduce.backward(
            &mut self.reduce,
            &d_sf,
            Some(&mut g.reduce.params),
            Some(&mut d_att),
        );
        if self.joint {
            // dL/d e_ij = sum over the receiver's row of the message inputs it fed.
            let (msg_col, cnt_col) = (da - 2, da - 1);
            let mut d_logits = vec![0.0; rows * n * 2];
            let mut any = false;
            for a in 0..rows {
                let (inst, i) = (a / n, a % n);
                let k = x.cover[a];
                for j in 0..n {
                    if j == i || !x.visible[a * n + j] {
                        continue;
                    }
                    let b = inst * n + j;
                    let row = &d_actor_in[(b * m + k) * da..(b * m + k + 1) * da];
                    let d_gate = row[msg_col] * self.beliefs[(a * n + j) * m + k] + row[cnt_col];
                    // Straight through the soft sample's "send" channel.
                    let (y0, y1) = (self.soft[(a * n + j) * 2], self.soft[(a * n + j) * 2 + 1]);
                    let e = (a * n + j) * 2;
                    let d = straight_through(y0, y1, tau, d_gate);
                    d_logits[e] = d[0];
                    d_logits[e + 1] = d[1];
                    any = true;
                }
            }
            if any {
                net.sender
                    .backward(&mut self.prop, &d_logits, &mut g.sender);
            }
        }
        net.perceive_backward(&mut self.perception, &d_att, g);
    }
}
