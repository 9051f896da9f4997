//! `eftb suite merge`: join shard folders of one suite into one folder.

use std::path::Path;

use anyhow::{bail, Context, Result};

use super::runner::{self, load_plan, runs_dir, state_on_disk, Entry, State};

/// Copy every finished run of `sources` into `out` (which may be one of them), refusing
/// folders of different suites and two finished copies of one run that differ.
pub fn merge(sources: &[&Path], out: &Path) -> Result<Vec<Entry>> {
    if sources.is_empty() {
        bail!("suite merge: give at least one shard folder");
    }
    let mut plan = None;
    for s in sources {
        let p = load_plan(s)?
            .with_context(|| format!("{}: no plan.json (not a suite folder)", s.display()))?;
        match &plan {
            None => plan = Some(p),
            Some(q) => {
                let diff = runner::plan_diff(&q.runs, &p.runs);
                if !diff.is_empty() {
                    bail!(
                        "{} is a different suite from {} ({} runs differ, e.g. {})",
                        s.display(),
                        sources[0].display(),
                        diff.len(),
                        diff[0]
                    );
                }
            }
        }
    }
    let plan = plan.expect("at least one source");
    let fps = super::plan::fingerprints(&plan.runs);
    runner::check_writable(out)?;
    let dest_runs = runs_dir(out);
    std::fs::create_dir_all(&dest_runs)?;
    for run in &plan.runs {
        let dest = dest_runs.join(&run.id);
        let already = state_on_disk(out, run, &fps).0 == State::Done;
        for s in sources {
            if state_on_disk(s, run, &fps).0 != State::Done {
                continue;
            }
            let src = runs_dir(s).join(&run.id);
            if src == dest {
                continue;
            }
            if already || state_on_disk(out, run, &fps).0 == State::Done {
                for f in super::plan::outputs(&run.job) {
                    let a = std::fs::read(src.join(f))?;
                    let b = std::fs::read(dest.join(f))?;
                    if a != b {
                        bail!(
                            "run {} is finished in two folders with different {f}: {} and {}",
                            run.id,
                            src.display(),
                            dest.display()
                        );
                    }
                }
                continue;
            }
            // Copy into a staging folder, then rename into place.
            let stage = super::records::staging_dir(&dest_runs, &run.id);
            let _ = std::fs::remove_dir_all(&stage);
            copy_dir(&src, &stage)?;
            if dest.exists() {
                std::fs::remove_dir_all(&dest)?;
            }
            std::fs::rename(&stage, &dest)
                .with_context(|| format!("moving {} into place", run.id))?;
        }
    }
    let text = serde_json::to_string_pretty(&plan)?;
    crate::io::write_atomic(
        &out.join("plan.json"),
        |w| Ok(w.write_all(text.as_bytes())?),
    )?;
    if let Some(suite_toml) = sources
        .iter()
        .map(|s| s.join("suite.toml"))
        .find(|p| p.is_file())
    {
        let t = std::fs::read(&suite_toml)?;
        if suite_toml != out.join("suite.toml") {
            crate::io::write_atomic(&out.join("suite.toml"), |w| Ok(w.write_all(&t)?))?;
        }
    }
    let entries: Vec<Entry> = plan
        .runs
        .iter()
        .map(|r| {
            let (state, wall, error) = state_on_disk(out, r, &fps);
            Entry {
                id: r.id.clone(),
                kind: r.kind().to_string(),
                experiment: r.experiment.clone(),
                seed: r.seed,
                state,
                deps: r.deps.clone(),
                cost: r.cost,
                wall_s: wall,
                error,
            }
        })
        .collect();
    runner::write_manifest(out, &entries)?;
    Ok(entries)
}

fn copy_dir(src: &Path, dst: &Path) -> Result<()> {
    std::fs::create_dir_all(dst)?;
    for e in std::fs::read_dir(src)? {
        let e = e?;
        let to = dst.join(e.file_name());
        if e.file_type()?.is_dir() {
            copy_dir(&e.path(), &to)?;
        } else {
            std::fs::copy(e.path(), &to)
                .with_context(|| format!("copying {}", e.path().display()))?;
        }
    }
    Ok(())
}
