//! [`Env::fork`] for SUMO: the copy is a second SUMO process that `eftb_sumo` loads from this
//! one's saved state (`simulation.saveState`), with the Rust side's states, observations,
//! rewards, statuses and counters cloned beside it.

use std::sync::Arc;

use super::SumoEnv;

#[cfg(doc)]
use eftb_api::Env;

impl SumoEnv {
    /// The fork (see [`Env::fork`] on [`SumoEnv`]): on a failed copy it has no simulation and
    /// is broken with that error, so each of its calls returns it.
    pub(super) fn fork_env(&self) -> SumoEnv {
        let copied = self.call("fork", |py, sim| sim.call_method0(py, "fork"));
        let (sim, broken) = match copied {
            Ok(s) => (Some(s), None),
            Err(e) => (None, Some(e.to_string())),
        };
        SumoEnv {
            spec: Arc::clone(&self.spec),
            cfg: Arc::clone(&self.cfg),
            road: self.road,
            sim,
            states: self.states.clone(),
            obs: self.obs.clone(),
            comps: self.comps.clone(),
            fixed: self.fixed.clone(),
            gaps_before: self.gaps_before.clone(),
            status: self.status.clone(),
            reasons: self.reasons.clone(),
            step: self.step,
            started: self.started,
            broken,
            counters: self.counters,
        }
    }
}
