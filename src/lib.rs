//! EFT-Bench: the harness (registry of environments, rollouts, statistics, CLI).
pub mod registry;
