//! Learners for EFT-Bench.
//!
//! * [`nn`]: a small hand-written f32 MLP (linear, ReLU, tanh) with forward, backward (including
//!   the gradient with respect to the input), seeded initialisation, soft target updates and
//!   save/load; [`adam`]: the Adam optimiser over a flat parameter vector.
//! * [`character`]: character spaces given as data (box, union of boxes, finite set), sampling
//!   and projection.
//! * [`replay`]: a replay buffer that stores reward components, so a sampled reward is formed from
//!   the character at sampling time (and can be relabelled with a fresh one).
//! * [`td3`]: multi-character TD3 with hybrid actions (the paper's Algorithm 1); with an empty
//!   character it is plain TD3, the "without EFT" learner.
//!
//! Everything is deterministic from its seed and uses no thread pool of its own.

pub mod adam;
pub mod character;
pub mod nn;
pub mod replay;
pub mod td3;

pub use adam::Adam;
pub use character::{CharacterSpace, CharacterSpaceError};
pub use nn::{Activation, Mlp, MlpCache};
pub use replay::ReplayBuffer;
pub use td3::{post_process, post_process_w, Td3, Td3Config, Td3Error};
