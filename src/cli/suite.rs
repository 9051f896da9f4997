//! `eftb suite run|merge`: run a benchmark suite (resumable, parallel, shardable) and join
//! shard folders. See `suites/README.md`.

use std::path::PathBuf;

use anyhow::{bail, Result};

use crate::suite::{self, shard, Options, Suite};

/// `eftb suite run|merge`.
#[derive(clap::Args)]
pub struct Args {
    /// Which of the two.
    #[command(subcommand)]
    pub command: Command,
}

/// The suite subcommands.
#[derive(clap::Subcommand)]
pub enum Command {
    /// Run a suite file into DIR (skips finished runs, retries failed ones), then write the report.
    Run(RunArgs),
    /// Join the folders of a suite's shards into one folder, then write the report.
    Merge(MergeArgs),
}

/// `eftb suite run FILE --out DIR`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// The suite file (TOML).
    pub file: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Parallel runs (default: the number of cores).
    #[arg(long, value_parser = super::limits::at_least_one)]
    pub jobs: Option<u64>,
    /// Run only shard i of N (0-based): whole (experiment, training seed) families, dealt
    /// round-robin.
    #[arg(long, value_parser = shard::parse_shard)]
    pub shard: Option<(usize, usize)>,
    /// List the runs, their state and estimated cost; run nothing.
    #[arg(long)]
    pub dry_run: bool,
    /// Accept a changed suite under a started folder: runs whose configuration changed are
    /// moved to DIR/stale/ and run again.
    #[arg(long)]
    pub force: bool,
    /// Do not write the report at the end.
    #[arg(long)]
    pub no_report: bool,
}

/// `eftb suite merge DIR... --out DIR`.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// Shard folders of one suite.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where the merged suite goes.
    #[arg(long)]
    pub out: PathBuf,
}

/// Run (then the report, unless sharded or `--no-report`) or merge (then the report, when every run finished); failed or blocked runs make `run` an error.
pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Run(a) => run_cmd(a),
        Command::Merge(a) => merge_cmd(a),
    }
}

fn run_cmd(a: RunArgs) -> Result<()> {
    let s = Suite::load(&a.file)?;
    let jobs = a.jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |j| j as usize,
    );
    let opts = Options {
        jobs,
        shard: a.shard,
        dry_run: a.dry_run,
        force: a.force,
        quiet: false,
    };
    let o = suite::run_suite(&s, &a.out, &opts)?;
    if a.dry_run {
        return Ok(());
    }
    println!(
        "suite {} | {} done ({} already finished, {} now), {} failed, {} blocked | manifest {}",
        s.name(),
        super::count(o.done, "run"),
        o.skipped,
        super::count(o.ran, "run"),
        o.failed,
        o.blocked,
        a.out.join("manifest.csv").display()
    );
    if a.shard.is_none() && !a.no_report {
        let dir = crate::report::build(&a.out, &a.out.join("report"))?;
        println!("report: {}", dir.join("report.html").display());
    }
    if o.failed + o.blocked > 0 {
        bail!(
            "{} failed and {} were blocked by them (errors in {}); run the same command again to retry them",
            super::count(o.failed, "run"),
            o.blocked,
            a.out.join("manifest.csv").display()
        );
    }
    Ok(())
}

fn merge_cmd(a: MergeArgs) -> Result<()> {
    let dirs: Vec<&std::path::Path> = a.dirs.iter().map(PathBuf::as_path).collect();
    let entries = suite::merge::merge(&dirs, &a.out)?;
    let done = entries
        .iter()
        .filter(|e| e.state == suite::State::Done)
        .count();
    println!(
        "merged {} folders into {}: {done}/{} runs finished",
        dirs.len(),
        a.out.display(),
        entries.len()
    );
    if done == entries.len() {
        let dir = crate::report::build(&a.out, &a.out.join("report"))?;
        println!("report: {}", dir.join("report.html").display());
    }
    Ok(())
}
