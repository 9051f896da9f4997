//! The buffers of a MAPPO update ([`super::update`]), reused across minibatches, updates and
//! iterations.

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

/// What an update fills and throws away, kept in its team from one update to the next: the team
/// batch (about 1.2 GB at the ring's default batch), the minibatch's gathered inputs (as much
/// again), the step buffers and the gradients. Fresh each time, the kernel zeroed their pages
/// on every iteration (a tenth of MAPPO's samples on the ring). Cloning gives empty buffers:
/// they hold nothing between updates that a copy needs.
#[derive(Default)]
pub(crate) struct Reuse {
    /// The team's last batch, cleared and refilled by the next.
    pub(super) batch: super::TeamBatch,
    /// The minibatch's actor and critic inputs, in its order.
    pub(super) xa: Vec<f32>,
    pub(super) xc: Vec<f32>,
    /// The minibatch's batch rows (`None`: a recurrent chunk's padding).
    pub(super) rows: Vec<Option<usize>>,
    /// The recurrent minibatch's stored states entering each chunk.
    pub(super) h0a: Vec<f32>,
    pub(super) h0c: Vec<f32>,
    /// The step buffers.
    pub(super) bufs: StepBufs,
}

impl Clone for Reuse {
    fn clone(&self) -> Self {
        Self::default()
    }
}

impl std::fmt::Debug for Reuse {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Reuse")
    }
}
