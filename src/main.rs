//! `eftb`: the EFT-Bench command line.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use eftb::cli;

#[derive(Parser)]
#[command(
    name = "eftb",
    version,
    about = "EFT-Bench: multi-agent RL among heterogeneous characters"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List backends and scenarios with their spaces, reward components and parameters.
    Envs(cli::envs::Args),
    /// Roll out a fixed policy and print each agent's mean episode return with a 95% interval.
    Rollout(cli::rollout::Args),
    /// Replay an action sequence from an initial state and write every observation and reward.
    Replay(cli::replay::Args),
    /// Draw the driving world (SVG frames and an animated SVG).
    Render(cli::render::Args),
    /// List the learners with their action spaces and hyperparameters.
    Algos(cli::algos::Args),
    /// Train a learner (see `eftb algos`): the multi-character policy (--algo eft), plain TD3
    /// (--algo td3), ...
    Train(cli::train::Args),
    /// Infer an agent's character from its trajectory (Algorithm 2) and write the trace.
    Infer(cli::infer::Args),
    /// Evaluate episodic future thinking in a society of character groups.
    Eval(cli::eval::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Envs(a) => cli::envs::run(a),
        Command::Rollout(a) => cli::rollout::run(a),
        Command::Replay(a) => cli::replay::run(a),
        Command::Render(a) => cli::render::run(a),
        Command::Algos(a) => cli::algos::run(a),
        Command::Train(a) => cli::train::run(a),
        Command::Infer(a) => cli::infer::run(a),
        Command::Eval(a) => cli::eval::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
