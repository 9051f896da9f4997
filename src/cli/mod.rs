//! The `eftb` subcommands, one file each; `train`, `eval`, `infer` and `diversity`, which a
//! suite runs too, are in [`crate::jobs`].

pub mod algos;
pub mod envs;
pub mod render;
pub mod replay;
pub mod report;
pub mod rollout;
pub mod suite;
pub mod trace;

// The commands that are also a suite's runs live in the library's `jobs`, which the suite
// calls too; the command line reaches them here as before.
pub use crate::jobs::{
    count, diversity, eval, final_path, infer, limits, parse_character, progress, set_quiet, train,
    CharacterArg,
};

use clap::{Parser, Subcommand};

/// The whole command line (`eftb --help`); `tests/flags.rs` walks it to exercise every flag.
#[derive(Parser)]
#[command(
    name = "eftb",
    version,
    about = "EFT-Bench: multi-agent RL among heterogeneous characters"
)]
pub struct Cli {
    /// The subcommand given.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands of `eftb`, one module each.
#[derive(Subcommand)]
pub enum Command {
    /// List backends and scenarios with their spaces, reward components and parameters.
    Envs(envs::Args),
    /// Roll out a fixed policy and print each agent's mean episode return with a 95% interval.
    Rollout(rollout::Args),
    /// Replay an action sequence from an initial state and write every observation and reward.
    Replay(replay::Args),
    /// Draw the driving world (SVG frames and an animated SVG).
    Render(render::Args),
    /// List the learners with their action spaces and hyperparameters.
    Algos(algos::Args),
    /// Train a learner (see `eftb algos`): the multi-character policy (--algo eft), plain TD3
    /// (--algo td3), ...
    Train(train::Args),
    /// Infer an agent's character from its trajectory (Algorithm 2) and write the trace.
    Infer(infer::Args),
    /// Evaluate episodic future thinking in a society of character groups.
    Eval(eval::Args),
    /// How much the character shapes behaviour and return: per character in mixed societies,
    /// eta^2, the swap-regret matrix, headroom, oracle - fce.
    Diversity(diversity::Args),
    /// Run a benchmark suite (resumable, parallel, shardable) or merge shard folders.
    Suite(suite::Args),
    /// Tables, statistics and plots (Markdown, HTML) of a suite folder.
    Report(report::Args),
}

/// Run one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Envs(a) => envs::run(a),
        Command::Rollout(a) => rollout::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Render(a) => render::run(a),
        Command::Algos(a) => algos::run(a),
        Command::Train(a) => train::run(a),
        Command::Infer(a) => infer::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Diversity(a) => diversity::run(a),
        Command::Suite(a) => suite::run(a),
        Command::Report(a) => report::run(a),
    }
}
