//! Evaluation during training (`eftb train --eval-every N`): every N training episodes, and
//! after the last, the current policy acts deterministically for `--eval-episodes` episodes on
//! an environment of its own, in the society `eftb eval --method policy` uses (the training
//! society, else the training characters, else each agent's default character). One row per
//! evaluation in `train_eval.csv`: `episode,frames,eval_episodes,mean_return,std_return`
//! (the return is the mean over agents of an episode, then the mean and sample standard
//! deviation over the evaluation episodes).
//!
//! The evaluation episodes are the same at every point (reset seeds
//! `seed::derive(seed::derive(run seed, EVAL_STREAM), j)`), so the curve moves only with the
//! policy, and training never sees them: its environment, random streams and results are those
//! of a run without `--eval-every` (`train.csv` byte for byte).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use eftb_api::Env;
use eftb_baselines::runner::{run_episode, PolicyAgent};
use eftb_baselines::Learner;

use crate::io::write_csv_atomic;
use crate::{seed, stats};

/// The stream the evaluation episodes' seeds are derived from.
const EVAL_STREAM: u64 = 0xE7A1;

/// The file name.
pub const FILE: &str = "train_eval.csv";

/// Its header.
pub const HEADER: [&str; 5] = [
    "episode",
    "frames",
    "eval_episodes",
    "mean_return",
    "std_return",
];

/// Evaluates a training run's policy every `every` episodes.
pub struct Evaluator {
    env: Box<dyn Env>,
    every: usize,
    episodes: usize,
    seed: u64,
    steps: usize,
    characters: Vec<Vec<f32>>,
    path: PathBuf,
    rows: Vec<Vec<String>>,
    /// Training episodes at the last evaluation.
    last: Option<usize>,
}

impl Evaluator {
    /// An evaluator writing `out/train_eval.csv`; on a resumed run, the rows already written
    /// at multiples of `every` up to the `resumed` episodes are kept (those after it are redone,
    /// and a final evaluation of a run now extended is dropped, as the longer run has none).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        env: Box<dyn Env>,
        every: u64,
        episodes: u64,
        seed: u64,
        steps: usize,
        characters: Vec<Vec<f32>>,
        out: &Path,
        resumed: usize,
    ) -> Result<Self> {
        let path = out.join(FILE);
        let mut rows = Vec::new();
        if resumed > 0 && path.is_file() {
            let mut r = csv::Reader::from_path(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            for rec in r.records() {
                let rec = rec.with_context(|| format!("reading {}", path.display()))?;
                let row: Vec<String> = rec.iter().map(String::from).collect();
                let at: usize = row[0]
                    .parse()
                    .with_context(|| format!("{}: episode `{}`", path.display(), row[0]))?;
                if at <= resumed && at.is_multiple_of(every as usize) {
                    rows.push(row);
                }
            }
        }
        let last = rows.last().and_then(|r| r[0].parse().ok());
        Ok(Self {
            env,
            every: every as usize,
            episodes: episodes as usize,
            seed: seed::derive(seed, EVAL_STREAM),
            steps,
            characters,
            path,
            rows,
            last,
        })
    }

    /// After training episode `episode` (0-based), `frames` frames in: evaluate when it ends a
    /// block of `every` episodes.
    pub fn after_episode(&mut self, l: &dyn Learner, episode: usize, frames: usize) -> Result<()> {
        if (episode + 1).is_multiple_of(self.every) {
            self.evaluate(l, episode + 1, frames)?;
        }
        Ok(())
    }

    /// At the end of training: evaluate the final policy unless that was just done.
    pub fn finish(&mut self, l: &dyn Learner) -> Result<()> {
        if self.last != Some(l.episodes()) {
            self.evaluate(l, l.episodes(), l.env_steps())?;
        }
        Ok(())
    }

    fn evaluate(&mut self, l: &dyn Learner, episodes_done: usize, frames: usize) -> Result<()> {
        let policy = l.policy();
        let mut agent = PolicyAgent::new(policy.as_ref());
        let mut returns = Vec::with_capacity(self.episodes);
        for j in 0..self.episodes {
            let out = run_episode(
                self.env.as_mut(),
                seed::derive(self.seed, j as u64),
                self.steps,
                &self.characters,
                &mut agent,
            )
            .with_context(|| format!("evaluating after training episode {episodes_done}"))?;
            returns.push(out.mean_return() as f64);
        }
        let sd = stats::std_dev(&returns);
        self.rows.push(vec![
            episodes_done.to_string(),
            frames.to_string(),
            self.episodes.to_string(),
            stats::mean(&returns).to_string(),
            sd.to_string(),
        ]);
        self.last = Some(episodes_done);
        let head: Vec<String> = HEADER.iter().map(|s| s.to_string()).collect();
        write_csv_atomic(&self.path, &head, self.rows.iter())
    }
}
