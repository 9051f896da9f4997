//! Benchmark suites: TOML files of experiments ([`file`](mod@file)), their expansion into runs
//! ([`plan`]), the adapter to the `eftb` commands ([`job`]), the resumable parallel runner
//! ([`runner`]), the records a folder keeps of its runs ([`records`]) and the joining of shard
//! folders ([`merge`]).

mod checks;
pub mod file;
pub mod job;
pub mod merge;
pub mod methods;
pub mod plan;
mod read;
pub mod records;
pub mod runner;
pub mod shard;
mod validate;

pub use file::{Suite, SuiteError};
pub use plan::{Job, Run};
pub use runner::{run_suite, run_suite_with, Options, Outcome, State};
