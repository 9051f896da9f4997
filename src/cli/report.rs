//! `eftb report DIR`: statistics, tables and plots of a suite folder's finished runs.

use std::path::PathBuf;

use anyhow::{bail, Result};

#[derive(clap::Args)]
pub struct Args {
    /// A suite output folder (from `eftb suite run`).
    pub dir: PathBuf,
    /// Where the report goes (default DIR/report).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write marl-eval's JSON layout (`marl_eval.json`).
    #[arg(long)]
    pub format: Option<String>,
}

pub fn run(a: Args) -> Result<()> {
    let marl = match a.format.as_deref() {
        None => false,
        Some("marl-eval") => true,
        Some(other) => bail!("--format {other}: allowed marl-eval"),
    };
    let out = a.out.unwrap_or_else(|| a.dir.join("report"));
    let dir = crate::report::build_with(&a.dir, &out, marl)?;
    println!("report: {}", dir.join("report.html").display());
    println!("        {}", dir.join("report.md").display());
    if marl {
        println!("        {}", dir.join("marl_eval.json").display());
    }
    Ok(())
}
