//! `eftb report DIR [DIR...]`: statistics, tables and plots of suite folders' finished runs.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};

/// `eftb report DIR...`: the report of one or more suite folders.
#[derive(clap::Args)]
pub struct Args {
    /// A suite output folder (from `eftb suite run`); several (e.g. one per training seed) are
    /// read as one, so that the training seed is the unit of the paired tests.
    #[arg(required = true, num_args = 1..)]
    pub dir: Vec<PathBuf>,
    /// Where the report goes (default DIR/report; required with several folders).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write marl-eval's JSON layout (`marl_eval.json`).
    #[arg(long)]
    pub format: Option<String>,
    /// Convergence criterion of inference: the first iteration with L1 at or below this
    /// (default the suite's `infer.converge_l1`, else 5e-4, the paper's).
    #[arg(long)]
    pub converge_l1: Option<f64>,
}

/// Write the report (Markdown, HTML, CSV tables) of the folders.
pub fn run(a: Args) -> Result<()> {
    let marl = match a.format.as_deref() {
        None => false,
        Some("marl-eval") => true,
        Some(other) => bail!("--format {other}: allowed marl-eval"),
    };
    let out = match (a.out, a.dir.as_slice()) {
        (Some(o), _) => o,
        (None, [one]) => one.join("report"),
        (None, _) => bail!("several suite folders: say where the report goes with --out"),
    };
    let dirs: Vec<&Path> = a.dir.iter().map(PathBuf::as_path).collect();
    let opts = crate::report::Options {
        marl,
        converge_l1: a.converge_l1,
    };
    let dir = crate::report::build_from(&dirs, &out, &opts)?;
    println!("report: {}", dir.join("report.html").display());
    println!("        {}", dir.join("report.md").display());
    if marl {
        println!("        {}", dir.join("marl_eval.json").display());
    }
    Ok(())
}
