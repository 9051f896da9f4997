//! [`DrivingEnv`]: the ring road as a backend of the MA-POMDP contract.

use std::sync::Arc;

use eftb_api::{
    Action, ActionSpace, AgentSpec, AgentStatus, BoxSpace, DiscreteSpace, Env, EnvError, EnvSpec,
};
use serde::{Deserialize, Serialize};

use crate::config::{RewardForm, ScenarioConfig};
use crate::observation::{write_observation, Neighbours, LEFT, OBS_DIM, RIGHT, SAME};
use crate::road::{RoadView, VehicleState};
use crate::world::{Command, Vehicle, World, WorldSnapshot};

/// Names of the reward components of the paper's form, in order (the `eftm` form's are
/// [`ScenarioConfig::component_names`]).
pub const COMPONENTS: [&str; 3] = ["R1", "R2", "R3"];

/// The three reward components of Appendix G for one agent and one step `t -> t+1`.
///
/// * `R1 = 1 - |v_{t+1} - v*| / v*`.
/// * `R2 = max(floor, min(0, 1 - (s* / dp_fS)^2))` with
///   `s* = s0 + max(0, v_fS (t* + dv_fS / (2 sqrt(|A_min A_max|))))`, where `dp_fS` is the
///   bumper-to-bumper gap (m) to the follower in the same lane at `t+1`, `v_fS` its speed and
///   `dv_fS = v_fS - v` its approach rate (IDM's convention seen from the follower). No
///   follower: 0; a gap at or below 0: the floor.
/// * `R3 = |a^d| dp_lS,t min(0, dp_lS,t+1 - dp_lS,t)`, with `dp_lS` the *normalised* gap to the
///   leader in the same lane (the observation's value, gap / ring length, 1 when there is none)
///   and `|a^d|` 1 when a lane change was executed on this step (a refused or ignored command
///   counts 0).
pub fn reward_components(
    cfg: &ScenarioConfig,
    target_speed: f64,
    ego_after: &VehicleState,
    after: &Neighbours,
    leader_gap_before: f64,
    lane_changed: bool,
) -> [f32; 3] {
    let r1 = 1.0 - (ego_after.speed - target_speed).abs() / target_speed;
    let r2 = r2(cfg, ego_after, after);
    let r3 = if lane_changed {
        let after_gap = normalised_leader_gap(cfg, after);
        leader_gap_before * (after_gap - leader_gap_before).min(0.0)
    } else {
        0.0
    };
    [r1 as f32, r2 as f32, r3 as f32]
}

/// `R2` of Appendix G (both forms): the IDM desired gap toward the follower in the same lane.
fn r2(cfg: &ScenarioConfig, ego_after: &VehicleState, after: &Neighbours) -> f64 {
    let rc = &cfg.reward;
    match after.follower[SAME] {
        None => 0.0,
        Some(f) if f.gap <= 0.0 => rc.r2_floor,
        Some(f) => {
            let dv = f.speed - ego_after.speed;
            let s_star =
                rc.s0 + (f.speed * (rc.t_star + dv / (2.0 * (rc.a * rc.b).sqrt()))).max(0.0);
            (1.0 - (s_star / f.gap).powi(2)).min(0.0).max(rc.r2_floor)
        }
    }
}

/// The reward components of the authors' code (`eftm` form) for one agent and one step, written
/// into `out` (`m + 2` values for `m` target speeds). File and lines:
/// DongsuLeeTech/flow, `flow/flow/envs/multiagent/ring/MADLC_Des_Ring.py`, `compute_reward`.
///
/// * `R1@v_k = 1 - |v_{t+1} - v_k| / v_k` for every `v_k` in `target_speed_values`, and 0 at
///   standstill (lines 127-150: the term is skipped when the speed is 0). The character weights
///   exactly one of them by `c1` (the agent's `v*`), so `c1 R1(v*)` is `c . components`.
/// * `R2`: as in the paper's form (lines 174-200: `s* = s0 + max(0, v_f T + v_f (v_f - v) /
///   (2 sqrt(a b)))`, `max(-5, min(0, 1 - (s*/gap)^2))`, `T = a = b = 1`, `s0 = 2`).
/// * `R3`, only on a step whose lane change was executed (lines 154-172): with `h_prev` and
///   `h_cur` the headways to the leaders in the previous and the new lane after the step, as
///   a fraction of the ring (centre to centre, `(x_leader - x) mod L / L`), `R3 = -130 h_prev
///   (h_prev - h_cur)` when `h_prev > h_cur`, else 0 (a lane with no sensed leader counts 1).
///   The paper's text has no factor 130 and takes `h_prev` before the step.
pub fn eftm_components(
    cfg: &ScenarioConfig,
    ego_after: &VehicleState,
    after: &Neighbours,
    lane_change: i32,
    out: &mut [f32],
) {
    let m = cfg.target_speed_values.len();
    let v = ego_after.speed;
    for (o, &vs) in out[..m].iter_mut().zip(&cfg.target_speed_values) {
        *o = if v > 0.0 {
            (1.0 - (v - vs).abs() / vs) as f32
        } else {
            0.0
        };
    }
    out[m] = r2(cfg, ego_after, after) as f32;
    out[m + 1] = if lane_change != 0 {
        // The lane the vehicle came from is now on the other side: a change to the left (+1)
        // leaves the old lane on the right.
        let prev = if lane_change > 0 { RIGHT } else { LEFT };
        let headway = |slot: usize| {
            after.leader[slot].map_or(1.0, |l| (l.gap + cfg.vehicle_length) / cfg.length)
        };
        let (h_prev, h_cur) = (headway(prev), headway(SAME));
        if h_prev > h_cur {
            (-cfg.reward.eftm_r3_scale * h_prev * (h_prev - h_cur)) as f32
        } else {
            0.0
        }
    } else {
        0.0
    };
}

/// `dp_lS` as the observation has it: gap / ring length, 1 when no leader is sensed.
pub fn normalised_leader_gap(cfg: &ScenarioConfig, nb: &Neighbours) -> f64 {
    nb.leader[SAME].map_or(1.0, |l| l.gap / cfg.length)
}

/// Values per vehicle in [`DrivingEnv`]'s global state.
pub const GLOBAL_PER_VEHICLE: usize = 4;

/// The names of [`eftb_api::Env::episode_metrics`], in order.
pub const METRICS: [&str; 5] = [
    "collisions",
    "safety_interventions",
    "lane_changes",
    "failed_lane_changes",
    "mean_speed",
];

/// What the episode metrics count, since the episode started (warm-up excluded).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
struct Counters {
    /// Touching vehicle pairs, summed over the steps taken.
    collisions: u64,
    /// The agents' safety-layer interventions.
    interventions: u64,
    /// The agents' executed lane changes.
    lane_changes: u64,
    /// The agents' refused lane-change requests.
    failed_lane_changes: u64,
    /// The agents' mean speed after each step, summed over the steps.
    speed_sum: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct EnvState {
    world: WorldSnapshot,
    step: usize,
    terminated: bool,
    components: Vec<f32>,
    fixed: Vec<f32>,
    /// Episode metric counters (absent in states written before they existed: zeros).
    #[serde(default)]
    counters: Counters,
}

/// The driving world behind the contract. Agent `i` is vehicle `i`; humans follow.
#[derive(Clone)]
pub struct DrivingEnv {
    spec: Arc<EnvSpec>,
    cfg: Arc<ScenarioConfig>,
    world: Option<World>,
    step: usize,
    terminated: bool,
    components: Vec<f32>,
    fixed: Vec<f32>,
    commands: Vec<Command>,
    gaps_before: Vec<f64>,
    counters: Counters,
}

impl DrivingEnv {
    /// An environment for a validated scenario; `params` are recorded in the spec.
    pub fn new(cfg: ScenarioConfig, params: Vec<(String, String)>) -> Result<Self, EnvError> {
        cfg.validate()?;
        if cfg.agents == 0 {
            return Err(EnvError::InvalidParameter {
                name: "agents".into(),
                value: "0".into(),
                allowed: "at least 1 policy-driven agent (humans are not agents)".into(),
            });
        }
        let (a_lo, a_hi) = cfg.agent_accel_bounds();
        let agents = (0..cfg.agents)
            .map(|i| {
                AgentSpec::new(
                    format!("veh_{i}"),
                    "agent",
                    obs_space(),
                    ActionSpace::hybrid(
                        BoxSpace::uniform(1, a_lo as f32, a_hi as f32),
                        DiscreteSpace::symmetric(1),
                    ),
                    cfg.default_character.clone(),
                )
            })
            .collect();
        let spec = EnvSpec::new(
            format!("driving/{}", cfg.name),
            agents,
            cfg.component_names(),
            cfg.horizon,
            cfg.gamma,
        )
        .with_fixed_reward("r_fail")
        .with_params(params)
        .with_global_state_dim(GLOBAL_PER_VEHICLE * cfg.n_vehicles());
        let n = cfg.agents;
        Ok(Self {
            spec: Arc::new(spec),
            world: None,
            step: 0,
            terminated: false,
            components: vec![0.0; cfg.n_components() * n],
            fixed: vec![0.0; n],
            commands: vec![Command::default(); n],
            gaps_before: vec![1.0; n],
            counters: Counters::default(),
            cfg: Arc::new(cfg),
        })
    }

    /// The resolved scenario (the built-in or file scenario with `--param` overrides applied).
    pub fn config(&self) -> &ScenarioConfig {
        &self.cfg
    }

    /// The world (after a reset).
    pub fn world(&self) -> Option<&World> {
        self.world.as_ref()
    }

    fn w(&self) -> &World {
        self.world
            .as_ref()
            .expect("DrivingEnv used before reset or set_state")
    }

    /// The road as the observation sees it.
    pub fn road(&self) -> RoadView {
        RoadView::of(&self.cfg)
    }

    /// Every vehicle's `(lane, position, speed)` (agents first, then IDM, then lane-changing
    /// humans), for the EFT agent's kinematic `D`.
    pub fn vehicle_states(&self) -> Vec<VehicleState> {
        self.w().vehicle_states()
    }

    /// Every vehicle's full state.
    pub fn vehicles(&self) -> &[Vehicle] {
        self.w().vehicles()
    }

    /// Every touching pair by rapier's full collision pipeline, an independent cross-check of
    /// the step's own contact test (which the trace's `collision` column reports).
    pub fn rapier_contacts(&mut self) -> Vec<(usize, usize)> {
        self.world
            .as_mut()
            .map_or(Vec::new(), World::rapier_contacts)
    }

    /// Safety-layer interventions of agent `agent` since reset.
    pub fn interventions(&self, agent: usize) -> u64 {
        self.w().vehicles()[agent].interventions
    }

    /// Target speed `v*` of agent `agent`.
    pub fn target_speed(&self, agent: usize) -> f64 {
        self.cfg.target_speed_of(agent)
    }

    /// The neighbours agent `agent` senses now.
    pub fn neighbours(&self, agent: usize) -> Neighbours {
        self.w().neighbours(agent)
    }

    fn refresh_gaps(&mut self) {
        let world = self.world.as_ref().expect("reset");
        for i in 0..self.cfg.agents {
            self.gaps_before[i] = normalised_leader_gap(&self.cfg, &world.neighbours(i));
        }
    }

    /// Count this step's collisions, interventions, lane changes and the agents' mean speed.
    fn count_step(&mut self) {
        let world = self.world.as_ref().expect("reset");
        let c = &mut self.counters;
        c.collisions += world.touching().len() as u64;
        let agents = &world.vehicles()[..self.cfg.agents];
        let mut speed = 0.0;
        for v in agents {
            c.interventions += u64::from(v.intervened);
            c.lane_changes += u64::from(v.lane_change != 0);
            c.failed_lane_changes += u64::from(v.lane_change_failed);
            speed += v.speed;
        }
        c.speed_sum += speed / agents.len() as f64;
    }

    /// Whether agent `agent`'s lane-change command of the last step failed as the reward form
    /// charges `r_fail` for it: in the `paper` form a change the world refused; in the `eftm`
    /// form (the authors' penalty, lines 204-220) a command other than 0 that did not change the
    /// lane, refused or ignored alike. `false` before a reset.
    pub(crate) fn change_failed(&self, agent: usize) -> bool {
        let Some(v) = self.world.as_ref().and_then(|w| w.vehicles().get(agent)) else {
            return false;
        };
        match self.cfg.reward_form {
            RewardForm::Paper => v.lane_change_failed,
            RewardForm::Eftm => {
                self.commands.get(agent).is_some_and(|c| c.lane_change != 0) && v.lane_change == 0
            }
        }
    }

    fn finish_step_rewards(&mut self) {
        let world = self.world.as_ref().expect("reset");
        for i in 0..self.cfg.agents {
            let v = &world.vehicles()[i];
            let nb = world.neighbours(i);
            let failed = self.change_failed(i);
            let k = self.cfg.n_components();
            let out = &mut self.components[k * i..k * (i + 1)];
            match self.cfg.reward_form {
                RewardForm::Paper => {
                    let c = reward_components(
                        &self.cfg,
                        self.cfg.target_speed_of(i),
                        &v.state(),
                        &nb,
                        self.gaps_before[i],
                        v.lane_change != 0,
                    );
                    out.copy_from_slice(&c);
                }
                RewardForm::Eftm => {
                    eftm_components(&self.cfg, &v.state(), &nb, v.lane_change, out);
                }
            }
            self.gaps_before[i] = normalised_leader_gap(&self.cfg, &nb);
            self.fixed[i] = if failed {
                self.cfg.reward.r_fail as f32
            } else {
                0.0
            };
        }
    }
}

impl std::fmt::Debug for DrivingEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DrivingEnv")
            .field("id", &self.spec.id)
            .field("step", &self.step)
            .finish()
    }
}

/// Own speed and lane index in `[0, 1]`; relative speeds and gaps in `[-1, 1]` (a gap is
/// slightly negative for a vehicle alongside in a next lane).
fn obs_space() -> BoxSpace {
    let mut low = vec![-1.0f32; OBS_DIM];
    low[0] = 0.0;
    low[13] = 0.0;
    BoxSpace::new(low, vec![1.0f32; OBS_DIM])
}

impl Env for DrivingEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        let mut world = World::new(Arc::clone(&self.cfg), seed);
        for _ in 0..self.cfg.warmup_steps {
            world.step(None);
        }
        self.world = Some(world);
        self.step = 0;
        self.terminated = false;
        self.components.fill(0.0);
        self.fixed.fill(0.0);
        self.counters = Counters::default();
        self.refresh_gaps();
        Ok(())
    }

    fn set_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s: EnvState = serde_json::from_value(state.clone())
            .map_err(|e| EnvError::state("state", e.to_string()))?;
        let n = self.cfg.agents;
        let k = self.cfg.n_components();
        if s.components.len() != k * n || s.fixed.len() != n {
            return Err(EnvError::state(
                "components/fixed",
                format!("need {} and {n} values", k * n),
            ));
        }
        if s.step > self.cfg.horizon {
            return Err(EnvError::state(
                "step",
                format!("{} is past the horizon {}", s.step, self.cfg.horizon),
            ));
        }
        let world = World::from_snapshot(Arc::clone(&self.cfg), s.world)
            .map_err(|e| EnvError::state("world.vehicles", e))?;
        self.world = Some(world);
        self.step = s.step;
        self.terminated = s.terminated;
        self.components = s.components;
        self.fixed = s.fixed;
        self.counters = s.counters;
        self.refresh_gaps();
        Ok(())
    }

    fn state(&self) -> serde_json::Value {
        let s = EnvState {
            world: self.w().snapshot(),
            step: self.step,
            terminated: self.terminated,
            components: self.components.clone(),
            fixed: self.fixed.clone(),
            counters: self.counters,
        };
        serde_json::to_value(s).expect("state serialises")
    }

    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        if self.world.is_none() {
            return Err(EnvError::NotReset);
        }
        if self.is_finished() {
            return Err(EnvError::EpisodeFinished);
        }
        self.check_actions(actions)?;
        for (c, a) in self.commands.iter_mut().zip(actions) {
            c.accel = a.continuous[0] as f64;
            c.lane_change = a.discrete.unwrap_or(0);
        }
        let world = self.world.as_mut().expect("checked");
        // gaps_before holds each agent's dp_lS of the current state (set at reset/set_state and
        // by the previous step's reward pass).
        world.step(Some(&self.commands));
        if !world.touching().is_empty() {
            // A crash ends the episode for everyone (as in FLOW). With the safety layer on this
            // does not happen; the no-overlap test checks it.
            self.terminated = true;
        }
        self.step += 1;
        self.count_step();
        self.finish_step_rewards();
        Ok(())
    }

    fn observe(&self, agent: usize, out: &mut [f32]) {
        let world = self.w();
        let ego = world.vehicles()[agent].state();
        write_observation(&world.road(), &ego, &world.neighbours(agent), out);
    }

    fn reward_components(&self, agent: usize) -> &[f32] {
        let k = self.cfg.n_components();
        &self.components[k * agent..k * (agent + 1)]
    }

    fn fixed_reward(&self, agent: usize) -> f32 {
        self.fixed[agent]
    }

    fn status(&self, _agent: usize) -> AgentStatus {
        AgentStatus {
            terminated: self.terminated,
            truncated: !self.terminated && self.world.is_some() && self.step >= self.cfg.horizon,
        }
    }

    fn visible_agents(&self, agent: usize, out: &mut Vec<usize>) {
        let nb = self.w().neighbours(agent);
        nb.ids(out);
        out.retain(|&j| j < self.cfg.agents && j != agent);
    }

    fn null_action(&self, _agent: usize) -> Action {
        Action::new(vec![0.0], Some(0))
    }

    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.clone())
    }

    fn step_count(&self) -> usize {
        self.step
    }

    fn as_any(&self) -> Option<&dyn std::any::Any> {
        Some(self)
    }

    /// Every vehicle (agents, then IDM, then lane-changing humans), four values each: the lane
    /// `k / (L - 1)` (0 on a one-lane road), the position on the ring as `cos` and `sin` of
    /// `2 pi x / length` (continuous around the ring), and the speed `v / v_max`. Unlike the
    /// agents' concatenated observations it includes the humans and has no duplicates.
    fn global_state(&self, out: &mut [f32]) {
        let world = self.w();
        let lanes = self.cfg.lanes;
        let tau = 2.0 * std::f64::consts::PI / self.cfg.length;
        for (v, o) in world
            .vehicles()
            .iter()
            .zip(out.chunks_exact_mut(GLOBAL_PER_VEHICLE))
        {
            o[0] = if lanes > 1 {
                v.lane as f32 / (lanes - 1) as f32
            } else {
                0.0
            };
            let (sin, cos) = (tau * v.position).sin_cos();
            o[1] = cos as f32;
            o[2] = sin as f32;
            o[3] = (v.speed / self.cfg.speed_limit) as f32;
        }
    }

    /// Since the episode started (warm-up excluded): `collisions` (touching vehicle pairs summed
    /// over the steps; a collision ends the episode, and cannot happen with the safety layer
    /// on), `safety_interventions`, `lane_changes` and `failed_lane_changes` (the agents'), and
    /// `mean_speed` (m/s, the agents' mean speed averaged over the steps; before the first step
    /// their current mean speed).
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        let c = &self.counters;
        let mean_speed = if self.step > 0 {
            c.speed_sum / self.step as f64
        } else {
            self.world.as_ref().map_or(0.0, |w| {
                let a = &w.vehicles()[..self.cfg.agents];
                a.iter().map(|v| v.speed).sum::<f64>() / a.len() as f64
            })
        };
        let values = [
            c.collisions as f64,
            c.interventions as f64,
            c.lane_changes as f64,
            c.failed_lane_changes as f64,
            mean_speed,
        ];
        METRICS
            .iter()
            .zip(values)
            .map(|(n, v)| (n.to_string(), v))
            .collect()
    }

    fn character_space(&self) -> Option<serde_json::Value> {
        self.cfg.character_space()
    }

    fn render(&self) -> Option<&dyn eftb_api::Render> {
        Some(self)
    }

    fn trace(&self) -> Option<&dyn eftb_api::Trace> {
        Some(self)
    }

    fn kinematic(&self) -> Option<&dyn eftb_api::Kinematic> {
        Some(self)
    }

    fn behaviour(&self) -> Option<&dyn eftb_api::Behaviour> {
        Some(self)
    }
}
