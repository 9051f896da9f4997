//! The buffers of a MAPPO minibatch step ([`super::update`]), reused across minibatches.

/// A minibatch step's buffers, kept from one minibatch to the next: at a full batch of the
/// ring (21 agents x 3000 steps x the episodes) they are megabytes, and a fresh allocation
/// each time cost a sixth of the update in the kernel's page zeroing.
#[derive(Default)]
pub(super) struct StepBufs {
    /// The actor's outputs.
    pub(super) out: Vec<f32>,
    /// Their gradients.
    pub(super) d_out: Vec<f32>,
    /// The action distribution's probabilities (scratch of `backprop`).
    pub(super) probs: Vec<f32>,
    /// The critic's values.
    pub(super) v: Vec<f32>,
    /// Their gradients.
    pub(super) dv: Vec<f32>,
}
