//! One run of each kind, in process: training, evaluation, inference and a diversity study.
//! The command line's `eftb train|eval|infer|diversity` ([`crate::cli`]) and a suite's runs
//! ([`crate::suite::job`]) both call these; they call neither.
//!
//! Beside them, what every command shares: the bounds of the counts on the command line, the
//! progress bars, the names of a suite's staging folders that progress lines hide.

pub mod diversity;
pub mod eval;
pub mod infer;
pub mod train;

use indicatif::{ProgressBar, ProgressStyle};

/// The prefix of the folder a run is built in before it is renamed to `runs/<id>/`
/// (`.staging-<id>-<pid>`).
pub const STAGING_PREFIX: &str = ".staging-";

/// The prefix of the folder a checkpointing training run is built in (`.partial-<id>`), which
/// survives an interruption.
pub const PARTIAL_PREFIX: &str = ".partial-";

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
            if let Some(rest) = s.strip_prefix(STAGING_PREFIX) {
                match rest.rsplit_once('-') {
                    Some((id, pid)) if pid.chars().all(|ch| ch.is_ascii_digit()) => id.to_string(),
                    _ => s.into_owned(),
                }
            } else if let Some(id) = s.strip_prefix(PARTIAL_PREFIX) {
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
