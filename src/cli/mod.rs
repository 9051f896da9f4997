//! The `eftb` subcommands, one file each.

pub mod algos;
pub mod diversity;
pub mod envs;
pub mod eval;
pub mod infer;
pub mod render;
pub mod replay;
pub mod report;
pub mod rollout;
pub mod suite;
pub mod trace;
pub mod train;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};

/// The whole command line (`eftb --help`); `tests/flags.rs` walks it to exercise every flag.
#[derive(Parser)]
#[command(
    name = "eftb",
    version,
    about = "EFT-Bench: multi-agent RL among heterogeneous characters"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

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

/// Upper bounds of the counts on the command line, checked by clap before anything runs (the
/// error names the flag and the range). Each keeps what a run holds in memory small: a
/// rollout keeps one return per episode and agent, an inference trace one row per iteration,
/// a trajectory one observation per step, an evaluation one row per seed and agent.
pub mod limits {
    /// `rollout --episodes`, `train --episodes`.
    pub const EPISODES: u64 = 10_000_000;
    /// `train --frames`.
    pub const FRAMES: u64 = 100_000_000_000;
    /// `--steps` of train, eval, infer and render; `eval --observe-steps`.
    pub const STEPS: u64 = 10_000_000;
    /// Inference iterations (`infer`, `eval`).
    pub const ITERATIONS: u64 = 10_000_000;
    /// Inference starts (`infer`, `eval`).
    pub const RESTARTS: u64 = 10_000;
    /// `eval --seeds`.
    pub const SEEDS: u64 = 1_000_000;
    /// `--groups` (never more than the agents; the largest scenario has 1000).
    pub const GROUPS: u64 = 1_000;
    /// `rollout`: returns kept in memory, episodes x agents (8 bytes each, 0.8 GB).
    pub const ROLLOUT_RETURNS: u64 = 100_000_000;

    /// A count that must be 1 or more (`render --every`, `suite run --jobs`), refused in those
    /// words rather than as "not in 1..18446744073709551615".
    pub fn at_least_one(s: &str) -> Result<u64, String> {
        match s.trim().parse::<u64>() {
            Ok(0) => Err("0: allowed 1 or more".into()),
            Ok(v) => Ok(v),
            Err(_) => Err(format!("`{s}` is not a whole number: allowed 1 or more")),
        }
    }
}

/// `n` and its noun, singular for 1: `1 run`, `2 runs`.
pub fn count(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

/// A path as a user finds it after the command: a suite builds each run in
/// `runs/.staging-<id>-<pid>/` (or `runs/.partial-<id>/`) and renames it to `runs/<id>/` when
/// it has finished, so progress lines name the final folder, not the staging one.
pub fn final_path(p: &std::path::Path) -> std::path::PathBuf {
    p.components()
        .map(|c| {
            let s = c.as_os_str().to_string_lossy();
            if let Some(rest) = s.strip_prefix(crate::suite::records::STAGING_PREFIX) {
                match rest.rsplit_once('-') {
                    Some((id, pid)) if pid.chars().all(|ch| ch.is_ascii_digit()) => id.to_string(),
                    _ => s.into_owned(),
                }
            } else if let Some(id) = s.strip_prefix(crate::suite::records::PARTIAL_PREFIX) {
                id.to_string()
            } else {
                s.into_owned()
            }
        })
        .collect()
}

static QUIET: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Hide the commands' own progress bars (the suite runner draws one over all its runs).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, std::sync::atomic::Ordering::Relaxed);
}

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress(len: u64, what: &str) -> ProgressBar {
    if QUIET.load(std::sync::atomic::Ordering::Relaxed) {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// A character `c1,c2,...` on the command line (negative values need no `=`).
#[derive(Clone, Debug, PartialEq)]
pub struct CharacterArg(pub Vec<f32>);

impl std::str::FromStr for CharacterArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_character(s).map(CharacterArg)
    }
}

/// Parse `c1,c2,...` into a character vector, naming the field on error.
pub fn parse_character(s: &str) -> Result<Vec<f32>, String> {
    s.split(',')
        .map(|t| {
            let v: f32 = t
                .trim()
                .parse()
                .map_err(|_| format!("character: '{t}' is not a number (write c1,c2,...)"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("character: '{t}' is not finite"))
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    /// Progress lines name the folder a run ends in, not where it was built.
    #[test]
    fn final_paths_and_counts() {
        let p = super::final_path(Path::new(
            "out/runs/.staging-eftm.eval.without-td3.n1.s0-4711/eval.csv",
        ));
        assert_eq!(
            p,
            Path::new("out/runs/eftm.eval.without-td3.n1.s0/eval.csv")
        );
        let p = super::final_path(Path::new(
            "out/runs/.partial-e.train.eft.s2/checkpoint.json",
        ));
        assert_eq!(p, Path::new("out/runs/e.train.eft.s2/checkpoint.json"));
        // A name that only looks like one stays as it is.
        let p = super::final_path(Path::new("a/.staging-x-notapid/f"));
        assert_eq!(p, Path::new("a/.staging-x-notapid/f"));
        assert_eq!(super::count(1, "run"), "1 run");
        assert_eq!(super::count(0, "run"), "0 runs");
        assert_eq!(super::count(3, "run"), "3 runs");
    }
}
