//! [`SumoEnv`]: the driving scenarios (`ring`, `ring-humans`, `ring-single`) simulated by SUMO,
//! as `sumo/ring`, `sumo/ring-humans` and `sumo/ring-single`.
//!
//! SUMO moves the vehicles; this file owns the POMDP and builds it with the driving crate's code:
//! the observation is [`eftb_driving::find_neighbours`] + [`eftb_driving::write_observation`] over
//! the vehicle states SUMO reports, the rewards are [`eftb_driving::env::reward_components`], the
//! placement at reset is the driving world's for the same seed, and the agents' warm-up is IDM
//! ([`eftb_driving::models::Idm`]). The Python half (`sumo.py`, module `eftb_sumo`) drives one
//! SUMO process per environment through TraCI. See `envs/python/README.md` ("SUMO").

use std::ffi::CString;
use std::sync::{Arc, OnceLock};

use eftb_api::{
    Action, AgentStatus, Env, EnvError, EnvSpec, Kinematic, ParamSpec, Params, Scenario,
};
use eftb_driving::env::{normalised_leader_gap, reward_components, GLOBAL_PER_VEHICLE};
use eftb_driving::models::Idm;
use eftb_driving::observation::SAME;
use eftb_driving::{
    find_neighbours, write_observation, Neighbours, RoadView, ScenarioConfig, VehicleKind,
    VehicleState, World, OBS_DIM,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyModule};

use crate::runtime::{bridge, format_err};

pub use crate::id::SUMO_PREFIX;

const SUMO_SRC: &str = include_str!("sumo.py");
static MODULE: OnceLock<Result<Py<PyModule>, String>> = OnceLock::new();

/// Keys of the driving scenarios that SUMO honours only at one value, with why.
const ONLY_ZERO: [(&str, &str); 2] = [
    (
        "idm_noise",
        "0 (SUMO's IDM has no acceleration noise; the sumo/ humans are noise-free)",
    ),
    (
        "lane_change_time",
        "0 (SUMO changes lanes at once here: --lanechange.duration 0)",
    ),
];

/// The metrics of [`Env::episode_metrics`], in order.
pub const METRICS: [&str; 5] = [
    "collisions",
    "lane_changes",
    "failed_lane_changes",
    "mean_speed",
    "agents_lost",
];

/// The SUMO module and the bridge (whose `build` serialises first imports across threads).
fn module_and_bridge(id: &str) -> Result<(Py<PyModule>, Py<PyModule>), EnvError> {
    let bridge_module = bridge(id)?;
    let r = MODULE.get_or_init(|| {
        Python::attach(|py| {
            let code = CString::new(SUMO_SRC).expect("sumo.py has no NUL byte");
            PyModule::from_code(py, &code, c"eftb_sumo.py", c"eftb_sumo")
                .map(|m| m.unbind())
                .map_err(|e| format_err(py, &e))
        })
    });
    match r {
        Ok(m) => Ok((Python::attach(|py| m.clone_ref(py)), bridge_module)),
        Err(msg) => Err(EnvError::Backend(format!(
            "{id}: the SUMO module did not load: {msg}"
        ))),
    }
}

/// A Python exception from the SUMO side as a contained backend error: SUMO missing from the
/// venv gives the install hint alone, anything else the traceback.
fn sumo_err(py: Python<'_>, context: &str, err: &PyErr) -> EnvError {
    let missing = PyModule::import(py, "eftb_sumo")
        .and_then(|m| m.getattr("SumoMissing"))
        .map(|c| err.is_instance(py, &c))
        .unwrap_or(false);
    if missing {
        return EnvError::Backend(format!("{context}: {}", err.value(py)));
    }
    EnvError::Backend(format!(
        "{context}: SUMO (through TraCI) raised an exception\n{}",
        format_err(py, err)
    ))
}

/// The `--param` keys of `sumo/<name>`: the driving scenario's, with the two SUMO takes at one
/// value only.
pub fn param_specs(name: &str) -> Vec<ParamSpec> {
    let base = eftb_driving::builtin(name).expect("built-in driving scenario");
    let mut specs = eftb_driving::param_specs(&base);
    for s in &mut specs {
        if let Some((_, allowed)) = ONLY_ZERO.iter().find(|(k, _)| *k == s.name) {
            s.default = "0".into();
            s.allowed = (*allowed).into();
        }
        if s.name == "safety" {
            s.description = "agents' speed mode: true = 31 (SUMO's default, every check), \
                             false = 6 (no safe-speed check; collisions end the episode)"
                .into();
        }
        if s.name == "lc_humans" {
            s.description = "lane-changing (IDM + SUMO's LC2013) human drivers".into();
        }
        if s.name == "safety_gap" {
            s.description = "the agents' minGap in SUMO (the gap its safe speed keeps)".into();
        }
    }
    specs
}

/// Resolve the parameters: the driving crate's parsing and validation, then SUMO's limits.
fn config(
    name: &str,
    params: &Params,
) -> Result<(ScenarioConfig, Vec<(String, String)>), EnvError> {
    let mut p = params.clone();
    for (key, allowed) in ONLY_ZERO {
        match p.get(key) {
            Some(v) if v.trim().parse::<f64>() != Ok(0.0) => {
                return Err(EnvError::InvalidParameter {
                    name: key.into(),
                    value: v.clone(),
                    allowed: allowed.into(),
                })
            }
            Some(_) => {}
            None => {
                p.insert(key.to_string(), "0".to_string());
            }
        }
    }
    let env = eftb_driving::build(name, &p)?;
    let cfg = env.config().clone();
    // A scenario file can set what the keys above guard, and MOBIL's constants.
    let file_bad = |what: &str| EnvError::InvalidParameter {
        name: "file".into(),
        value: p.get("file").cloned().unwrap_or_default(),
        allowed: format!("a scenario SUMO can honour: {what}"),
    };
    if cfg.idm.noise != 0.0 {
        return Err(file_bad("idm.noise = 0 (SUMO's IDM has no noise)"));
    }
    if cfg.lane_change_time != 0.0 {
        return Err(file_bad("lane_change_time = 0"));
    }
    if cfg.mobil != eftb_driving::config::MobilConfig::default() {
        return Err(file_bad(
            "no [mobil] table (SUMO's lane-changing humans use LC2013, not MOBIL)",
        ));
    }
    Ok((cfg, env.spec().params.clone()))
}

/// The vType attributes of the three kinds of vehicle.
fn vtypes<'py>(py: Python<'py>, cfg: &ScenarioConfig) -> PyResult<Bound<'py, PyDict>> {
    let types = PyDict::new(py);
    let common = |d: &Bound<'_, PyDict>| -> PyResult<()> {
        d.set_item("length", cfg.vehicle_length)?;
        d.set_item("width", cfg.vehicle_width)?;
        d.set_item("speedFactor", 1.0)?;
        d.set_item("speedDev", 0.0)?;
        d.set_item("emergencyDecel", -cfg.a_min)?;
        Ok(())
    };
    // Agents: Krauss with sigma 0 and reaction time dt, so that SUMO's safe-speed check caps a
    // commanded speed only where the vehicle could otherwise not stop behind its leader (the
    // driving world's safety layer); acceleration bounds [a_min, a_max].
    let agent = PyDict::new(py);
    common(&agent)?;
    agent.set_item("carFollowModel", "Krauss")?;
    agent.set_item("sigma", 0.0)?;
    agent.set_item("tau", cfg.dt)?;
    agent.set_item("accel", cfg.a_max)?;
    agent.set_item("decel", -cfg.a_min)?;
    agent.set_item("minGap", cfg.safety_gap)?;
    agent.set_item("maxSpeed", cfg.speed_limit)?;
    types.set_item("agent", agent)?;
    // Humans: SUMO's IDM with the scenario's constants (minGap is IDM's s0); the lane changers
    // add LC2013. Each human's desired speed v0 is its maxSpeed, set after insertion.
    for (name, lc) in [("idm", false), ("lc", true)] {
        let h = PyDict::new(py);
        common(&h)?;
        h.set_item("carFollowModel", "IDM")?;
        h.set_item("accel", cfg.idm.accel)?;
        h.set_item("decel", cfg.idm.decel)?;
        h.set_item("tau", cfg.idm.time_headway)?;
        h.set_item("delta", cfg.idm.delta)?;
        h.set_item("minGap", cfg.idm.s0)?;
        h.set_item("maxSpeed", cfg.speed_limit)?;
        if lc {
            h.set_item("laneChangeModel", "LC2013")?;
        }
        types.set_item(name, h)?;
    }
    Ok(types)
}

fn kind_name(cfg: &ScenarioConfig, i: usize) -> &'static str {
    match eftb_driving::world::kind_of(cfg, i) {
        VehicleKind::Agent => "agent",
        VehicleKind::Idm => "idm",
        VehicleKind::LaneChanger => "lc",
    }
}

/// Counters behind [`Env::episode_metrics`] (since reset, warm-up excluded).
#[derive(Clone, Copy, Debug, Default)]
struct Counters {
    collisions: u64,
    lane_changes: u64,
    failed_lane_changes: u64,
    speed_sum: f64,
    agents_lost: u64,
}

/// A driving scenario simulated by SUMO. Build it with [`crate::make`] (`sumo/ring`, ...).
///
/// Every Python call happens in `reset`, `step`, `fork` and `drop`; the vehicle states are
/// copied into Rust after each, and the observations, rewards and visibility are computed here.
pub struct SumoEnv {
    spec: Arc<EnvSpec>,
    cfg: Arc<ScenarioConfig>,
    road: RoadView,
    sim: Option<Py<PyAny>>,
    /// Every vehicle's state (`None`: not in the simulation now, e.g. teleporting).
    states: Vec<Option<VehicleState>>,
    obs: Vec<f32>,
    comps: Vec<f32>,
    fixed: Vec<f32>,
    gaps_before: Vec<f64>,
    status: Vec<AgentStatus>,
    /// Why an agent was terminated early (teleported, removed, collision).
    reasons: Vec<Option<String>>,
    step: usize,
    started: bool,
    broken: Option<String>,
    counters: Counters,
}

impl SumoEnv {
    fn new(name: &str, params: &Params) -> Result<Self, EnvError> {
        let (cfg, resolved) = config(name, params)?;
        let id = format!("{SUMO_PREFIX}{name}");
        let driving = eftb_driving::DrivingEnv::new(cfg.clone(), resolved)?;
        let mut spec = driving.spec().clone();
        spec.id = id.clone();
        let (m, bridge_module) = module_and_bridge(&id)?;
        let sim = Python::attach(|py| -> Result<Py<PyAny>, EnvError> {
            let build = || -> PyResult<Py<PyAny>> {
                let d = PyDict::new(py);
                d.set_item("lanes", cfg.lanes)?;
                d.set_item("length", cfg.length)?;
                d.set_item("lane_width", cfg.lane_width)?;
                d.set_item("speed_limit", cfg.speed_limit)?;
                d.set_item("dt", cfg.dt)?;
                d.set_item("vehicle_length", cfg.vehicle_length)?;
                // Enough edges for the whole episode at the speed limit, plus slack.
                let metres =
                    (cfg.warmup_steps + cfg.horizon + 10) as f64 * cfg.dt * cfg.speed_limit;
                let edges = 4 * ((metres / cfg.length).ceil() as usize + 2);
                d.set_item("route_edges", edges)?;
                d.set_item("types", vtypes(py, &cfg)?)?;
                let kinds: Vec<&str> = (0..cfg.n_vehicles()).map(|i| kind_name(&cfg, i)).collect();
                d.set_item("kinds", kinds)?;
                d.set_item("agents", cfg.agents)?;
                d.set_item("safety", cfg.safety)?;
                let sim = m.bind(py).getattr("SumoSim")?;
                Ok(bridge_module
                    .bind(py)
                    .getattr("build")?
                    .call1((sim, d))?
                    .unbind())
            };
            build().map_err(|e| sumo_err(py, &format!("building {id}"), &e))
        })?;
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

    /// For tests: kill the SUMO process (a crash). The next call fails with a backend error.
    pub fn kill_simulation(&self) -> Result<(), EnvError> {
        self.call("kill", |py, sim| sim.call_method0(py, "kill").map(|_| ()))
    }

    /// For tests: have SUMO remove vehicle `vehicle` now, as it does with a vehicle it gives up
    /// on (the next step terminates an agent so removed, with the reason).
    pub fn remove_vehicle(&self, vehicle: usize) -> Result<(), EnvError> {
        self.call("remove", |py, sim| {
            sim.call_method1(py, "remove", (vehicle,)).map(|_| ())
        })
    }

    fn call<R>(
        &self,
        what: &str,
        f: impl FnOnce(Python<'_>, &Py<PyAny>) -> PyResult<R>,
    ) -> Result<R, EnvError> {
        if let Some(msg) = &self.broken {
            return Err(EnvError::Backend(msg.clone()));
        }
        let sim = self
            .sim
            .as_ref()
            .ok_or_else(|| EnvError::Backend(format!("{}: no simulation", self.spec.id)))?;
        Python::attach(|py| {
            f(py, sim).map_err(|e| sumo_err(py, &format!("{}: {what}", self.spec.id), &e))
        })
    }

    fn fail(&mut self, e: EnvError) -> EnvError {
        if let EnvError::Backend(m) = &e {
            self.broken = Some(m.clone());
        }
        e
    }

    /// Read `(flat, teleported, collided)` from `read()`/`step()` into the vehicle states;
    /// returns (teleported, collided) vehicle indices.
    fn pull(&mut self, r: &Bound<'_, PyAny>) -> PyResult<(Vec<usize>, Vec<usize>)> {
        let (flat, tele, coll): (Vec<f64>, Vec<usize>, Vec<usize>) = r.extract()?;
        if flat.len() != 4 * self.states.len() {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "SUMO returned {} values for {} vehicles",
                flat.len(),
                self.states.len()
            )));
        }
        for (s, v) in self.states.iter_mut().zip(flat.chunks_exact(4)) {
            *s = (v[0] != 0.0).then(|| VehicleState {
                lane: v[1] as usize,
                position: v[2],
                speed: v[3],
            });
        }
        Ok((tele, coll))
    }

    fn neighbours(&self, agent: usize) -> Option<Neighbours> {
        let ego = self.states[agent]?;
        let others = self
            .states
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != agent)
            .filter_map(|(j, s)| s.map(|s| (j, s)));
        Some(find_neighbours(&self.road, &ego, others))
    }

    /// Rebuild each running agent's observation (a finished one keeps its last).
    fn refresh_obs(&mut self) {
        for i in 0..self.cfg.agents {
            if self.status[i].done() {
                continue;
            }
            if let (Some(ego), Some(nb)) = (self.states[i], self.neighbours(i)) {
                write_observation(
                    &self.road,
                    &ego,
                    &nb,
                    &mut self.obs[i * OBS_DIM..(i + 1) * OBS_DIM],
                );
            }
        }
    }

    /// Agents' speeds for one warm-up step: IDM toward their own `v*` behind their leader.
    fn warmup_speeds(&self) -> Vec<Option<f64>> {
        (0..self.cfg.agents)
            .map(|i| {
                let ego = self.states[i]?;
                let nb = self.neighbours(i)?;
                let idm = Idm::new(self.cfg.target_speed_of(i), &self.cfg.idm);
                let a = idm
                    .acceleration(ego.speed, nb.leader[SAME].map(|l| (l.gap, l.speed)))
                    .clamp(self.cfg.a_min, self.cfg.a_max);
                Some((ego.speed + self.cfg.dt * a).clamp(0.0, self.cfg.speed_limit))
            })
            .collect()
    }

    fn lose_agents(&mut self, tele: &[usize]) -> Vec<usize> {
        let mut lost = Vec::new();
        for i in 0..self.cfg.agents {
            if self.status[i].done() {
                continue;
            }
            let reason = if tele.contains(&i) {
                Some("teleported by SUMO (stuck longer than --time-to-teleport, 300 s)")
            } else if self.states[i].is_none() {
                Some("removed from the simulation by SUMO")
            } else {
                None
            };
            if let Some(r) = reason {
                self.status[i].terminated = true;
                self.reasons[i] = Some(format!("step {}: {r}", self.step));
                self.counters.agents_lost += 1;
                lost.push(i);
            }
        }
        lost
    }

    fn do_reset(&mut self, seed: u64) -> Result<(), EnvError> {
        let world = World::new(Arc::clone(&self.cfg), seed);
        let placed: Vec<(usize, f64, f64)> = world
            .vehicles()
            .iter()
            .map(|v| (v.lane, v.position, v.speed))
            .collect();
        let v0: Vec<Option<f64>> = world
            .vehicles()
            .iter()
            .map(|v| (v.kind != VehicleKind::Agent).then_some(v.v0))
            .collect();
        // SUMO's --seed is a 31-bit integer.
        let sumo_seed = seed % (1 << 31);
        let r = self.call(&format!("reset({seed})"), |py, sim| {
            sim.call_method1(py, "reset", (sumo_seed, placed, v0))
        })?;
        self.status.fill(AgentStatus::default());
        self.reasons.fill(None);
        Python::attach(|py| self.pull(r.bind(py)))
            .map_err(|e| Python::attach(|py| sumo_err(py, "reading the reset state", &e)))?;
        let no_lc = vec![-1i64; self.cfg.agents];
        for t in 0..self.cfg.warmup_steps {
            let speeds = self.warmup_speeds();
            let r = self.call(&format!("warm-up step {t}"), |py, sim| {
                sim.call_method1(py, "step", (speeds, no_lc.clone()))
            })?;
            Python::attach(|py| self.pull(r.bind(py)))
                .map_err(|e| Python::attach(|py| sumo_err(py, "reading a warm-up state", &e)))?;
        }
        self.step = 0;
        self.counters = Counters::default();
        self.comps.fill(0.0);
        self.fixed.fill(0.0);
        // An agent lost during the warm-up starts the episode terminated.
        self.lose_agents(&[]);
        self.refresh_obs();
        for i in 0..self.cfg.agents {
            self.gaps_before[i] = self
                .neighbours(i)
                .map_or(1.0, |nb| normalised_leader_gap(&self.cfg, &nb));
        }
        Ok(())
    }

    fn do_step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        let n = self.cfg.agents;
        let mut speeds = vec![None; n];
        let mut targets = vec![-1i64; n];
        // Per agent: requested a change, and to which lane.
        let mut requested = vec![None; n];
        let mut refused = vec![false; n];
        for i in 0..n {
            let (Some(s), false) = (self.states[i], self.status[i].done()) else {
                continue;
            };
            let a = &actions[i];
            let accel = (a.continuous[0] as f64).clamp(self.cfg.a_min, self.cfg.a_max);
            speeds[i] = Some((s.speed + self.cfg.dt * accel).clamp(0.0, self.cfg.speed_limit));
            let d = a.discrete.unwrap_or(0);
            if d != 0 {
                let target = s.lane as i64 + d as i64;
                if (0..self.cfg.lanes as i64).contains(&target) {
                    targets[i] = target;
                    requested[i] = Some(target as usize);
                } else {
                    refused[i] = true;
                }
            }
        }
        let t = self.step;
        let r = self.call(&format!("step {t}"), |py, sim| {
            sim.call_method1(py, "step", (speeds, targets))
        })?;
        let (tele, coll) = Python::attach(|py| self.pull(r.bind(py)))
            .map_err(|e| Python::attach(|py| sumo_err(py, &format!("reading step {t}"), &e)))?;
        self.step += 1;
        let lost = self.lose_agents(&tele);
        let mut speed_sum = 0.0;
        let mut running = 0usize;
        for i in 0..n {
            if self.status[i].done() {
                self.comps[3 * i..3 * i + 3].fill(0.0);
                self.fixed[i] = 0.0;
                continue;
            }
            let (Some(ego), Some(nb)) = (self.states[i], self.neighbours(i)) else {
                continue;
            };
            let changed = requested[i].is_some_and(|l| ego.lane == l);
            let failed = refused[i] || (requested[i].is_some() && !changed);
            let c = reward_components(
                &self.cfg,
                self.cfg.target_speed_of(i),
                &ego,
                &nb,
                self.gaps_before[i],
                changed,
            );
            self.comps[3 * i..3 * i + 3].copy_from_slice(&c);
            self.gaps_before[i] = normalised_leader_gap(&self.cfg, &nb);
            self.fixed[i] = if failed {
                self.cfg.reward.r_fail as f32
            } else {
                0.0
            };
            self.counters.lane_changes += u64::from(changed);
            self.counters.failed_lane_changes += u64::from(failed);
            speed_sum += ego.speed;
            running += 1;
        }
        if running > 0 {
            self.counters.speed_sum += speed_sum / running as f64;
        }
        for &i in &lost {
            self.comps[3 * i..3 * i + 3].fill(0.0);
            self.fixed[i] = 0.0;
            let _ = self.call("release", |py, sim| sim.call_method1(py, "release", (i,)));
        }
        // The agents that ran this step see its result (those lost keep their last view).
        self.refresh_obs();
        if !coll.is_empty() {
            // A crash ends the episode for everyone, as in the driving world and FLOW.
            self.counters.collisions += coll.len() as u64 / 2;
            for i in 0..n {
                if !self.status[i].done() {
                    self.status[i].terminated = true;
                    self.reasons[i] = Some(format!(
                        "step {}: collision reported by SUMO (vehicles {coll:?})",
                        self.step
                    ));
                }
            }
        }
        if self.step >= self.cfg.horizon {
            for s in &mut self.status {
                if !s.done() {
                    s.truncated = true;
                }
            }
        }
        Ok(())
    }
}

impl Drop for SumoEnv {
    fn drop(&mut self) {
        if let Some(sim) = self.sim.take() {
            Python::attach(|py| {
                let _ = sim.call_method0(py, "dispose");
            });
        }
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
        let copied = self.call("fork", |py, sim| sim.call_method0(py, "fork"));
        let (sim, broken) = match copied {
            Ok(s) => (Some(s), None),
            Err(e) => (None, Some(e.to_string())),
        };
        Box::new(SumoEnv {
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
        })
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

/// The authors' one-step kinematic `D` on SUMO's vehicle states, with the driving world's
/// rule ([`RoadView::advance`]): it needs no second simulation.
impl Kinematic for SumoEnv {
    fn imagine_kinematic(
        &self,
        me: usize,
        predicted: &[(usize, Action)],
        out: &mut [f32],
    ) -> Result<(), EnvError> {
        if !self.started {
            return Err(EnvError::NotReset);
        }
        if me >= self.cfg.agents {
            return Err(EnvError::state(
                "agent",
                format!("{me} is not an agent (0..{})", self.cfg.agents),
            ));
        }
        if out.len() != OBS_DIM {
            return Err(EnvError::state(
                "out",
                format!("{} values, the observation has {OBS_DIM}", out.len()),
            ));
        }
        let Some(ego) = self.states[me] else {
            out.copy_from_slice(&self.obs[me * OBS_DIM..(me + 1) * OBS_DIM]);
            return Ok(());
        };
        let others = self
            .states
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != me)
            .filter_map(|(j, s)| s.map(|s| (j, s)))
            .map(|(j, s)| {
                let (accel, lc) =
                    predicted
                        .iter()
                        .find(|(k, _)| *k == j)
                        .map_or((0.0, 0), |(_, a)| {
                            (
                                a.continuous.first().copied().unwrap_or(0.0) as f64,
                                a.discrete.unwrap_or(0),
                            )
                        });
                (j, self.road.advance(&s, accel, lc, self.cfg.dt))
            });
        let nb = find_neighbours(&self.road, &ego, others);
        write_observation(&self.road, &ego, &nb, out);
        Ok(())
    }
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
