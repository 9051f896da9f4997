//! The character variant's weights (one set shared by every agent; the agents are batch rows)
//! and its ToM step over the sensed pairs.
//!
//! * **Own encoder**: `o_i -> H -> H` (ReLU, ReLU), CN's target encoder's place (`model.py:
//!   702-708`); its output `f_i` is read by the actor through `reduce` and, as a constant, by the
//!   ToM heads and the sender's nodes (`model.py:858, 868, 889-891` detach them).
//! * **ToM GRU** over each sensed pair's input `[o_j, a_j]` (`j`'s observation now and its last
//!   action: the continuous part in the actor's normalised space, clamped to `[-1, 1]`, and the
//!   one-hot choice), its state layer-normalised entering and after the step as the code's `RNN`
//!   module (`perception.py:91, 96`), one state per ordered pair carried through the episode and
//!   advanced on the steps `i` senses `j` (held otherwise).
//! * **Character head** on `[f_i, tom_ij]` (`2H -> H -> K`, ReLU, linear): `i`'s estimate of
//!   `j`'s character, the goal head's place (`GoalLayer_Single`); trained by squared error
//!   against the society's true characters.
//! * **Action-estimation head** on `[f_i, tom_ij]` (`2H -> H -> cd + nd`): `j`'s action this
//!   step (squared error of the continuous part, cross-entropy of the choice), the
//!   observation-estimation head's place (`ToM_target`: what `j` does now, not which target it
//!   covers).

use serde::{Deserialize, Serialize};

use super::super::net::norm_col_init;
use super::super::norm_gru::{self, NormGruCache};
use super::super::propnet::PropNet;
use crate::attention::{LayerNorm, SetAttention};
use crate::nn::{Activation, Mlp, MlpCache};
use crate::rnn::Gru;

/// The shapes of one environment as the character variant sees it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharShape {
    /// Agents `n` (one team).
    pub agents: usize,
    /// Observation length `D`.
    pub obs: usize,
    /// Continuous action dimensions.
    pub cont: usize,
    /// Discrete choices (0 without a discrete part).
    pub choices: usize,
    /// Character dimension `K`.
    pub character: usize,
    /// Sensed agents a row keeps at most (`max_pairs`, capped at `n - 1`).
    pub pairs: usize,
    /// Whether the actor (and so the critic) also reads a one-hot agent id (`agent_id`).
    #[serde(default)]
    pub agent_id: bool,
}

impl CharShape {
    /// Width of an action as the ToM net reads it (and the actor outputs it).
    pub fn action(&self) -> usize {
        self.cont + self.choices
    }

    /// Width of an actor row `[o, reduce(f), mean c_hat, max c_hat, msg, cnt]`, then the
    /// one-hot agent id with `agent_id`.
    pub fn actor_in(&self, h: usize) -> usize {
        self.obs + h + 3 * self.character + 1 + if self.agent_id { self.agents } else { 0 }
    }
}

/// The character variant's network; see the module docs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CharNet {
    /// The shapes.
    pub shape: CharShape,
    /// Own encoder `D -> H -> H`.
    pub encoder: Mlp,
    /// The message sender over `H + K`-wide nodes.
    pub sender: PropNet,
    /// `reduce_dim`: `H -> H`, leaky ReLU (`model.py:729-734`).
    pub reduce: Mlp,
    /// The actor: `d_a -> H -> cd + nd` (leaky ReLU, linear): the Gaussian means (normalised
    /// space), then the choice logits.
    pub actor: Mlp,
    /// The Gaussian's state-independent log-std per continuous dimension.
    pub log_std: Vec<f32>,
    /// The critic's attention over the agents (`d_a -> 6 d_a`).
    pub critic_attention: SetAttention,
    /// The team value (`6 d_a -> 1`; row norm 0.1, bias 0).
    pub critic: Mlp,
    /// The ToM GRU (`D + cd + nd -> H`).
    pub tom: Gru,
    /// The ToM GRU's layer norm.
    pub tom_norm: LayerNorm,
    /// The character head `2H -> H -> K`.
    pub char_head: Mlp,
    /// The action-estimation head `2H -> H -> cd + nd`.
    pub act_head: Mlp,
}

impl CharNet {
    /// A network for `shape` with `h` hidden units and the sender's `prop_hidden` / `pstep`.
    pub fn new(shape: CharShape, h: usize, prop_hidden: usize, pstep: usize, seed: u64) -> Self {
        let (d, k, a) = (shape.obs, shape.character, shape.action());
        let da = shape.actor_in(h);
        let relu = |sizes: &[usize], salt: u64| {
            Mlp::new(sizes, Activation::Relu, Activation::Identity, seed ^ salt)
        };
        let mut critic = Mlp::new(&[6 * da, 1], Activation::Identity, Activation::Identity, 0);
        norm_col_init(&mut critic, 0.1, seed ^ 0xC217);
        let mut actor = Mlp::new(
            &[da, h, a],
            Activation::LeakyRelu,
            Activation::Identity,
            seed ^ 0xAC70,
        );
        // The output layer small, as the code's per-target actor (row norm 0.1).
        let (w0, b0) = (da * h + h, h * a);
        for v in &mut actor.params[w0..w0 + b0] {
            *v *= 0.1;
        }
        Self {
            encoder: Mlp::new(
                &[d, h, h],
                Activation::Relu,
                Activation::Relu,
                seed ^ 0xE9C0,
            ),
            sender: PropNet::new(h + k, prop_hidden, pstep, seed ^ 0x5E9D),
            reduce: Mlp::new(
                &[h, h],
                Activation::LeakyRelu,
                Activation::LeakyRelu,
                seed ^ 0x9ED0,
            ),
            actor,
            log_std: vec![0.0; shape.cont],
            critic_attention: SetAttention::new(da, 6 * da, seed ^ 0xCA77),
            critic,
            tom: Gru::new(d + a, h, seed ^ 0x7057),
            tom_norm: LayerNorm::new(h),
            char_head: relu(&[2 * h, h, k], 0x90A1),
            act_head: relu(&[2 * h, h, a], 0x0E57),
            shape,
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

    /// The policy group: encoder, sender, reduce, actor, log-std, critic.
    pub fn policy_params_mut(&mut self) -> Vec<&mut Vec<f32>> {
        let mut v = vec![&mut self.encoder.params];
        v.extend(self.sender.params_mut());
        v.extend([
            &mut self.reduce.params,
            &mut self.actor.params,
            &mut self.log_std,
            &mut self.critic_attention.q.params,
            &mut self.critic_attention.k.params,
            &mut self.critic_attention.v.params,
            &mut self.critic.params,
        ]);
        v
    }

    /// The ToM group: the GRU, its norm and the two heads.
    pub fn tom_params_mut(&mut self) -> Vec<&mut Vec<f32>> {
        vec![
            &mut self.tom.params,
            &mut self.tom_norm.gamma,
            &mut self.tom_norm.beta,
            &mut self.char_head.params,
            &mut self.act_head.params,
        ]
    }

    /// The shapes agree with each other.
    pub fn validate(&self) -> Result<(), String> {
        let s = &self.shape;
        let h = self.hidden();
        let da = s.actor_in(h);
        if s.agents == 0 || s.obs == 0 || s.character == 0 || s.action() == 0 {
            return Err(
                "a ToM2C character network needs agents, observations, a character and actions"
                    .into(),
            );
        }
        let ok = self.encoder.sizes == [s.obs, h, h]
            && self.sender.features() == h + s.character
            && self.reduce.sizes == [h, h]
            && self.actor.sizes == [da, h, s.action()]
            && self.log_std.len() == s.cont
            && self.critic_attention.q.input_dim() == da
            && self.critic.sizes == [self.critic_attention.width(), 1]
            && self.tom.input == s.obs + s.action()
            && self.tom_norm.gamma.len() == h
            && self.tom_norm.beta.len() == h
            && self.char_head.sizes == [2 * h, h, s.character]
            && self.act_head.sizes == [2 * h, h, s.action()]
            && s.pairs < s.agents.max(1);
        if !ok {
            return Err(format!(
                "ToM2C character layer sizes do not fit {s:?} and {h} hidden units"
            ));
        }
        self.sender.validate()?;
        self.tom.validate()?;
        for m in [
            &self.encoder,
            &self.reduce,
            &self.actor,
            &self.critic,
            &self.char_head,
            &self.act_head,
        ] {
            m.validate()?;
        }
        Ok(())
    }

    /// One ToM step of `pairs` gathered pairs: `x` (`pairs x (D + A)`) their inputs, `h`
    /// (`pairs x H`) their carried states, advanced in place, `f` (`pairs x H`) the observer's
    /// own features (constants). Fills `c` with the GRU outputs `tom`, the character estimates
    /// `chat` (`pairs x K`) and, with `act`, the action-estimation outputs.
    pub fn tom_step(&self, x: &[f32], h: &mut [f32], f: &[f32], act: bool, c: &mut CharTomStep) {
        let hd = self.hidden();
        let pairs = h.len() / hd;
        c.pairs = pairs;
        if pairs == 0 {
            c.tom.clear();
            c.chat.clear();
            return;
        }
        norm_gru::forward(
            &self.tom,
            &self.tom_norm,
            x,
            h,
            pairs,
            &mut c.step,
            &mut c.tom,
        );
        c.buf.clear();
        for p in 0..pairs {
            c.buf.extend_from_slice(&f[p * hd..(p + 1) * hd]);
            c.buf.extend_from_slice(&c.tom[p * hd..(p + 1) * hd]);
        }
        let chat = self.char_head.forward(&c.buf, pairs, &mut c.char_cache);
        c.chat.clear();
        c.chat.extend_from_slice(chat);
        if act {
            self.act_head.forward(&c.buf, pairs, &mut c.act_cache);
        }
    }

    /// Backpropagate one ToM step: `d_chat` (`pairs x K`), `d_act` (`pairs x A`, empty: the
    /// action head was not used) and `d_h` (`dL/d` the states the step carried out; replaced
    /// by `dL/d` the states it carried in) into `g`.
    pub fn tom_step_backward(
        &self,
        c: &mut CharTomStep,
        d_chat: &[f32],
        d_act: &[f32],
        d_h: &mut [f32],
        g: &mut CharNet,
    ) {
        let hd = self.hidden();
        let pairs = c.pairs;
        if pairs == 0 {
            return;
        }
        let mut d_tom = vec![0.0; pairs * hd];
        norm_gru::backward_out(&self.tom_norm, &c.step, d_h, &mut g.tom_norm, &mut d_tom);
        let mut d_in = vec![0.0; pairs * 2 * hd];
        self.char_head.backward(
            &mut c.char_cache,
            d_chat,
            Some(&mut g.char_head.params),
            Some(&mut d_in),
        );
        if !d_act.is_empty() {
            let mut d_in2 = vec![0.0; pairs * 2 * hd];
            self.act_head.backward(
                &mut c.act_cache,
                d_act,
                Some(&mut g.act_head.params),
                Some(&mut d_in2),
            );
            for (a, b) in d_in.iter_mut().zip(&d_in2) {
                *a += b;
            }
        }
        for p in 0..pairs {
            let row = &d_in[p * 2 * hd + hd..(p + 1) * 2 * hd];
            for (a, b) in d_tom[p * hd..(p + 1) * hd].iter_mut().zip(row) {
                *a += b;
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

/// [`CharNet::tom_step`]'s buffers and outputs.
#[derive(Clone, Debug, Default)]
pub struct CharTomStep {
    pairs: usize,
    step: NormGruCache,
    char_cache: MlpCache,
    act_cache: MlpCache,
    buf: Vec<f32>,
    /// The GRU's outputs `tom_ij`, `pairs x H`.
    pub tom: Vec<f32>,
    /// The character estimates, `pairs x K`.
    pub chat: Vec<f32>,
}

impl CharTomStep {
    /// The action-estimation outputs of the last step (`pairs x A`; empty unless asked).
    pub fn act_out(&self) -> &[f32] {
        if self.pairs == 0 {
            &[]
        } else {
            self.act_cache.output()
        }
    }
}
