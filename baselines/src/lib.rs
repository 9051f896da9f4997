//! Learners for EFT-Bench.
//!
//! * [`nn`]: a small hand-written f32 MLP (linear, ReLU, tanh) with forward, backward (including
//!   the gradient with respect to the input), seeded initialisation, soft target updates and
//!   save/load; [`nn_jacobian`]: the input Jacobian's squared row norms and their exact gradient
//!   (second derivatives through the MLP), for the errors-in-variables likelihood; [`adam`]: the
//!   Adam optimiser over a flat parameter vector; [`rnn`]: GRU and LSTM layers (PyTorch's
//!   equations and weight layout) with backpropagation through time over batches of sequences,
//!   episode starts and truncation.
//! * [`character`]: character spaces given as data (box, union of boxes, finite set), sampling
//!   and projection.
//! * [`replay`]: a replay buffer that stores reward components, so a sampled reward is formed from
//!   the character at sampling time (and can be relabelled with a fresh one).
//! * [`td3`]: multi-character TD3 with hybrid actions (the paper's Algorithm 1); with an empty
//!   character it is plain TD3, the "without EFT" learner.
//! * [`maddpg`]: MADDPG and independent DDPG (`iddpg`) with tanh-scaled continuous and
//!   straight-through Gumbel-softmax discrete action heads, on any action space.
//! * [`sac`]: SAC, independent SAC (`isac`) and MASAC: twin critics, automatic entropy tuning,
//!   tanh-squashed Gaussian, categorical (discrete SAC) and hybrid product actions.
//! * [`mappo`]: MAPPO and IPPO (on-policy; Gaussian, categorical and hybrid product actions),
//!   rollouts from environment copies stepped in parallel with rayon.
//! * [`qmix`]: QMIX, VDN and IQL (value decomposition; continuous parts on a grid).
//! * The seam every learner plugs into: [`policy`] (the [`Policy`] a learner gives back, and the
//!   [`CharacterModel`] inference needs), [`learner`] (the [`Learner`] trait, the one training
//!   loop and the [`AlgoEntry`] a learner registers), [`team`] (the `[o, id]` input, the action
//!   layout and the one-network-per-team policy every learner builds on), [`runner`] (the one
//!   episode loop, characters and societies), [`config`] (`--config KEY=VALUE` over an
//!   algorithm's defaults) and [`registry`] (the list: name -> learner).
//!
//! * [`pair`]: the two-core fork-join a TD3 update and the environment step beside it run on
//!   (the idle side spins between joins instead of sleeping); its own crate, `eftb-pair`, which
//!   the Python bindings use too.
//!
//! Everything is deterministic from its seed (on any number of rayon threads) and uses no thread
//! pool of its own: rayon's global pool, and [`pair`]'s one partner thread, started at its first
//! join.

#![warn(missing_docs)]

pub mod adam;
pub mod attention;
pub mod character;
pub mod config;
pub mod discrete_score;
mod gemm;
pub mod learner;
pub mod liam;
pub mod maddpg;
pub mod mappo;
pub mod nn;
pub mod nn_jacobian;
/// The two-core fork-join of the `eftb-pair` crate, under its old path.
pub use eftb_pair as pair;
pub mod per;
pub mod policy;
pub mod qmix;
pub mod registry;
pub mod replay;
pub mod rnn;
pub mod runner;
pub mod sac;
pub mod society;
pub mod state;
pub mod td3;
pub mod team;
pub mod tom2c;

pub use adam::Adam;
pub use character::{CharacterSpace, CharacterSpaceError};
pub use discrete_score::DiscreteScore;
pub use learner::{
    AlgoEntry, Budget, Counters, EpisodeRecord, Learner, LearnerError, LearnerSetup, Supports,
    TrainContext,
};
pub use nn::{Activation, Mlp, MlpCache};
pub use policy::{CharacterModel, Likelihood, Memory, Policy, Scratch, Trajectory};
pub use replay::ReplayBuffer;
pub use rnn::{Gru, Lstm, Recurrent};
pub use runner::{run_episode, Characters, EpisodeAgent, EpisodeOutcome, Society};
pub use td3::{post_process, post_process_w, Td3, Td3Config, Td3Policy, TeamActor};

/// The seed of sub-stream `index` of a learner seeded `seed` (team networks after the first,
/// environment copies): a well-mixed function of both.
pub fn seed_for(seed: u64, index: usize) -> u64 {
    eftb_api::seed::derive(seed, 0x7EA4_0000 + index as u64)
}
