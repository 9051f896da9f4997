//! The recurrent agent network of `agent = "rnn"` (EPyMARL's `RNNAgent`): `[o, id]` -> fc
//! (`rnn_hidden_dim`, ReLU) -> GRU cell (`rnn_hidden_dim`) -> fc (one value per action). The
//! GRU's state is the agent's hidden state: zero at its episode start, carried step to step when
//! acting ([`crate::policy::Memory`]), and unrolled over whole sampled episodes in an update
//! (EPyMARL's `mac.forward` over `batch.max_seq_length`, backpropagated through every step).
//!
//! The last fc layer is the team's [`super::TeamQ::net`] (its input is the GRU's output); this
//! module holds the first two layers and the sequence pass of an update.

use serde::{Deserialize, Serialize};

use crate::nn::{Activation, Mlp, MlpCache};
use crate::rnn::{Gru, SeqCache, SeqGrads, SeqShape, StepScratch};

/// The fc -> GRU part of a recurrent Q network.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RnnQ {
    /// `[o, id] -> rnn_hidden_dim`, ReLU.
    pub fc: Mlp,
    /// The GRU cell, `rnn_hidden_dim -> rnn_hidden_dim`.
    pub gru: Gru,
}

impl RnnQ {
    /// A fresh encoder from `input` (`[o, id]` width) to `hidden` units, seeded.
    pub fn new(input: usize, hidden: usize, seed: u64) -> Self {
        Self {
            fc: Mlp::new(
                &[input, hidden],
                Activation::Relu,
                Activation::Relu,
                seed ^ 0x0F1C,
            ),
            gru: Gru::new(hidden, hidden, seed ^ 0x06A0),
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

    /// Check the shapes against the `[o, id]` width `input`.
    pub fn validate(&self, input: usize) -> Result<(), String> {
        self.fc.validate()?;
        self.gru.validate()?;
        if self.fc.input_dim() != input {
            return Err(format!(
                "the recurrent encoder takes {} inputs, the observation and id are {input}",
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

    /// One step of `batch` rows for acting: `x` (`batch x [o, id]`) advances `hidden`
    /// (`batch x H`, zero at an episode start), which is then the head's input.
    pub fn step(&self, x: &[f32], batch: usize, hidden: &mut [f32], bufs: &mut StepBuffers) {
        let z = self.fc.forward(x, batch, &mut bufs.fc);
        bufs.z.clear();
        bufs.z.extend_from_slice(z);
        self.gru.step(&bufs.z, batch, hidden, &mut bufs.gru);
    }

    /// Copy `online`'s weights (a hard target update).
    pub fn copy_from(&mut self, online: &RnnQ) {
        self.fc.params.copy_from_slice(&online.fc.params);
        self.gru.params.copy_from_slice(&online.gru.params);
    }
}

/// Buffers of [`RnnQ::step`].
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
    /// Forward `x` (`T x B x [o, id]`) through `rnn` then `head` from zero states; returns
    /// the Q values (`T x B x n_actions`).
    pub fn forward<'a>(
        &'a mut self,
        rnn: &RnnQ,
        head: &Mlp,
        x: &[f32],
        shape: SeqShape,
    ) -> &'a [f32] {
        let rows = shape.rows();
        let z = rnn.fc.forward(x, rows, &mut self.fc);
        self.z.clear();
        self.z.extend_from_slice(z);
        self.state0.clear();
        self.state0.resize(shape.batch * rnn.gru.state_dim(), 0.0);
        let h = rnn
            .gru
            .forward_seq(&self.z, shape, &self.state0, None, &mut self.gru);
        head.forward(h, rows, &mut self.head)
    }

    /// Backpropagate `dq` (`dL/dQ`, `T x B x n_actions`) through the last
    /// [`SeqPass::forward`]: adds the head's gradient into `grad_head` and the encoder's into
    /// `grad_rnn` (the fc layer's, then the GRU's), through every step of every sequence.
    pub fn backward(
        &mut self,
        rnn: &RnnQ,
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
            .expect("whole sequences need no truncation length");
        rnn.fc.backward(&mut self.fc, &bufs.dz, Some(g_fc), None);
    }
}

/// Buffers of [`SeqPass::backward`].
#[derive(Clone, Debug, Default)]
pub struct BackBuffers {
    dh: Vec<f32>,
    dz: Vec<f32>,
}
