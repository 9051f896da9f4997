//! [`SumoEnv`]: the driving scenarios (`ring`, `ring-humans`, `ring-single`) simulated by SUMO,
//! as `sumo/ring`, `sumo/ring-humans` and `sumo/ring-single`.
//!
//! SUMO moves the vehicles; this module owns the POMDP and builds it with the driving crate's
//! code: the observation is [`eftb_driving::find_neighbours`] + [`eftb_driving::write_observation`]
//! over the vehicle states SUMO reports, the rewards are [`eftb_driving::env::reward_components`],
//! the placement at reset is the driving world's for the same seed, and the agents' warm-up is
//! IDM ([`eftb_driving::models::Idm`]). The Python half (`../sumo.py`, module `eftb_sumo`) drives
//! one SUMO process per environment through TraCI. See `envs/python/README.md` ("SUMO").
//!
//! The files, in the order a call goes through them:
//! * `params.rs`: the `--param` keys and their resolution into a [`ScenarioConfig`], with the
//!   values SUMO cannot honour refused;
//! * `network.rs`: what SUMO is asked to build (road, route length, vehicle types and kinds);
//! * `session.rs`: the TraCI session: loading `eftb_sumo`, starting the simulation, every call
//!   into it, reading the vehicle states back, and the error wording;
//! * `episode.rs`: reset with warm-up and one step (speeds and lane changes sent, rewards and
//!   observations computed, agents lost, collisions);
//! * `env.rs`: construction, the public accessors and the [`Env`] implementation;
//! * `fork.rs`: [`Env::fork`], a second SUMO process from this one's saved state;
//! * `kinematic.rs`: the one-step kinematic prediction ([`Kinematic`]) on SUMO's states.

use std::sync::Arc;

use eftb_api::{AgentStatus, Env, EnvError, EnvSpec, Params, Scenario};
use eftb_driving::{RoadView, ScenarioConfig, VehicleState};
use pyo3::prelude::*;

mod env;
mod episode;
mod fork;
mod kinematic;
mod network;
mod params;
mod session;

pub use crate::id::SUMO_PREFIX;
pub use params::param_specs;

#[cfg(doc)]
use eftb_api::Kinematic;

/// The metrics of [`Env::episode_metrics`], in order.
pub const METRICS: [&str; 5] = [
    "collisions",
    "lane_changes",
    "failed_lane_changes",
    "mean_speed",
    "agents_lost",
];

/// Counters behind [`Env::episode_metrics`] (since reset, warm-up excluded).
#[derive(Clone, Copy, Debug, Default)]
struct Counters {
    /// Colliding pairs SUMO reported (the first ends the episode).
    collisions: u64,
    /// The agents' lane changes that happened as requested.
    lane_changes: u64,
    /// Requested changes that did not happen, or were off the road.
    failed_lane_changes: u64,
    /// Over the steps, the sum of the running agents' mean speed (m/s).
    speed_sum: f64,
    /// Agents whose vehicle SUMO teleported or removed.
    agents_lost: u64,
}

/// A driving scenario simulated by SUMO. Build it with [`crate::make`] (`sumo/ring`, ...).
///
/// Every Python call happens in `reset`, `step`, `fork` and `drop`; the vehicle states are
/// copied into Rust after each, and the observations, rewards and visibility are computed here.
pub struct SumoEnv {
    /// The driving scenario's spec, under the `sumo/` id.
    spec: Arc<EnvSpec>,
    cfg: Arc<ScenarioConfig>,
    road: RoadView,
    /// The `eftb_sumo.SumoSim` (`None` only in a fork whose copy failed).
    sim: Option<Py<PyAny>>,
    /// Every vehicle's state (`None`: not in the simulation now, e.g. teleporting).
    states: Vec<Option<VehicleState>>,
    /// `[agents * OBS_DIM]`: each agent's observation (a done agent keeps its last).
    obs: Vec<f32>,
    /// `[agents * 3]`: the last step's reward components R1-R3 (zeros for a done agent).
    comps: Vec<f32>,
    /// `[agents]`: the last step's fixed reward term (`r_fail` on a failed lane change).
    fixed: Vec<f32>,
    /// `[agents]`: each agent's `dp_lS` before the step (leader gap / ring length, 1 with no
    /// leader sensed), R3's reference.
    gaps_before: Vec<f64>,
    status: Vec<AgentStatus>,
    /// Why an agent was terminated early (teleported, removed, collision).
    reasons: Vec<Option<String>>,
    /// Steps since reset (the warm-up not counted).
    step: usize,
    /// A reset succeeded (and no reset failed since).
    started: bool,
    /// The backend error that broke this environment; every call returns it until a reset.
    broken: Option<String>,
    counters: Counters,
}

/// Build `sumo/<name>` (`ring`, `ring-humans`, `ring-single`).
pub(crate) fn build(id: &str, params: &Params) -> Result<SumoEnv, EnvError> {
    let name = id.strip_prefix(SUMO_PREFIX).unwrap_or(id);
    if !eftb_driving::BUILTIN.iter().any(|(n, _)| *n == name) {
        return Err(EnvError::UnknownEnv {
            name: id.into(),
            known: eftb_driving::BUILTIN
                .iter()
                .map(|(n, _)| format!("{SUMO_PREFIX}{n}"))
                .collect::<Vec<_>>()
                .join(", "),
        });
    }
    SumoEnv::new(name, params)
}

fn make_ring(p: &Params) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(build("sumo/ring", p)?))
}

fn make_ring_humans(p: &Params) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(build("sumo/ring-humans", p)?))
}

fn make_ring_single(p: &Params) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(build("sumo/ring-single", p)?))
}

/// The SUMO scenarios, as `eftb envs` lists them.
pub fn scenarios() -> Vec<Scenario> {
    let makers: [eftb_api::MakeFn; 3] = [make_ring, make_ring_humans, make_ring_single];
    eftb_driving::BUILTIN
        .iter()
        .zip(makers)
        .map(|((name, _), make)| {
            let cfg = eftb_driving::builtin(name).expect("built-in scenario files are valid");
            Scenario {
                id: format!("{SUMO_PREFIX}{name}"),
                description: format!("{} (simulated by SUMO through TraCI)", cfg.description),
                params: param_specs(name),
                make,
            }
        })
        .collect()
}
