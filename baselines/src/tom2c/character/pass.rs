//! The character variant's policy side on one step of a batch of rows: the own encoder, the
//! sender and the messages, the hybrid actor and the centralised critic, forward and backward.
//!
//! * **Sender**: row `i`'s graph has a node for itself, `[f_i, 0]`, and one per sensed agent
//!   `j`, `[tom_ij, c_hat_ij]` (constants, as the code detaches them, `model.py:889-891`);
//!   [`PropNet`](super::super::PropNet) scores the edges `(i, j)` and a hard Gumbel-softmax
//!   (temperature `gumbel_tau`) makes the gate `e_ij` with the straight-through gradient. Graphs
//!   have `1 + |sensed|` nodes: rows are grouped by that size, so no padding enters a sum.
//! * **Messages**: `i` sends `j` what it believes of `j`, `c_hat_ij` (CN's "I believe you go to
//!   target k", `model.py:907-926`, with the character in the target's place); receiver `j`
//!   sums them, `msg_j = sum_i e_ij c_hat_ij`, and counts them, `cnt_j = sum_i e_ij`.
//! * **Actor**: `[o_i, reduce(f_i), mean_j c_hat_ij, max_j c_hat_ij, msg_i, cnt_i]` (the
//!   beliefs over the sensed agents, zero when none: CN's `max_prob` column's place) to the
//!   Gaussian means and the choice logits, the product distribution of MAPPO here.
//! * **Critic**: the actor rows of an instance's agents, tanh attention over them (`d_a -> 6
//!   d_a`), summed, to one team value (`model.py:739-741, 981-982`).

use super::super::pass::{critic_backward, straight_through};
use super::super::propnet::PropCache;
use super::net::CharNet;
use crate::attention::AttentionCache;
use crate::nn::MlpCache;

/// A padding slot of [`CharInputs::sensed`].
pub const NONE: u32 = u32::MAX;

/// One step's inputs for some rows.
#[derive(Clone, Debug, Default)]
pub struct CharInputs {
    /// Each row's observation, `rows x D`.
    pub obs: Vec<f32>,
    /// The agents each row senses (indices within its instance), the first slots used,
    /// [`NONE`] after, `rows x P`.
    pub sensed: Vec<u32>,
    /// The ToM GRU's outputs of the sensed pairs, `rows x P x H` (zero in empty slots).
    pub tom: Vec<f32>,
    /// The character estimates of the sensed pairs, `rows x P x K` (zero in empty slots).
    pub chat: Vec<f32>,
    /// The Gumbel noise of the edges, `rows x P x 2` (empty: the gates are the arg-max).
    pub noise: Vec<f32>,
    /// Each row's agent index (read with `agent_id`; empty: row `a` is agent `a % n`).
    pub ids: Vec<u32>,
}

impl CharInputs {
    /// Rows.
    pub fn rows(&self, d: usize) -> usize {
        self.obs.len() / d
    }

    /// Append `other`'s rows.
    pub fn extend(&mut self, other: &CharInputs) {
        self.obs.extend_from_slice(&other.obs);
        self.sensed.extend_from_slice(&other.sensed);
        self.tom.extend_from_slice(&other.tom);
        self.chat.extend_from_slice(&other.chat);
        self.noise.extend_from_slice(&other.noise);
        self.ids.extend_from_slice(&other.ids);
    }

    /// How many slots of row `a` are used.
    pub fn used(&self, a: usize, p: usize) -> usize {
        self.sensed[a * p..(a + 1) * p]
            .iter()
            .take_while(|&&j| j != NONE)
            .count()
    }
}

#[derive(Clone, Debug, Default)]
struct Group {
    size: usize,
    rows: Vec<usize>,
    cache: PropCache,
}

/// The forward buffers and outputs of one pass.
#[derive(Clone, Debug, Default)]
pub struct CharPass {
    rows: usize,
    joint: bool,
    encoder: MlpCache,
    reduce: MlpCache,
    actor: MlpCache,
    critic_att: AttentionCache,
    critic: MlpCache,
    groups: Vec<Group>,
    /// Soft Gumbel samples of the edges, `rows x P x 2`.
    soft: Vec<f32>,
    /// The gates `e_ij`, `rows x P`.
    pub gates: Vec<f32>,
    /// The actor's inputs, `rows x d_a`.
    pub actor_in: Vec<f32>,
    /// The actor's outputs (means, then logits), `rows x (cd + nd)`.
    pub out: Vec<f32>,
    /// The team values, one per instance (empty without the critic).
    pub values: Vec<f32>,
}

impl CharPass {
    /// Forward the rows of `x`. With `joint` the rows are whole instances (`rows = instances x
    /// n`, agent `a % n` in row `a`) and the sender and messages run; without it no row receives
    /// a message. With `critic` (joint only) the team values are computed.
    pub fn forward(&mut self, net: &CharNet, x: &CharInputs, tau: f32, joint: bool, critic: bool) {
        let s = &net.shape;
        let (h, k, p) = (net.hidden(), s.character, s.pairs);
        let rows = x.rows(s.obs);
        self.rows = rows;
        self.joint = joint;
        let f = net
            .encoder
            .forward(&x.obs, rows, &mut self.encoder)
            .to_vec();
        let red = net.reduce.forward(&f, rows, &mut self.reduce);
        let da = s.actor_in(h);
        self.actor_in.clear();
        self.actor_in.resize(rows * da, 0.0);
        for a in 0..rows {
            let row = &mut self.actor_in[a * da..(a + 1) * da];
            row[..s.obs].copy_from_slice(&x.obs[a * s.obs..(a + 1) * s.obs]);
            row[s.obs..s.obs + h].copy_from_slice(&red[a * h..(a + 1) * h]);
            if s.agent_id {
                let i = x.ids.get(a).map_or(a % s.agents, |&i| i as usize);
                row[s.obs + h + 3 * k + 1 + i] = 1.0;
            }
            let used = x.used(a, p);
            if used > 0 {
                let (mean, rest) = row[s.obs + h..].split_at_mut(k);
                let mx = &mut rest[..k];
                for q in 0..used {
                    let c = &x.chat[(a * p + q) * k..(a * p + q + 1) * k];
                    for d in 0..k {
                        mean[d] += c[d] / used as f32;
                        mx[d] = if q == 0 { c[d] } else { mx[d].max(c[d]) };
                    }
                }
            }
        }
        self.gates.clear();
        self.gates.resize(rows * p, 0.0);
        self.soft.clear();
        self.soft.resize(rows * p * 2, 0.0);
        if joint && p > 0 {
            self.send(net, x, &f, tau);
        }
        let out = net.actor.forward(&self.actor_in, rows, &mut self.actor);
        self.out.clear();
        self.out.extend_from_slice(out);
        self.values.clear();
        if critic {
            assert!(joint, "the critic reads whole instances");
            let n = s.agents;
            net.critic_attention
                .forward(&self.actor_in, rows / n, n, &mut self.critic_att);
            let v = net
                .critic
                .forward(&self.critic_att.global, rows / n, &mut self.critic);
            self.values.extend_from_slice(v);
        }
    }

    /// The gates of every sensed pair and the messages each receiver gets.
    fn send(&mut self, net: &CharNet, x: &CharInputs, f: &[f32], tau: f32) {
        let s = &net.shape;
        let (n, h, k, p) = (s.agents, net.hidden(), s.character, s.pairs);
        let rows = self.rows;
        assert_eq!(rows % n, 0, "joint rows are whole instances");
        let width = h + k;
        let mut groups = std::mem::take(&mut self.groups);
        for g in groups.iter_mut() {
            g.rows.clear();
        }
        for a in 0..rows {
            let used = x.used(a, p);
            if used == 0 {
                continue;
            }
            match groups.iter_mut().find(|g| g.size == used + 1) {
                Some(g) => g.rows.push(a),
                None => groups.push(Group {
                    size: used + 1,
                    rows: vec![a],
                    cache: PropCache::default(),
                }),
            }
        }
        groups.retain(|g| !g.rows.is_empty());
        groups.sort_by_key(|g| g.size);
        let mut nodes = Vec::new();
        for g in groups.iter_mut() {
            nodes.clear();
            for &a in &g.rows {
                nodes.extend_from_slice(&f[a * h..(a + 1) * h]);
                nodes.resize(nodes.len() + k, 0.0);
                for q in 0..g.size - 1 {
                    nodes.extend_from_slice(&x.tom[(a * p + q) * h..(a * p + q + 1) * h]);
                    nodes.extend_from_slice(&x.chat[(a * p + q) * k..(a * p + q + 1) * k]);
                }
            }
            debug_assert_eq!(nodes.len(), g.rows.len() * g.size * width);
            let focus = vec![0; g.rows.len()];
            net.sender
                .forward(&nodes, g.rows.len(), g.size, &focus, &mut g.cache);
            let logits = g.cache.logits();
            for (r, &a) in g.rows.iter().enumerate() {
                for q in 0..g.size - 1 {
                    let e = (r * g.size + q + 1) * 2;
                    let slot = a * p + q;
                    let (g0, g1) = if x.noise.is_empty() {
                        (0.0, 0.0)
                    } else {
                        (x.noise[slot * 2], x.noise[slot * 2 + 1])
                    };
                    let z0 = (logits[e] + g0) / tau;
                    let z1 = (logits[e + 1] + g1) / tau;
                    let mx = z0.max(z1);
                    let (e0, e1) = ((z0 - mx).exp(), (z1 - mx).exp());
                    self.soft[slot * 2] = e0 / (e0 + e1);
                    self.soft[slot * 2 + 1] = e1 / (e0 + e1);
                    // Hard: the arg-max channel (ties to "do not send", torch's first max).
                    self.gates[slot] = if z1 > z0 { 1.0 } else { 0.0 };
                }
            }
        }
        self.groups = groups;
        let da = s.actor_in(h);
        let (msg, cnt) = (s.obs + h + 2 * k, s.obs + h + 3 * k);
        for a in 0..rows {
            let inst = a / n;
            for q in 0..x.used(a, p) {
                let gate = self.gates[a * p + q];
                if gate == 0.0 {
                    continue;
                }
                let b = inst * n + x.sensed[a * p + q] as usize;
                let row = &mut self.actor_in[b * da..(b + 1) * da];
                for d in 0..k {
                    row[msg + d] += gate * x.chat[(a * p + q) * k + d];
                }
                row[cnt] += gate;
            }
        }
    }

    /// Backpropagate `d_out` (`rows x (cd + nd)`, the actor's outputs) and, with the critic,
    /// `d_values` (one per instance) through the last forward into `g` (the log-std's gradient
    /// is the caller's: it does not pass through the network).
    pub fn backward(
        &mut self,
        net: &CharNet,
        x: &CharInputs,
        d_out: &[f32],
        d_values: &[f32],
        tau: f32,
        g: &mut CharNet,
    ) {
        let s = &net.shape;
        let (n, h, k, p) = (s.agents, net.hidden(), s.character, s.pairs);
        let rows = self.rows;
        let da = s.actor_in(h);
        let mut d_in = vec![0.0; rows * da];
        net.actor.backward(
            &mut self.actor,
            d_out,
            Some(&mut g.actor.params),
            Some(&mut d_in),
        );
        if !d_values.is_empty() {
            let d_c = critic_backward(
                (&net.critic, &net.critic_attention),
                (&mut self.critic, &mut self.critic_att),
                d_values,
                (&mut g.critic, &mut g.critic_attention),
                rows * da,
            );
            for (a, b) in d_in.iter_mut().zip(&d_c) {
                *a += b;
            }
        }
        if self.joint && p > 0 {
            let (msg, cnt) = (s.obs + h + 2 * k, s.obs + h + 3 * k);
            for gr in self.groups.iter_mut() {
                let mut d_logits = vec![0.0; gr.rows.len() * gr.size * 2];
                for (r, &a) in gr.rows.iter().enumerate() {
                    let inst = a / n;
                    for q in 0..gr.size - 1 {
                        let slot = a * p + q;
                        let b = inst * n + x.sensed[slot] as usize;
                        let row = &d_in[b * da..(b + 1) * da];
                        let c = &x.chat[slot * k..(slot + 1) * k];
                        let d_gate: f32 =
                            (0..k).map(|d| row[msg + d] * c[d]).sum::<f32>() + row[cnt];
                        let (y0, y1) = (self.soft[slot * 2], self.soft[slot * 2 + 1]);
                        let dl = straight_through(y0, y1, tau, d_gate);
                        let e = (r * gr.size + q + 1) * 2;
                        d_logits[e] = dl[0];
                        d_logits[e + 1] = dl[1];
                    }
                }
                net.sender.backward(&mut gr.cache, &d_logits, &mut g.sender);
            }
        }
        let mut d_red = vec![0.0; rows * h];
        for a in 0..rows {
            d_red[a * h..(a + 1) * h].copy_from_slice(&d_in[a * da + s.obs..a * da + s.obs + h]);
        }
        let mut d_f = vec![0.0; rows * h];
        net.reduce.backward(
            &mut self.reduce,
            &d_red,
            Some(&mut g.reduce.params),
            Some(&mut d_f),
        );
        net.encoder
            .backward(&mut self.encoder, &d_f, Some(&mut g.encoder.params), None);
    }
}
