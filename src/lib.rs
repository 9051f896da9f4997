//! EFT-Bench: the harness (registry of environments, rollouts, replay, statistics, CLI).

#![warn(missing_docs)]

pub mod checkpoint;
pub mod cli;
pub mod diversity;
pub mod eft;
pub mod io;
pub mod jobs;
pub mod presets;
pub mod registry;
pub mod render;
pub mod replay;
pub mod report;
pub mod rollout;
pub mod seed;
pub mod stats;
pub mod suite;
pub mod train_state;
