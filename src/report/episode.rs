//! The report's episode: for each experiment on a backend that draws itself, one evaluation
//! episode of the best method at the largest n, drawn as `eftb render --checkpoint` draws it
//! ([`crate::render`]): the run with the lowest training seed among that cell's, its first
//! evaluation society (seed 0 of its `eval.csv`, so the panel's returns are that row's), the
//! first [`FRAMES`] states every [`every`] steps. The animated SVG is written beside the report
//! (`episode_<experiment>.svg`) and inlined in `report.html`.
//!
//! Everything is chosen from the data and seeded by the run, so the same folder gives the same
//! picture. An experiment whose environment draws nothing has no episode; one whose episode
//! cannot be drawn (a checkpoint missing from a copied folder) says why in a note.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::doc::{Block, Page};
use super::load::Data;
use super::scores::main_scores;
use super::tables::Cell;
use crate::jobs::eval::Evaluation;
use crate::suite::records::runs_dir;

/// Frames of the report's animation, at most.
pub const FRAMES: usize = 100;
/// Steps of an episode the animation covers, at most (the episode runs to its end, so the
/// returns are the evaluation's).
pub const SPAN: usize = 300;
/// Seconds per frame.
const FRAME_SECONDS: f64 = 0.1;

/// Draw every this-many steps, so that [`FRAMES`] frames cover the first [`SPAN`] steps (or the
/// whole of a shorter episode).
pub fn every(steps: usize) -> u64 {
    steps.min(SPAN).div_ceil(FRAMES).max(1) as u64
}

/// One drawn episode.
#[derive(Clone, Debug)]
pub struct Episode {
    /// The evaluation run it comes from.
    pub run: String,
    /// The method, n and training seed of that run.
    pub method: String,
    /// Its diversity level.
    pub n: u64,
    /// Its training seed.
    pub seed: u64,
    /// The animated SVG, panel beside it.
    pub svg: String,
    /// Frames drawn and the step between them.
    pub frames: usize,
    /// Steps between frames.
    pub every: u64,
    /// The panel's lines (what the caption summarises).
    pub returns: Vec<String>,
}

/// What the report shows of experiment `e`: `None` when its environment draws nothing or it
/// has no finished evaluation, else the episode or why it could not be drawn.
pub fn episode(data: &Data, e: &str, cells: &[Cell]) -> Option<Result<Episode>> {
    let top = cells.iter().map(|c| c.n).max()?;
    let best = cells.iter().find(|c| c.n == top && c.best)?;
    let score = main_scores(data, e)
        .into_iter()
        .filter(|s| s.method == best.method && s.n == top)
        .min_by_key(|s| s.seed)?;
    let run = data.runs.iter().find(|r| r.id == score.run)?;
    let params = eftb_api::parse_params(
        &run.params
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>(),
    )
    .ok()?;
    let env = crate::registry::make(&run.env, &params).ok()?;
    env.render()?;
    drop(env);
    Some(draw(data, run, score.seed, best))
}

fn draw(data: &Data, run: &crate::suite::plan::Run, seed: u64, best: &Cell) -> Result<Episode> {
    let dir: PathBuf = data
        .dirs
        .iter()
        .map(|d| runs_dir(d))
        .find(|r| r.join(&run.id).join("eval.csv").is_file())
        .with_context(|| format!("no folder holds the finished run {}", run.id))?;
    let args = crate::suite::job::eval_args(run, &dir.join(&run.id), &dir)?;
    let (eval, mut env) = Evaluation::prepare(args)
        .with_context(|| format!("preparing run {}'s evaluation", run.id))?;
    let every = every(eval.steps());
    let (frames, panel) = crate::render::draw_society(&eval, env.as_mut(), 0, every, FRAMES)?;
    let svg = panel.beside(&frames.anim.finish(FRAME_SECONDS))?;
    Ok(Episode {
        run: run.id.clone(),
        method: best.method.clone(),
        n: best.n,
        seed,
        svg,
        frames: frames.svgs.len(),
        every,
        returns: panel
            .lines
            .iter()
            .map(|(_, l)| l.clone())
            .filter(|l| l.contains("return"))
            .collect(),
    })
}

/// The file name of experiment `e`'s animation.
pub fn file_name(e: &str) -> String {
    let safe: String = e
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("episode_{safe}.svg")
}

/// Write the animation beside the report and add its block to the page.
pub fn section(page: &mut Page, out: &Path, e: &str, ep: Option<Result<Episode>>) -> Result<()> {
    match ep {
        None => {}
        Some(Err(err)) => page.note(format!(
            "No episode drawn for {e}: {}.",
            format!("{err:#}").replace('`', "'")
        )),
        Some(Ok(ep)) => {
            let file = file_name(e);
            crate::io::write_atomic(&out.join(&file), |w| Ok(w.write_all(ep.svg.as_bytes())?))?;
            page.blocks.push(Block::Figure {
                svg: ep.svg,
                caption: format!(
                    "Episode: `{}` (the best method at the largest n, **{}** at n = {}, training \
                     seed {}), its first evaluation society as `eftb render --checkpoint` draws \
                     it: {} frames, one every {} steps; {}. Animated in `report.html` and in \
                     `{file}`.",
                    ep.run,
                    ep.method,
                    ep.n,
                    ep.seed,
                    ep.frames,
                    ep.every,
                    ep.returns.join("; ")
                ),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_cover_the_first_steps_of_the_episode() {
        assert_eq!(every(25), 1);
        assert_eq!(every(100), 1);
        assert_eq!(every(3000), 3);
        assert_eq!(every(250), 3);
        assert_eq!(file_name("ring n=3/a"), "episode_ring_n_3_a.svg");
    }
}
