//! The EFT agent: checkpoints of the multi-character policy, character inference (Algorithm 2)
//! and episodic future thinking (Algorithm 3).

pub mod checkpoint;
pub mod infer;
pub mod kinematic;
pub mod think;

pub use checkpoint::{Checkpoint, CheckpointError};
