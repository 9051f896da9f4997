//! `eftb rollout ... --trace FILE.csv`: per-step, per-vehicle traces of the driving world.

use std::path::Path;

use anyhow::{bail, Context, Result};
use eftb_api::{EnvError, Params};
use eftb_driving::{DrivingEnv, TraceWriter};

use crate::io::write_atomic;
use crate::rollout::{run_episode_observed, RolloutConfig};

/// Replay the episodes with `seeds` (in order) of driving environment `id` under `cfg`'s policy
/// and write one row per step (0 = right after reset) and vehicle to `path`
/// (header [`eftb_driving::TRACE_HEADER`]). Episodes are deterministic in their seed, so these
/// are the rollout's own episodes.
pub fn write_driving_trace(
    id: &str,
    params: &Params,
    cfg: &RolloutConfig,
    seeds: &[u64],
    path: &Path,
) -> Result<()> {
    if !id.starts_with("driving/") {
        bail!("--trace is for driving environments (driving/...), not '{id}'");
    }
    let mut env: DrivingEnv = eftb_driving::build(id, params)?;
    write_atomic(path, |w| {
        let mut tw = TraceWriter::new(w)?;
        for &seed in seeds {
            let mut io_err = None;
            run_episode_observed(
                &mut env,
                cfg.policy,
                seed,
                cfg.character.as_deref(),
                &mut |e: &dyn eftb_api::Env| {
                    let d = e
                        .as_any()
                        .and_then(|a| a.downcast_ref::<DrivingEnv>())
                        .ok_or_else(|| EnvError::Backend("not a driving world".into()))?;
                    let world = d.world().ok_or(EnvError::NotReset)?;
                    tw.write_world(world, e.step_count()).map_err(|err| {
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
        tw.finish()?;
        Ok(())
    })
    .with_context(|| format!("writing trace {}", path.display()))
}
