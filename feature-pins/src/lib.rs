//! Feature pins for the EFT-Bench builds: no code. See this crate's `Cargo.toml` for why it
//! exists and which build turns on each pinned feature.
