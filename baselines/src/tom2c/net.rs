//! ToM2C's network for cooperative navigation (`ToM2C_single`, `model.py:691-1008`), one set of
//! weights shared by every agent (the agents are batch rows; there is no agent-id input).
//!
//! Rows: an *agent row* `a` is one reasoning agent `i` of one society instance; with `n`
//! agents, `m` targets and `H` hidden units it carries `m` target rows and `n` pair rows (one per
//! agent `j`, itself included, as the code's `n x n` pairs; the diagonal is never read by a
//! loss or the policy).
//!
//! * **Perception** ([`Tom2cNet::perceive`]): each target's relative position through a ReLU
//!   encoder (`2 -> H -> H`, `EncodeLinear`) and tanh self-attention over the agent's targets
//!   ([`SetAttention`], `AttentionLayer`): `att_ik` and the summary `g_i = sum_k att_ik`. (The
//!   code also runs a GRU over `g_i` whose output nothing in CN reads, `model.py:788-807`; it
//!   gets no gradient there and is left out.)
//! * **ToM net** ([`Tom2cNet::tom_step`]): a GRU over each pair's input (`4 -> H`), its state
//!   layer-normalised entering the step and after it (`perception.py:91, 96`; one `LayerNorm`
//!   as the code's `RNN` module), carried through the episode; the **goal head** on
//!   `[att_ik, tom_ij]` (`64 -> 32 -> 1`, softmax over the targets: `P_i(j, k)`, i's belief that
//!   j goes to target k, `GoalLayer_Single`) and the **observation-estimation head** on
//!   `[att_ik, g_i, tom_ij]` (`96 -> 32 -> 1`, sigmoid: does j cover k, `ToM_target`). Their
//!   inputs from perception are detached (`model.py:858, 868`): only the ToM loss trains them.
//! * The sender, messages, actor and critic are in `pass.rs`.

use serde::{Deserialize, Serialize};

use super::norm_gru::{self, NormGruCache};
use super::propnet::PropNet;
use crate::attention::{AttentionCache, AttentionGrads, LayerNorm, SetAttention};
use crate::mappo::softmax;
use crate::nn::{Activation, Mlp, MlpCache};
use crate::rnn::Gru;

/// Width of a pair's ToM input: `j`'s position relative to `i` and `j`'s displacement since
/// `i`'s last decision (see the module docs of `tom2c`).
pub const PAIR_INPUT: usize = 4;

/// ToM2C's weights; see the module docs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tom2cNet {
    /// Agents `n`.
    pub agents: usize,
    /// Targets `m`.
    pub targets: usize,
    /// Target encoder `2 -> H -> H` (ReLU, ReLU).
    pub encoder: Mlp,
    /// Self-attention over an agent's targets (`H -> H`).
    pub attention: SetAttention,
    /// The message sender over `2H`-wide nodes.
    pub sender: PropNet,
    /// `reduce_dim`: `H -> H`, leaky ReLU (`model.py:729-734`).
    pub reduce: Mlp,
    /// The per-target actor: `d_a -> 1`, leaky ReLU on the score (`PolicyNet_Single`,
    /// `model.py:115-157`; row norm 0.1, bias 0).
    pub actor: Mlp,
    /// The critic's attention over the agents (`d_a -> 6 d_a`).
    pub critic_attention: SetAttention,
    /// The team value from the attention's summary (`6 d_a -> 1`; row norm 0.1, bias 0).
    pub critic: Mlp,
    /// The ToM GRU (`4 -> H`).
    pub tom: Gru,
    /// The ToM GRU's layer norm.
    pub tom_norm: LayerNorm,
    /// The goal head `2H -> H -> 1` (ReLU, linear; softmax over targets after).
    pub goal: Mlp,
    /// The observation-estimation head `3H -> H -> 1` (ReLU, linear; sigmoid after).
    pub obs_est: Mlp,
}

/// `norm_col_init` (`utils.py:29-32`): Gaussian rows, each rescaled to L2 norm `std`; the
/// biases zero.
pub(super) fn norm_col_init(m: &mut Mlp, std: f32, seed: u64) {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (din, dout) = (m.sizes[0], m.sizes[1]);
    for r in 0..dout {
        let row: Vec<f32> = (0..din).map(|_| StandardNormal.sample(&mut rng)).collect();
        let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
        for (c, v) in row.iter().enumerate() {
            m.params[r * din + c] = v * std / norm;
        }
    }
    m.params[din * dout..].fill(0.0);
}

impl Tom2cNet {
    /// Width of an actor row `[rel (2), reduce (H), others (2(n-1)), max_prob, msg, count]`.
    pub fn actor_dim(n: usize, h: usize) -> usize {
        2 + h + 2 * (n - 1) + 3
    }

    /// A network for `n` agents and `m` targets, `h` hidden units, the sender with
    /// `prop_hidden` units and `pstep` steps.
    pub fn new(n: usize, m: usize, h: usize, prop_hidden: usize, pstep: usize, seed: u64) -> Self {
        let da = Self::actor_dim(n, h);
        let relu = |sizes: &[usize], out: Activation, salt: u64| {
            Mlp::new(sizes, Activation::Relu, out, seed ^ salt)
        };
        let mut actor = Mlp::new(&[da, 1], Activation::LeakyRelu, Activation::LeakyRelu, 0);
        norm_col_init(&mut actor, 0.1, seed ^ 0xAC70);
        let mut critic = Mlp::new(&[6 * da, 1], Activation::Identity, Activation::Identity, 0);
        norm_col_init(&mut critic, 0.1, seed ^ 0xC217);
        Self {
            agents: n,
            targets: m,
            encoder: relu(&[2, h, h], Activation::Relu, 0xE9C0),
            attention: SetAttention::new(h, h, seed ^ 0xA77E),
            sender: PropNet::new(2 * h, prop_hidden, pstep, seed ^ 0x5E9D),
            reduce: Mlp::new(
                &[h, h],
                Activation::LeakyRelu,
                Activation::LeakyRelu,
                seed ^ 0x9ED0,
            ),
            actor,
            critic_attention: SetAttention::new(da, 6 * da, seed ^ 0xCA77),
            critic,
            tom: Gru::new(PAIR_INPUT, h, seed ^ 0x7057),
            tom_norm: LayerNorm::new(h),
            goal: relu(&[2 * h, h, 1], Activation::Identity, 0x90A1),
            obs_est: relu(&[3 * h, h, 1], Activation::Identity, 0x0E57),
        }
    }

    /// Hidden units `H`.
    pub fn hidden(&self) -> usize {
        self.tom.hidden
    }

    /// The same shapes, every parameter zero: a gradient accumulator.
    pub fn zeros_like(&self) -> Self {
        let mut z = self.clone();
        for p in z.policy_params_mut() {
            p.fill(0.0);
        }
        for p in z.tom_params_mut() {
            p.fill(0.0);
        }
        z
    }

    /// The policy group (`main.py:105-113`: every parameter whose name has neither `ToM` nor
    /// `other`): encoder, attention, sender, reduce, actor, critic.
    pub fn policy_params_mut(&mut self) -> Vec<&mut Vec<f32>> {
        let mut v = vec![
            &mut self.encoder.params,
            &mut self.attention.q.params,
            &mut self.attention.k.params,
            &mut self.attention.v.params,
        ];
        v.extend(self.sender.params_mut());
        v.extend([
            &mut self.reduce.params,
            &mut self.actor.params,
            &mut self.critic_attention.q.params,
            &mut self.critic_attention.k.params,
            &mut self.critic_attention.v.params,
            &mut self.critic.params,
        ]);
        v
    }

    /// The ToM group (`ToM_GRU`, `ToM_target`, `other_goal`).
    pub fn tom_params_mut(&mut self) -> Vec<&mut Vec<f32>> {
        vec![
            &mut self.tom.params,
            &mut self.tom_norm.gamma,
            &mut self.tom_norm.beta,
            &mut self.goal.params,
            &mut self.obs_est.params,
        ]
    }

    /// The shapes agree with `n` agents and `m` targets.
    pub fn validate(&self) -> Result<(), String> {
        let (n, m, h) = (self.agents, self.targets, self.hidden());
        let da = Self::actor_dim(n.max(1), h);
        if n == 0 || m == 0 {
            return Err("a ToM2C network needs agents and targets".into());
        }
        let ok = self.encoder.sizes == [2, h, h]
            && self.attention.width() == h
            && self.attention.q.input_dim() == h
            && self.sender.features() == 2 * h
            && self.reduce.sizes == [h, h]
            && self.actor.sizes == [da, 1]
            && self.critic_attention.q.input_dim() == da
            && self.critic.sizes == [self.critic_attention.width(), 1]
            && self.tom.input == PAIR_INPUT
            && self.tom_norm.gamma.len() == h
            && self.tom_norm.beta.len() == h
            && self.goal.sizes == [2 * h, h, 1]
            && self.obs_est.sizes == [3 * h, h, 1];
        if !ok {
            return Err(format!(
                "ToM2C layer sizes do not fit {n} agents, {m} targets and {h} hidden units"
            ));
        }
        self.sender.validate()?;
        self.tom.validate()?;
        for m in [
            &self.encoder,
            &self.reduce,
            &self.actor,
            &self.critic,
            &self.goal,
            &self.obs_est,
        ] {
            m.validate()?;
        }
        Ok(())
    }

    /// Perception of `rows` agent rows from their targets' relative positions (`rows x m x
    /// 2`): `att` in [`AttentionCache::z`] (`rows x m x H`), `g` in
    /// [`AttentionCache::global`] (`rows x H`).
    pub fn perceive(&self, rel: &[f32], rows: usize, c: &mut Perception) {
        let e = self
            .encoder
            .forward(rel, rows * self.targets, &mut c.encoder);
        self.attention
            .forward(e, rows, self.targets, &mut c.attention);
    }

    /// Backpropagate `d_att` (`rows x m x H`) through the last [`Tom2cNet::perceive`] into the
    /// gradients `g` (a [`Tom2cNet::zeros_like`]).
    pub fn perceive_backward(&self, c: &mut Perception, d_att: &[f32], g: &mut Tom2cNet) {
        let mut grads = AttentionGrads {
            q: std::mem::take(&mut g.attention.q.params),
            k: std::mem::take(&mut g.attention.k.params),
            v: std::mem::take(&mut g.attention.v.params),
        };
        let mut d_e = vec![0.0; d_att.len()];
        self.attention
            .backward(&mut c.attention, d_att, &[], &mut grads, Some(&mut d_e));
        g.attention.q.params = grads.q;
        g.attention.k.params = grads.k;
        g.attention.v.params = grads.v;
        self.encoder
            .backward(&mut c.encoder, &d_e, Some(&mut g.encoder.params), None);
    }

    /// One ToM step of `rows` agent rows: `x` (`rows x n x 4`) the pair inputs, `h` (`rows x n
    /// x H`) the carried states, advanced in place; `att` and `glob` the rows' perception (read
    /// as constants). Fills `c` with the GRU outputs `tom` and the beliefs `p` (`rows x n x m`,
    /// softmax over the targets; the diagonal pairs hold numbers nobody reads). With
    /// `obs_est` the observation-estimation logits are computed too (training).
    #[allow(clippy::too_many_arguments)]
    pub fn tom_step(
        &self,
        x: &[f32],
        h: &mut [f32],
        att: &[f32],
        glob: &[f32],
        rows: usize,
        obs_est: bool,
        c: &mut TomStep,
    ) {
        let (n, m, hd) = (self.agents, self.targets, self.hidden());
        let pairs = rows * n;
        norm_gru::forward(
            &self.tom,
            &self.tom_norm,
            x,
            h,
            pairs,
            &mut c.step,
            &mut c.tom,
        );
        // Goal head rows (a, j, k): [att_ak, tom_aj].
        c.buf.clear();
        for a in 0..rows {
            for j in 0..n {
                let t = &c.tom[(a * n + j) * hd..(a * n + j + 1) * hd];
                for k in 0..m {
                    c.buf
                        .extend_from_slice(&att[(a * m + k) * hd..(a * m + k + 1) * hd]);
                    c.buf.extend_from_slice(t);
                }
            }
        }
        let logits = self.goal.forward(&c.buf, pairs * m, &mut c.goal);
        c.p.resize(pairs * m, 0.0);
        for (l, p) in logits.chunks_exact(m).zip(c.p.chunks_exact_mut(m)) {
            softmax(l, &[], p);
        }
        if obs_est {
            c.buf.clear();
            for a in 0..rows {
                let gl = &glob[a * hd..(a + 1) * hd];
                for j in 0..n {
                    let t = &c.tom[(a * n + j) * hd..(a * n + j + 1) * hd];
                    for k in 0..m {
                        c.buf
                            .extend_from_slice(&att[(a * m + k) * hd..(a * m + k + 1) * hd]);
                        c.buf.extend_from_slice(gl);
                        c.buf.extend_from_slice(t);
                    }
                }
            }
            self.obs_est.forward(&c.buf, pairs * m, &mut c.obs_est);
        }
    }

    /// Backpropagate one ToM step: `d_logits` (`rows x n x m`, the goal head's logits),
    /// `d_est` (the same shape, the observation-estimation logits) and `d_h` (`dL/d` the state
    /// this step carried out, `rows x n x H`; replaced by `dL/d` the state it carried in) into
    /// the gradients `g`.
    pub fn tom_step_backward(
        &self,
        c: &mut TomStep,
        d_logits: &[f32],
        d_est: &[f32],
        d_h: &mut [f32],
        g: &mut Tom2cNet,
    ) {
        let (m, hd) = (self.targets, self.hidden());
        let pairs = c.tom.len() / hd;
        // dL/d tom from the carried state h' = LN(tom), then from both heads.
        let mut d_tom = vec![0.0; pairs * hd];
        norm_gru::backward_out(&self.tom_norm, &c.step, d_h, &mut g.tom_norm, &mut d_tom);
        let mut d_in = vec![0.0; pairs * m * 2 * hd];
        self.goal.backward(
            &mut c.goal,
            d_logits,
            Some(&mut g.goal.params),
            Some(&mut d_in),
        );
        for r in 0..pairs {
            for k in 0..m {
                let row = &d_in[(r * m + k) * 2 * hd + hd..(r * m + k + 1) * 2 * hd];
                for (a, b) in d_tom[r * hd..(r + 1) * hd].iter_mut().zip(row) {
                    *a += b;
                }
            }
        }
        if !d_est.is_empty() {
            let mut d_in = vec![0.0; pairs * m * 3 * hd];
            self.obs_est.backward(
                &mut c.obs_est,
                d_est,
                Some(&mut g.obs_est.params),
                Some(&mut d_in),
            );
            for r in 0..pairs {
                for k in 0..m {
                    let row = &d_in[(r * m + k) * 3 * hd + 2 * hd..(r * m + k + 1) * 3 * hd];
                    for (a, b) in d_tom[r * hd..(r + 1) * hd].iter_mut().zip(row) {
                        *a += b;
                    }
                }
            }
        }
        norm_gru::backward_in(
            &self.tom,
            &self.tom_norm,
            &mut c.step,
            &d_tom,
            &mut g.tom,
            &mut g.tom_norm,
            d_h,
        );
    }
}

/// [`Tom2cNet::perceive`]'s buffers.
#[derive(Clone, Debug, Default)]
pub struct Perception {
    encoder: MlpCache,
    /// The attention's outputs: `att` ([`AttentionCache::z`]) and `g`
    /// ([`AttentionCache::global`]).
    pub attention: AttentionCache,
}

/// [`Tom2cNet::tom_step`]'s buffers and outputs.
#[derive(Clone, Debug, Default)]
pub struct TomStep {
    step: NormGruCache,
    goal: MlpCache,
    obs_est: MlpCache,
    buf: Vec<f32>,
    /// The GRU's outputs `tom_ij`, `rows x n x H`.
    pub tom: Vec<f32>,
    /// The beliefs `P_i(j, k)`, `rows x n x m`.
    pub p: Vec<f32>,
}

impl TomStep {
    /// The observation-estimation logits of the last step (`rows x n x m`; empty unless asked).
    pub fn est_logits(&self) -> &[f32] {
        self.obs_est.output()
    }
}
