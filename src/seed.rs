//! Seed derivation (defined in the contract crate, [`eftb_api::seed`], so learners share it).

pub use eftb_api::seed::derive;
