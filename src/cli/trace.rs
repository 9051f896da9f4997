//! `eftb rollout ... --trace FILE.csv`: per-step trace rows of an environment that writes them
//! (the `trace` capability; the driving world writes one row per vehicle).

use std::path::Path;

use anyhow::{bail, Context, Result};
use eftb_api::{EnvError, Params};

use crate::io::write_atomic;
use crate::rollout::{run_episode_observed, RolloutConfig};

/// Replay the episodes with `seeds` (in order) of environment `id` under `cfg`'s policy and write
/// the environment's trace rows for every step (0 = right after reset) to `path`, under its
/// trace header (the driving world writes one row per vehicle). Episodes are deterministic
/// in their seed, so these are the rollout's own episodes. An environment without the trace
/// capability is refused before anything is written.
pub fn write_trace(
    id: &str,
    params: &Params,
    cfg: &RolloutConfig,
    seeds: &[u64],
    path: &Path,
) -> Result<()> {
    let mut env = crate::registry::make(id, params)?;
    let header = match env.trace() {
        Some(t) => t.trace_header(),
        None => bail!(
            "--trace: '{id}' writes no traces (the trace capability; the driving scenarios \
             have it)"
        ),
    };
    write_atomic(path, |w| {
        writeln!(w, "{header}")?;
        for &seed in seeds {
            let mut io_err = None;
            run_episode_observed(
                env.as_mut(),
                cfg.policy,
                seed,
                cfg.character.as_deref(),
                &mut |e| {
                    let trace = e.trace().ok_or_else(|| {
                        EnvError::Backend(format!("{id}: the trace capability went away"))
                    })?;
                    trace.write_trace(e.step_count(), &mut *w).map_err(|err| {
                        let msg = err.to_string();
                        io_err = Some(err);
                        EnvError::Backend(msg)
                    })
                },
            )
            .with_context(|| format!("replaying episode with seed {seed}"))?;
            if let Some(e) = io_err {
                return Err(e.into());
            }
        }
        w.flush()?;
        Ok(())
    })
    .with_context(|| format!("writing trace {}", path.display()))
}

/// [`write_trace`] under its earlier name (the driving world was the only backend with traces).
pub fn write_driving_trace(
    id: &str,
    params: &Params,
    cfg: &RolloutConfig,
    seeds: &[u64],
    path: &Path,
) -> Result<()> {
    write_trace(id, params, cfg, seeds, path)
}
