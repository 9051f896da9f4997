//! `eftb report`: statistics over a suite folder's finished runs, written as CSVs (every number
//! in the report comes from one of them), `report.md`, a self-contained `report.html` with
//! inline SVG plots, and optionally marl-eval's JSON layout.
//!
//! The unit of every statistic is a training seed (a run): an evaluation run's score is the mean
//! return of the thinking agent (agent 0, or all agents with `thinkers = "all"`) over its
//! evaluation societies.
//!
//! One module per output: [`load`](mod@load) reads the folder into [`Data`]; [`scores`] (`scores.csv`),
//! [`tables`] (`table.csv`), [`paired`](mod@paired) (`paired.csv`), [`aggregate`] (`aggregate.csv`),
//! [`profiles`] (`profiles.csv`), [`curves`](mod@curves) (`curves.csv`), [`inference`] (`infer_l1.csv`,
//! `infer_reach.csv`), [`noise`] (`noise.csv`) and [`diversity`] (`diversity.csv`) each compute
//! their numbers, write their CSV and add their section to the document ([`doc`]); [`episode`]
//! draws one evaluation episode per experiment (`episode_<experiment>.svg`). The document
//! is written by [`markdown`] as `report.md` and by [`html`] as `report.html`; [`marl_eval`] writes
//! marl-eval's JSON.

pub mod aggregate;
pub mod curves;
pub mod diversity;
pub mod doc;
pub mod episode;
pub mod html;
pub mod inference;
pub mod load;
pub mod markdown;
pub mod marl_eval;
pub mod noise;
pub mod paired;
pub mod paper;
pub mod profiles;
pub mod scores;
pub mod svg;
pub mod tables;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

pub use aggregate::{aggregates, matrix, Aggregate};
pub use curves::{curves, CurvePoint, Curves};
pub use inference::{
    accuracy_of, converge_l1, expected_abs_uniform, l1_curves, reach, L1Curves, Reach, CONVERGE_L1,
    REACH_L1,
};
pub use load::{box_of, boxes_of, load, load_many, Curve, Data, DiversityRow, Score, Trace};
pub use noise::{noise_study, NoiseRow};
pub use paired::{paired, PairedCell, Unit};
pub use scores::identical_methods;
pub use tables::{table, Cell};

use crate::io::write_atomic;
use doc::{Block, Page};

/// Bootstrap resamples of the aggregate intervals.
pub const REPS: usize = 5000;
/// Seed of every bootstrap in the report.
pub const SEED: u64 = 0x5EED;

/// Owned strings of `v` (a CSV header).
fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// A number as a CSV cell: empty when not finite.
fn f(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// Keep first-seen order, drop repeats.
fn ordered(it: impl Iterator<Item = String>) -> Vec<String> {
    let mut seen = std::collections::BTreeSet::new();
    it.filter(|m| seen.insert(m.clone())).collect()
}

/// The experiments of the folder(s), in the plan's order.
fn experiments(data: &Data) -> Vec<String> {
    ordered(data.runs.iter().map(|r| r.experiment.clone()))
}

/// Write the report's CSVs, `report.md`, `report.html` (and with `marl_eval`,
/// `marl_eval.json`) into `out`; returns `out`.
pub fn build(dir: &Path, out: &Path) -> Result<PathBuf> {
    build_with(dir, out, false)
}

/// As [`build`], with marl-eval's JSON when `marl`.
pub fn build_with(dir: &Path, out: &Path, marl: bool) -> Result<PathBuf> {
    build_from(
        &[dir],
        out,
        &Options {
            marl,
            ..Options::default()
        },
    )
}

/// How a report is made.
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// Also write `marl_eval.json`.
    pub marl: bool,
    /// The convergence criterion (L1 at or below it) for every experiment, overriding the
    /// suite's `infer.converge_l1` (whose default is [`CONVERGE_L1`], the paper's 5e-4).
    pub converge_l1: Option<f64>,
}

/// Every output of the report, per experiment, in the order of `experiments`.
struct Outputs {
    experiments: Vec<String>,
    tables: Vec<(String, Vec<Cell>)>,
    paired: Vec<(String, Vec<PairedCell>)>,
    aggregates: Vec<(String, Vec<Aggregate>)>,
    profiles: Vec<(String, Vec<profiles::Profile>)>,
    curves: Vec<(String, Curves)>,
    eval_curves: Vec<(String, Curves)>,
    l1: Vec<(String, L1Curves)>,
    reach: Vec<(String, Vec<Reach>)>,
    noise: Vec<(String, Vec<NoiseRow>)>,
}

impl Outputs {
    fn of(data: &Data) -> Self {
        let experiments = experiments(data);
        Outputs {
            tables: per_experiment(&experiments, data, table),
            paired: per_experiment(&experiments, data, paired),
            aggregates: per_experiment(&experiments, data, aggregates),
            profiles: per_experiment(&experiments, data, profiles::profiles),
            curves: per_experiment(&experiments, data, curves),
            eval_curves: per_experiment(&experiments, data, curves::eval_curves),
            l1: per_experiment(&experiments, data, l1_curves),
            reach: per_experiment(&experiments, data, reach),
            noise: per_experiment(&experiments, data, noise_study),
            experiments,
        }
    }

    /// Every CSV of the report into `out`.
    fn write_csvs(&self, data: &Data, out: &Path) -> Result<()> {
        scores::write_csv(&out.join("scores.csv"), data)?;
        tables::write_csv(&out.join("table.csv"), data, &self.tables)?;
        paired::write_csv(&out.join("paired.csv"), data, &self.paired)?;
        aggregate::write_csv(&out.join("aggregate.csv"), data, &self.aggregates)?;
        profiles::write_csv(&out.join("profiles.csv"), &self.profiles)?;
        curves::write_csv(&out.join("curves.csv"), &self.curves)?;
        // Only where some training run evaluated during training (`train.eval_every`); a file
        // left by an earlier report of the folder is removed, not left stale.
        let eval_path = out.join("eval_curves.csv");
        if self.eval_curves.iter().any(|(_, c)| !c.is_empty()) {
            curves::write_csv(&eval_path, &self.eval_curves)?;
        } else if eval_path.is_file() {
            std::fs::remove_file(&eval_path)
                .with_context(|| format!("removing the stale {}", eval_path.display()))?;
        }
        inference::write_l1_csv(&out.join("infer_l1.csv"), &self.l1)?;
        inference::write_reach_csv(&out.join("infer_reach.csv"), &self.reach)?;
        noise::write_csv(&out.join("noise.csv"), &self.noise)?;
        diversity::write_csv(&out.join("diversity.csv"), &data.diversity)?;
        let beside: Vec<(String, Vec<paper::Beside>)> = self
            .tables
            .iter()
            .map(|(e, cells)| (e.clone(), paper::beside(data, e, cells)))
            .collect();
        paper::write_csv(&out.join("paper.csv"), &beside)
    }

    /// The section of the `i`-th experiment; its episode's animation is written into `out`.
    fn page(&self, data: &Data, i: usize, out: &Path) -> Result<Page> {
        let e = &self.experiments[i];
        let env = data
            .runs
            .iter()
            .find(|r| &r.experiment == e)
            .map_or(String::new(), |r| r.env.clone());
        let reference = data.reference.get(e).cloned().unwrap_or_default();
        let mut page = Page::default();
        page.blocks
            .push(Block::Heading(2, format!("{e} (`{env}`)")));
        let cells = &self.tables[i].1;
        tables::section(&mut page, data, e, &reference, cells);
        paper::section(&mut page, e, &paper::beside(data, e, cells));
        if !cells.is_empty() {
            let ns = tables::levels(cells);
            paired::section(&mut page, &reference, &ns, &self.paired[i].1);
        }
        aggregate::section(&mut page, e, &reference, &self.aggregates[i].1);
        profiles::section(&mut page, e, &self.profiles[i].1);
        curves::section(&mut page, e, &self.curves[i].1, &self.eval_curves[i].1);
        let thr = converge_l1(data, e);
        inference::section(&mut page, e, &self.l1[i].1, &self.reach[i].1, thr);
        noise::section(&mut page, e, &self.noise[i].1);
        let div: Vec<&DiversityRow> = data
            .diversity
            .iter()
            .filter(|d| &d.experiment == e)
            .collect();
        diversity::section(&mut page, &div);
        episode::section(&mut page, out, e, episode::episode(data, e, cells))?;
        Ok(page)
    }
}

/// `g` of each experiment.
fn per_experiment<T>(
    experiments: &[String],
    data: &Data,
    g: impl Fn(&Data, &str) -> T,
) -> Vec<(String, T)> {
    experiments
        .iter()
        .map(|e| (e.clone(), g(data, e)))
        .collect()
}

/// The report's opening: the suite, what was read, how to read the cells, and what was left
/// out.
fn header(data: &Data) -> Vec<Block> {
    let runs_dirs = data
        .dirs
        .iter()
        .map(|d| format!("`{}`", d.join("runs").display()))
        .collect::<Vec<_>>()
        .join(", ");
    let mut blocks = vec![
        Block::Heading(1, format!("Suite `{}`", data.suite)),
        Block::Para(format!(
            "{} of {} runs finished ({}). Every number below is in a CSV of this folder: \
             `scores.csv` (one row per evaluation run), `table.csv`, `paired.csv`, \
             `aggregate.csv`, `profiles.csv`, `curves.csv`, `infer_l1.csv`, `infer_reach.csv`, \
             `noise.csv`.",
            data.done,
            data.runs.len(),
            runs_dirs
        )),
        Block::Para(
            "Scores: the thinking agent's return (agent 0 unless `thinkers = \"all\"`), averaged \
             over the evaluation societies of a run; statistics are over training seeds. Cells: \
             mean ± 95% Student-t half-width; **bold** the best mean per n; † a Welch t-test \
             against the reference method significant at 5% after Holm's correction across the \
             table."
                .into(),
        ),
    ];
    if let Some(n) = records_note(data) {
        blocks.push(Block::Note(n));
    }
    blocks
}

/// What the header says of runs left out as outdated and of runs whose inputs could not be
/// checked, if any.
fn records_note(data: &Data) -> Option<String> {
    let mut parts = Vec::new();
    if data.outdated > 0 {
        parts.push(format!(
            "{} run(s) are left out as outdated: their configuration or an input (a training run \
             they evaluate) changed since they ran; `eftb suite run` redoes them.",
            data.outdated
        ));
    }
    if data.legacy > 0 {
        parts.push(format!(
            "{} finished run(s) were recorded before eftb kept their inputs' fingerprints: their \
             own configuration is the plan's, but that they were made from the training runs \
             in this folder cannot be checked; `eftb suite run` redoes them with the record.",
            data.legacy
        ));
    }
    (!parts.is_empty()).then(|| parts.join(" "))
}

/// The report of one or several suite folders read as one ([`load_many`]: e.g. one folder per
/// training seed, so that the training seed becomes the unit of the paired tests).
pub fn build_from(dirs: &[&Path], out: &Path, opts: &Options) -> Result<PathBuf> {
    if let Some(c) = opts.converge_l1 {
        anyhow::ensure!(
            c.is_finite() && c > 0.0,
            "--converge-l1 {c}: allowed finite values > 0 (the paper's is 5e-4)"
        );
    }
    let mut data = load_many(dirs)?;
    if let Some(c) = opts.converge_l1 {
        for e in experiments(&data) {
            data.converge_l1.insert(e, c);
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let outputs = Outputs::of(&data);
    outputs.write_csvs(&data, out)?;
    let mut blocks = header(&data);
    for i in 0..outputs.experiments.len() {
        blocks.extend(outputs.page(&data, i, out)?.into_blocks());
    }
    let md = markdown::render(&blocks);
    let html = html::render(&format!("Suite {}", data.suite), &blocks);
    write_atomic(&out.join("report.md"), |w| Ok(w.write_all(md.as_bytes())?))?;
    write_atomic(&out.join("report.html"), |w| {
        Ok(w.write_all(html.as_bytes())?)
    })?;
    if opts.marl {
        let json = marl_eval::to_json(&data);
        let text = serde_json::to_string_pretty(&json)?;
        write_atomic(&out.join("marl_eval.json"), |w| {
            Ok(w.write_all(text.as_bytes())?)
        })?;
    }
    Ok(out.to_path_buf())
}

/// Scores and data for the modules' unit tests.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::{Data, Score};
    use crate::stats;

    /// A score of experiment `e` at n = 1, noise 0.
    pub fn score(method: &str, seed: u64, per_seed: Vec<f64>) -> Score {
        Score {
            experiment: "e".into(),
            env: "toy/line".into(),
            method: method.into(),
            n: 1,
            noise: 0.0,
            seed,
            focal: stats::mean(&per_seed),
            all: 0.0,
            per_seed,
            run: format!("{method}.s{seed}"),
            frames: 0,
        }
    }

    /// The data of `scores`, with `without` the reference of experiment `e`.
    pub fn data(scores: Vec<Score>) -> Data {
        let mut d = Data {
            scores,
            ..Data::default()
        };
        d.reference.insert("e".into(), "without".into());
        d
    }
}
