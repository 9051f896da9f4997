//! A recurrent encoder, `x -> fc layers (ReLU) -> GRU`, with the head (an [`Mlp`] from the GRU's
//! output) kept by the learner that owns it: EPyMARL's `RNNAgent` (QMIX, VDN, IQL with `agent =
//! "rnn"`: one fc layer of `rnn_hidden_dim`) and the MAPPO paper's recurrent actor and critic
//! (`mappo`, `ippo`: the `hidden` fc layers, then a GRU as wide as the last). The GRU's state is
//! the agent's hidden state: zero at its episode start, carried step to step when acting
//! ([`crate::policy::Memory`]), and unrolled over sequences in an update ([`SeqPass`]: whole
//! episodes from zero states for EPyMARL, data chunks from their stored states for MAPPO),
//! backpropagated through every step of each.

use serde::{Deserialize, Serialize};

use super::{Gru, SeqCache, SeqGrads, SeqShape, StepScratch};
use crate::adam::Adam;
use crate::nn::{Activation, Mlp, MlpCache};

/// The agent network's kind (the `agent` key of the learners that have a recurrent variant).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentKind {
    /// A feed-forward MLP: memoryless.
    Mlp,
    /// fc layers, then a GRU ([`RnnEncoder`]), then the learner's head: unrolled over sequences
    /// in updates and carried step to step when acting.
    Rnn,
}

/// The fc layers -> GRU part of a recurrent network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RnnEncoder {
    /// `input -> ... -> last fc width`, ReLU after every layer.
    pub fc: Mlp,
    /// The GRU cell, `last fc width -> hidden`.
    pub gru: Gru,
}

impl RnnEncoder {
    /// A fresh encoder: fc layers of `sizes` (`[input, widths...]`, at least two entries), then
    /// a GRU of `hidden` units, seeded.
    pub fn new(sizes: &[usize], hidden: usize, seed: u64) -> Self {
        assert!(sizes.len() >= 2, "an encoder has at least one fc layer");
        Self {
            fc: Mlp::new(sizes, Activation::Relu, Activation::Relu, seed ^ 0x0F1C),
            gru: Gru::new(sizes[sizes.len() - 1], hidden, seed ^ 0x06A0),
        }
    }

    /// Hidden units (the hidden state's length and the head's input).
    pub fn hidden(&self) -> usize {
        self.gru.hidden
    }

    /// Parameters of the fc layer and the GRU.
    pub fn n_params(&self) -> usize {
        self.fc.n_params() + self.gru.n_params()
    }

    /// Check the shapes against the input width `input`.
    pub fn validate(&self, input: usize) -> Result<(), String> {
        self.fc.validate()?;
        self.gru.validate()?;
        if self.fc.input_dim() != input {
            return Err(format!(
                "the recurrent encoder takes {} inputs, its input is {input} wide",
                self.fc.input_dim()
            ));
        }
        if self.fc.output_dim() != self.gru.input {
            return Err(format!(
                "the encoder's fc gives {} values, its GRU takes {}",
                self.fc.output_dim(),
                self.gru.input
            ));
        }
        Ok(())
    }

    /// One step of `batch` rows for acting: `x` (`batch x input`) advances `hidden`
    /// (`batch x H`, zero at an episode start), which is then the head's input.
    pub fn step(&self, x: &[f32], batch: usize, hidden: &mut [f32], bufs: &mut StepBuffers) {
        let z = self.fc.forward(x, batch, &mut bufs.fc);
        bufs.z.clear();
        bufs.z.extend_from_slice(z);
        self.gru.step(&bufs.z, batch, hidden, &mut bufs.gru);
    }

    /// Copy `online`'s weights (a hard target update).
    pub fn copy_from(&mut self, online: &RnnEncoder) {
        self.fc.params.copy_from_slice(&online.fc.params);
        self.gru.params.copy_from_slice(&online.gru.params);
    }
}

/// Buffers of [`RnnEncoder::step`].
#[derive(Clone, Debug, Default)]
pub struct StepBuffers {
    fc: MlpCache,
    z: Vec<f32>,
    gru: StepScratch,
}

/// One network's pass over a batch of sequences (`T x B` rows, time-major): its caches and
/// outputs, kept for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct SeqPass {
    fc: MlpCache,
    z: Vec<f32>,
    gru: SeqCache,
    head: MlpCache,
    state0: Vec<f32>,
}

impl SeqPass {
    /// Forward `x` (`T x B x input`) through `rnn` then `head` from `state0` (`B x` the GRU's
    /// state; `None`: zero states); returns the head's outputs (`T x B x` its width).
    pub fn forward<'a>(
        &'a mut self,
        rnn: &RnnEncoder,
        head: &Mlp,
        x: &[f32],
        shape: SeqShape,
        state0: Option<&[f32]>,
    ) -> &'a [f32] {
        let rows = shape.rows();
        let z = rnn.fc.forward(x, rows, &mut self.fc);
        self.z.clear();
        self.z.extend_from_slice(z);
        self.state0.clear();
        match state0 {
            Some(s) => self.state0.extend_from_slice(s),
            None => self.state0.resize(shape.batch * rnn.gru.state_dim(), 0.0),
        }
        let h = rnn
            .gru
            .forward_seq(&self.z, shape, &self.state0, None, &mut self.gru);
        head.forward(h, rows, &mut self.head)
    }

    /// The GRU's outputs of the last [`SeqPass::forward`] (`T x B x H`): row `(t, b)` is the
    /// state after step `t`, so the state entering step `t + 1`.
    pub fn states(&self) -> &[f32] {
        self.gru.output()
    }

    /// Backpropagate `dq` (`dL/d` the head's outputs, `T x B x` its width) through the last
    /// [`SeqPass::forward`]: adds the head's gradient into `grad_head` and the encoder's into
    /// `grad_rnn` (the fc layer's, then the GRU's), through every step of every sequence.
    pub fn backward(
        &mut self,
        rnn: &RnnEncoder,
        head: &Mlp,
        dq: &[f32],
        grad_head: &mut [f32],
        grad_rnn: &mut [f32],
        bufs: &mut BackBuffers,
    ) {
        let shape = self.gru.shape();
        let rows = shape.rows();
        bufs.dh.clear();
        bufs.dh.resize(rows * rnn.hidden(), 0.0);
        head.backward(&mut self.head, dq, Some(grad_head), Some(&mut bufs.dh));
        bufs.dz.clear();
        bufs.dz.resize(rows * rnn.gru.input, 0.0);
        let (g_fc, g_gru) = grad_rnn.split_at_mut(rnn.fc.n_params());
        rnn.gru
            .backward_seq(
                &mut self.gru,
                &bufs.dh,
                None,
                None,
                SeqGrads {
                    params: Some(g_gru),
                    inputs: Some(&mut bufs.dz),
                    state0: None,
                },
            )
            .expect("a sequence pass backpropagates through all its steps");
        rnn.fc.backward(&mut self.fc, &bufs.dz, Some(g_fc), None);
    }
}

/// Buffers of [`SeqPass::backward`].
#[derive(Clone, Debug, Default)]
pub struct BackBuffers {
    dh: Vec<f32>,
    dz: Vec<f32>,
}

/// Adam over an encoder's parameters: the fc layers' and the GRU's, each with its own moments.
#[derive(Clone, Debug)]
pub struct EncoderAdam {
    fc: Adam,
    gru: Adam,
}

impl EncoderAdam {
    /// Optimisers for `enc`'s parameters with step size `lr` and epsilon `eps`.
    pub fn new(enc: &RnnEncoder, lr: f32, eps: f32) -> Self {
        let adam = |n: usize| {
            let mut o = Adam::new(n, lr);
            o.eps = eps;
            o
        };
        Self {
            fc: adam(enc.fc.n_params()),
            gru: adam(enc.gru.n_params()),
        }
    }

    /// One step of `enc` along `grad` (the fc layers' gradient, then the GRU's).
    pub fn step(&mut self, enc: &mut RnnEncoder, grad: &[f32]) {
        let nf = enc.fc.n_params();
        self.fc.step(&mut enc.fc.params, &grad[..nf]);
        self.gru.step(&mut enc.gru.params, &grad[nf..]);
    }
}
