//! Building a [`SumoEnv`] (the driving scenario's spec under the `sumo/` id, the simulation
//! started), its public accessors, and its [`Env`] implementation: the episode's calls guarded
//! (not reset, finished, broken), the observations, rewards, visibility, global state and
//! metrics read from what the last step computed.

use std::sync::Arc;

use eftb_api::{Action, AgentStatus, Env, EnvError, EnvSpec, Kinematic, Params};
use eftb_driving::env::GLOBAL_PER_VEHICLE;
use eftb_driving::{RoadView, ScenarioConfig, VehicleState, OBS_DIM};

use super::params::config;
use super::session::start;
use super::{Counters, SumoEnv, METRICS, SUMO_PREFIX};

impl SumoEnv {
    /// Build `sumo/<name>` (`name` a built-in driving scenario) with `params`, its SUMO
    /// process started; it needs a `reset` before the first step.
    pub(super) fn new(name: &str, params: &Params) -> Result<Self, EnvError> {
        let (cfg, resolved) = config(name, params)?;
        let id = format!("{SUMO_PREFIX}{name}");
        let driving = eftb_driving::DrivingEnv::new(cfg.clone(), resolved)?;
        let mut spec = driving.spec().clone();
        spec.id = id.clone();
        let sim = start(&id, &cfg)?;
        let n = cfg.agents;
        let total = cfg.n_vehicles();
        Ok(Self {
            spec: Arc::new(spec),
            road: RoadView::of(&cfg),
            cfg: Arc::new(cfg),
            sim: Some(sim),
            states: vec![None; total],
            obs: vec![0.0; n * OBS_DIM],
            comps: vec![0.0; 3 * n],
            fixed: vec![0.0; n],
            gaps_before: vec![1.0; n],
            status: vec![AgentStatus::default(); n],
            reasons: vec![None; n],
            step: 0,
            started: false,
            broken: None,
            counters: Counters::default(),
        })
    }

    /// The scenario as resolved from the parameters.
    pub fn config(&self) -> &ScenarioConfig {
        &self.cfg
    }

    /// The road as the observation sees it.
    pub fn road(&self) -> RoadView {
        self.road
    }

    /// Every vehicle's `(lane, position, speed)` as SUMO reported it after the last step
    /// (agents, then IDM, then lane-changing humans; `None` while a vehicle is out of the
    /// network). Positions are vehicle centres, as in the driving world.
    pub fn vehicle_states(&self) -> &[Option<VehicleState>] {
        &self.states
    }

    /// Why agent `agent` was terminated before the horizon, if it was (a vehicle SUMO
    /// teleported or removed, or a collision).
    pub fn termination_reason(&self, agent: usize) -> Option<&str> {
        self.reasons.get(agent).and_then(|r| r.as_deref())
    }
}

impl std::fmt::Debug for SumoEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SumoEnv")
            .field("id", &self.spec.id)
            .field("step", &self.step)
            .finish()
    }
}

impl Env for SumoEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// A fresh episode: the driving world's placement for `seed`, SUMO (re)loaded with
    /// `--seed seed mod 2^31`, the warm-up run. A SUMO that died is restarted.
    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        self.broken = None;
        self.started = false;
        match self.do_reset(seed) {
            Ok(()) => {
                self.started = true;
                Ok(())
            }
            Err(e) => Err(self.fail(e)),
        }
    }

    fn set_state(&mut self, _state: &serde_json::Value) -> Result<(), EnvError> {
        Err(EnvError::Backend(format!(
            "{}: a SUMO simulation cannot be restored from JSON (its state lives in the SUMO \
             process); use reset(seed) to start an episode and fork() to branch one",
            self.spec.id
        )))
    }

    /// A description (step, every vehicle's state, the agents' flags and reasons); not
    /// restorable (see [`Env::set_state`]).
    fn state(&self) -> serde_json::Value {
        serde_json::json!({
            "backend": "sumo",
            "id": self.spec.id,
            "step": self.step,
            "vehicles": self.states,
            "terminated": self.status.iter().map(|s| s.terminated).collect::<Vec<_>>(),
            "truncated": self.status.iter().map(|s| s.truncated).collect::<Vec<_>>(),
            "reasons": self.reasons,
        })
    }

    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        if let Some(msg) = &self.broken {
            return Err(EnvError::Backend(msg.clone()));
        }
        if !self.started {
            return Err(EnvError::NotReset);
        }
        if self.is_finished() {
            return Err(EnvError::EpisodeFinished);
        }
        self.check_actions(actions)?;
        self.do_step(actions).map_err(|e| self.fail(e))
    }

    fn observe(&self, agent: usize, out: &mut [f32]) {
        out.copy_from_slice(&self.obs[agent * OBS_DIM..(agent + 1) * OBS_DIM]);
    }

    fn reward_components(&self, agent: usize) -> &[f32] {
        &self.comps[3 * agent..3 * agent + 3]
    }

    fn fixed_reward(&self, agent: usize) -> f32 {
        self.fixed[agent]
    }

    fn status(&self, agent: usize) -> AgentStatus {
        self.status[agent]
    }

    /// The agents among the six sensed neighbours (as in the driving world).
    fn visible_agents(&self, agent: usize, out: &mut Vec<usize>) {
        out.clear();
        if let Some(nb) = self.neighbours(agent) {
            nb.ids(out);
        }
        out.retain(|&j| j < self.cfg.agents && j != agent);
    }

    fn null_action(&self, _agent: usize) -> Action {
        Action::new(vec![0.0], Some(0))
    }

    /// A second SUMO process loaded from this one's `simulation.saveState` (17 digits, random
    /// generators included): stepped with the same actions, both give the same trajectory. It
    /// costs a SUMO start (about 0.1-0.3 s). If it fails, the fork is an environment whose
    /// every call returns that error; the original is untouched.
    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.fork_env())
    }

    fn step_count(&self) -> usize {
        self.step
    }

    fn as_any(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }

    /// As the driving world's: per vehicle its lane `k / (L - 1)`, `cos` and `sin` of its ring
    /// angle and `v / v_max` (zeros for a vehicle out of the network).
    fn global_state(&self, out: &mut [f32]) {
        let lanes = self.cfg.lanes;
        let tau = 2.0 * std::f64::consts::PI / self.cfg.length;
        for (s, o) in self
            .states
            .iter()
            .zip(out.chunks_exact_mut(GLOBAL_PER_VEHICLE))
        {
            let Some(s) = s else {
                o.fill(0.0);
                continue;
            };
            o[0] = if lanes > 1 {
                s.lane as f32 / (lanes - 1) as f32
            } else {
                0.0
            };
            let (sin, cos) = (tau * s.position).sin_cos();
            o[1] = cos as f32;
            o[2] = sin as f32;
            o[3] = (s.speed / self.cfg.speed_limit) as f32;
        }
    }

    /// Since the episode started (warm-up excluded): `collisions` (colliding pairs SUMO
    /// reported; one ends the episode), `lane_changes` and `failed_lane_changes` (the agents'),
    /// `mean_speed` (the running agents' mean speed averaged over the steps) and `agents_lost`
    /// (agents whose vehicle SUMO teleported or removed).
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        let c = &self.counters;
        let mean_speed = if self.step > 0 {
            c.speed_sum / self.step as f64
        } else {
            let a: Vec<f64> = self.states[..self.cfg.agents]
                .iter()
                .flatten()
                .map(|s| s.speed)
                .collect();
            a.iter().sum::<f64>() / a.len().max(1) as f64
        };
        let values = [
            c.collisions as f64,
            c.lane_changes as f64,
            c.failed_lane_changes as f64,
            mean_speed,
            c.agents_lost as f64,
        ];
        METRICS
            .iter()
            .zip(values)
            .map(|(n, v)| (n.to_string(), v))
            .collect()
    }

    fn kinematic(&self) -> Option<&dyn Kinematic> {
        Some(self)
    }
}
