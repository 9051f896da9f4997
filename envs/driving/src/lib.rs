//! # The driving world: a multi-lane ring road on rapier2d and parry2d
//!
//! The paper's main testbed (Appendix G; FLOW/SUMO in the authors' code) as a native backend of
//! the MA-POMDP contract ([`eftb_api::Env`]): vehicles with different driving characters on an
//! `L`-lane ring, each deciding an acceleration and a lane change from a 14-value observation of
//! its neighbours, rewarded by three components weighted by its character.
//!
//! ## Scenarios (data, not code)
//!
//! | id | what |
//! |---|---|
//! | `driving/ring` | the paper's text: 21 policy agents, 5 lanes, 300 m, speed limit 5 m/s, dt 0.1 s, horizon 3000 |
//! | `driving/ring-humans` | the authors' code: 1 agent + 10 IDM + 10 lane-changing humans, 750 warm-up steps |
//! | `driving/ring-single` | one lane, 230 m, 1 agent + 21 IDM humans (the Sugiyama et al. 2008 ring) |
//! | `driving/ring-eftm` | the authors' experiment as their code runs it: `v*` in the character, accel ±1, `R3` ×130, 1 agent + 10 IDM + 10 lane-changing humans (below) |
//!
//! Each is a TOML file in `envs/driving/scenarios/`, parsed into [`ScenarioConfig`] (every field
//! and its default documented there). `--param KEY=VALUE` overrides fields (see [`param_specs`]),
//! `--param file=PATH` starts from a TOML file of one's own.
//!
//! ## `driving/ring-eftm`: the authors' code, where it differs from the paper's text
//!
//! `driving/ring` follows the paper's text; `driving/ring-eftm` follows the code the paper's
//! experiments ran on (GitHub `DongsuLeeTech/flow`, `flow/flow/envs/multiagent/ring/MADLC_Des_Ring.py`,
//! and `DongsuLeeTech/EFTM`, `exp_configs/rl/multiagent/MATD3_Desvelo.py`). Each value's file and
//! line is beside it in `scenarios/ring-eftm.toml`. Where they disagree it follows the code:
//!
//! * **The target speed `v*` is part of the character.** The authors draw each agent's `v*` per
//!   episode from `{3.5, 4.0}` and feed it to the policy (`MADLC_Des_Ring.py` lines 401-417: 18
//!   observed values = the 14 + `c/3` + `v*/v_max`). Here the reward has one `R1` component per
//!   target speed, `["R1@3.5", "R1@4.0", "R2", "R3"]`, and the character `[c1 1{v*=3.5},
//!   c1 1{v*=4.0}, c2, c3]` weights the one of the agent's `v*` by `c1`: the reward is still
//!   exactly `c . components + r_fail`, so relabelling (the EFT learner's multi-character
//!   training), inference of `v*` and the FCE / oracle baselines mean what they say. The EFT
//!   policy reads `[o, c]`, 14 + 4 = 18 values (the character unnormalised; the authors divide
//!   `c` by 3 and `v*` by `v_max`, which a linear first layer absorbs). `--param
//!   v_star_values=3.6,3.7,3.8` gives other (discrete) target speeds, one component each; a
//!   continuous `v*` range is refused because `R1` is not linear in `v*`, so relabelling would not
//!   be exact.
//! * **The character space** ([`eftb_api::Env::character_space`]) is the authors' training draw:
//!   a union of one box per `v*` (`c1` in `np.arange(1.5, 2.1, 0.1)`, i.e. 1.5-2.1 inclusive,
//!   `c2`, `c3` in 0.1-0.5); the default character is `[0, 1.8, 0.3, 0.3]` (`v* = 4.0`, the
//!   experiment's `target_velocity`, line 119).
//! * **Acceleration is bounded at ±1 m/s²** for the agents (lines 117-118 override the env's ±3);
//!   humans keep ±3 and the safety layer may still brake an agent by up to 3 m/s².
//! * **`R1 = 1 - |v - v*| / v*`, 0 at standstill** (lines 127-150). **`R3 = -130 h_prev (h_prev -
//!   h_cur)`** when the executed lane change lost headway (lines 154-172): centre-to-centre headways
//!   to the leaders of the previous and the new lane after the step, over the ring length, 130
//!   times the paper's formula ([`env::eftm_components`]). **`r_fail = -0.3` whenever a lane-change
//!   command was not executed** (lines 204-220: refused or ignored alike).
//! * **Society**: training has 1 learning vehicle among 10 IDM humans (`v0` in {3.0, 3.2, ...,
//!   3.8}) and 10 lane-changing humans (`v0` in {3.5, 3.7, 3.9}), noise 0.2, all starting at rest,
//!   750 IDM warm-up steps (`MATD3_Desvelo.py` lines 34, 46-80, 113-114). Lane changes are
//!   instantaneous (SUMO's default, `lane_change_time = 0`).
//! * **Evaluation in the paper's society of 21 agents**: `--param agents=21` (with the humans
//!   beside them) or also `idm_humans=0,lc_humans=0` (agents only). A TD3 / EFT policy trained
//!   with one vehicle drives each of them: the checkpoint check lets the vehicle counts
//!   (`agents`, `idm_humans`, `lc_humans`) differ for a policy without agent-id inputs and
//!   refuses everything else by name (`eftb::checkpoint::POPULATION_PARAMS`).
//!
//! ## Geometry and physics
//!
//! The road is parametrised by arc length and lane (SUMO's rule: every lane has the ring's
//! length). Every vehicle is a kinematic rapier2d rigid body with a box collider in that chart
//! ([`physics`]), moved every step. Whether vehicles touch is parry2d's exact box test on the
//! candidate pairs from the lane lists (rapier's full collision pipeline,
//! [`DrivingEnv::rapier_contacts`], gives the same answer and the tests check it; running it every
//! step would halve the throughput), and parry2d's box test decides whether a lane change is
//! feasible ([`World::lane_change_feasible`]). A lane change
//! moves the vehicle sideways over `lane_change_time` seconds. Longitudinal motion integrates the
//! commanded acceleration, clipped to `[a_min, a_max]` and the speed to `[0, v_max]`, through a
//! safety layer like SUMO's default speed mode that prevents rear-end collisions and counts its
//! interventions per vehicle ([`models::safe_speed`]). See [`world`] for the order of one step.
//!
//! ## The POMDP (Appendix G)
//!
//! * **Observation** (14 values, about `[-1, 1]`): own speed, the relative speed and position of
//!   the leader and follower in the left, same and right lanes, the lane index. Normalisation
//!   and the missing-neighbour convention: [`observation`].
//! * **Action**: `ActionSpace::hybrid(BoxSpace::uniform(1, a_min, a_max), DiscreteSpace::symmetric(1))`:
//!   acceleration in `[-3, 3]` and lane change in `{-1, 0, 1}` (-1 right/outwards, +1
//!   left/inwards). The null action is `(0, 0)`.
//! * **Reward components** `["R1", "R2", "R3"]` and the fixed term `r_fail`
//!   ([`env::reward_components`]), with the authors' constants where the paper is silent: IDM
//!   `t* = 1`, `a = b = 1`, `s0 = 2`, `R2 >= -5`, `r_fail = -0.3`, `v* = 3.5` m/s (per agent
//!   configurable: `target_speeds`).
//! * **Default character** `[1.75, 0.3, 0.3]`: the middle of the authors' training ranges
//!   (`c1` in 1.5-2.0, `c2` and `c3` in 0.1-0.5). The paper defines no single "original" reward,
//!   so this is a choice; learners sample characters anyway.
//! * **Visible agents**: the policy agents among the six sensed neighbours; their observations
//!   are [`eftb_api::Env::observe`] of each.
//! * **Episodes**: every agent is truncated after `horizon` steps; warm-up steps run inside
//!   `reset` with the agents driven by IDM toward their `v*`. A collision (only possible with
//!   `safety=false`) terminates every agent, as a crash ends a FLOW episode.
//!
//! ## For the EFT agent (Algorithm 3)
//!
//! * Exact `D`: [`eftb_api::Env::fork`] clones the world (a few microseconds for 21 vehicles),
//!   steps without touching the original.
//! * The authors' one-step kinematic `D`: the `kinematic` capability ([`eftb_api::Kinematic`],
//!   `Env::kinematic`) does this for any agent. By hand: build the concrete env with [`build`],
//!   read every vehicle's `(lane, position, speed)` with [`DrivingEnv::vehicle_states`] (vehicle `j` is
//!   agent `j`), move the visible ones with [`RoadView::advance`] (`DrivingEnv::road`), keep
//!   the ego still, and call [`observation_from_neighbours`] with the ego's state and the others':
//!   the environment's own `observe` is that same function over every other vehicle.
//!
//! ```
//! use eftb_api::{Env, Params};
//! let mut env = eftb_driving::build("ring", &Params::new()).unwrap();
//! env.reset(3).unwrap();
//! let (road, states) = (env.road(), env.vehicle_states());
//! let mut vis = Vec::new();
//! env.visible_agents(0, &mut vis);
//! // Others as the ego would predict them one step ahead (here: every visible agent brakes).
//! let others: Vec<_> = (1..states.len())
//!     .map(|j| if vis.contains(&j) { road.advance(&states[j], -1.0, 0, 0.1) } else { states[j] })
//!     .collect();
//! let mut predicted = vec![0.0f32; eftb_driving::OBS_DIM];
//! eftb_driving::observation_from_neighbours(&road, &states[0], &others, &mut predicted);
//! // With the others left where they are it is exactly the current observation.
//! let mut now = vec![0.0f32; eftb_driving::OBS_DIM];
//! eftb_driving::observation_from_neighbours(&road, &states[0], &states[1..], &mut now);
//! let mut obs = vec![0.0f32; eftb_driving::OBS_DIM];
//! env.observe(0, &mut obs);
//! assert_eq!(now, obs);
//! ```
//!
//! ## Centralised-training views and capabilities
//!
//! * **Global state** ([`eftb_api::Env::global_state`], `EnvSpec::global_state_dim =
//!   4 * vehicles`): for every vehicle (agents, then IDM, then lane-changing humans) its lane
//!   `k / (L - 1)`, its position as `cos` and `sin` of `2 pi x / length`, and its speed `v / v_max`
//!   (84 values on `ring`, against 294 for the agents' concatenated observations, and it includes
//!   the humans).
//! * **Episode metrics** ([`eftb_api::Env::episode_metrics`], [`env::METRICS`]): `collisions`,
//!   `safety_interventions`, `lane_changes`, `failed_lane_changes` (the agents', since the episode
//!   started; warm-up excluded) and `mean_speed` (the agents' mean speed averaged over the steps).
//!   They are part of the state, so `set_state(state())` restores them.
//! * **Action masks**: none (every lane change may be requested; an infeasible one is refused by
//!   the world with `r_fail`, as in the paper).
//! * **Capabilities**: `render` (SVG frames, [`svg`]), `trace` (per-vehicle CSV rows, [`trace`]) and
//!   `kinematic` (the authors' one-step `D` above), which the harness reaches through
//!   `Env::render`, `Env::trace` and `Env::kinematic` without naming this crate.
//!
//! ## Throughput
//!
//! `cargo bench -p eftb-driving --bench throughput` measures env-steps/s of the 21-vehicle
//! `ring` on one thread (random actions), with and without every agent's observation, the same
//! for `ring-humans`, and `fork`.
//!
//! ## Choices and deviations, in one place
//!
//! * The paper's `R3` multiplies two relative positions; in metres it would dwarf `R1`, so it
//!   uses the observation's normalised gaps (gap / ring length). `|a^d|` is the executed lane
//!   change (a refused or ignored command counts 0; a refused one costs `r_fail` instead).
//! * `R2`'s `dv_fS` is the follower's approach rate `v_fS - v` (IDM's sign convention seen from
//!   the follower), and `dp_fS` the bumper-to-bumper gap in metres.
//! * Lane changes take `lane_change_time` (1 s by default; SUMO's default is instantaneous);
//!   during one the vehicle occupies both lanes, and new commands are ignored (FLOW likewise
//!   ignores lane changes within its `lane_change_duration`).
//! * Humans: IDM with FLOW's defaults (`T = 1`, `a = 1`, `b = 1.5`, `delta = 4`, `s0 = 2`), desired
//!   speed drawn in `[v0_min, v0_max]`, noise `sqrt(dt) N(0, 0.2)` on the acceleration; lane
//!   changers use MOBIL (politeness 0.5, threshold 0.1 m/s^2, `b_safe` 4 m/s^2, 2 s cooldown) in
//!   place of SUMO's LC2013.
//! * The safety layer assumes every vehicle can brake by `-a_min` per second and never brakes a
//!   vehicle harder than that.

#![warn(missing_docs)]

mod capabilities;
pub mod config;
pub mod env;
pub mod models;
pub mod observation;
pub mod physics;
pub mod road;
pub mod svg;
pub mod trace;
pub mod world;

pub use config::{Placement, ScenarioConfig};
pub use env::{DrivingEnv, COMPONENTS};
pub use observation::{
    find_neighbours, observation_from_neighbours, write_observation, Neighbour, Neighbours,
    RoadView, VehicleState, OBS_DIM,
};
pub use trace::{trace_rows, TraceRow, TraceWriter, TRACE_HEADER};
pub use world::{Command, Vehicle, VehicleKind, World};

use eftb_api::{Env, EnvError, ParamReader, ParamSpec, Params, Scenario};

const RING: &str = include_str!("../scenarios/ring.toml");
const RING_HUMANS: &str = include_str!("../scenarios/ring-humans.toml");
const RING_SINGLE: &str = include_str!("../scenarios/ring-single.toml");
const RING_EFTM: &str = include_str!("../scenarios/ring-eftm.toml");

/// The built-in scenario files, by name.
pub const BUILTIN: [(&str, &str); 4] = [
    ("ring", RING),
    ("ring-humans", RING_HUMANS),
    ("ring-single", RING_SINGLE),
    ("ring-eftm", RING_EFTM),
];

/// The built-in scenario `name` (`ring`, `ring-humans`, `ring-single`, `ring-eftm`; `driving/`
/// optional).
pub fn builtin(name: &str) -> Result<ScenarioConfig, EnvError> {
    let short = name.strip_prefix("driving/").unwrap_or(name);
    let text = BUILTIN
        .iter()
        .find(|(n, _)| *n == short)
        .map(|(_, t)| *t)
        .ok_or_else(|| EnvError::UnknownEnv {
            name: name.into(),
            known: BUILTIN
                .iter()
                .map(|(n, _)| format!("driving/{n}"))
                .collect::<Vec<_>>()
                .join(", "),
        })?;
    ScenarioConfig::from_toml(text)
}

fn list<T: std::fmt::Display>(v: &[T]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// An error of the scenario file `file` (text `text`): the file, the line, the key and, for a
/// key that is also a `--param`, its allowed values.
fn in_file(file: &str, text: &str, base: &ScenarioConfig, e: EnvError) -> EnvError {
    let EnvError::InvalidParameter { allowed, .. } = &e else {
        return e;
    };
    // The TOML error's text starts "TOML parse error at line L, column C" and quotes the line.
    let line = allowed
        .split("at line ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .and_then(|n| n.trim().parse::<usize>().ok());
    let key = line
        .and_then(|l| text.lines().nth(l.saturating_sub(1)))
        .and_then(|l| l.split_once('='))
        .map(|(k, _)| k.trim().to_string());
    let reason = allowed.lines().last().unwrap_or(allowed).trim().to_string();
    let range = key.as_deref().and_then(|k| {
        param_specs(base)
            .into_iter()
            .find(|s| s.name == k)
            .map(|s| format!("; allowed: {}", s.allowed))
    });
    EnvError::InvalidParameter {
        name: "file".into(),
        value: file.into(),
        allowed: match (line, key) {
            (Some(l), Some(k)) => {
                format!("line {l}, key `{k}`: {reason}{}", range.unwrap_or_default())
            }
            _ => allowed.clone(),
        },
    }
}

/// The allowed values of `--param v_star`, as `eftb envs` prints them and its errors say.
const V_STAR_RANGE: &str = "m/s in [0.01, speed_limit], or one comma-separated value per agent";

/// The `--param` keys of a driving scenario, with `base`'s values as defaults.
pub fn param_specs(base: &ScenarioConfig) -> Vec<ParamSpec> {
    vec![
        ParamSpec::new("file", "", "path to a scenario TOML file, or empty", "start from this scenario file instead of the built-in one (other keys still override it)"),
        ParamSpec::new("lanes", base.lanes, "integer in 1..=16", "number of lanes"),
        ParamSpec::new("length", base.length, "metres in [20, 100000]", "ring length"),
        ParamSpec::new("speed_limit", base.speed_limit, "m/s in [0.1, 100]", "speed limit = v_max"),
        ParamSpec::new("dt", base.dt, "seconds in [0.001, 1]", "step length"),
        ParamSpec::new("horizon", base.horizon, "integer in 1..=10000000", "steps per episode"),
        ParamSpec::new("warmup_steps", base.warmup_steps, "integer in 0..=1000000", "steps simulated inside reset"),
        ParamSpec::new("agents", base.agents, "integer in 1..=1000", "policy-driven vehicles"),
        ParamSpec::new("idm_humans", base.idm_humans, "integer in 0..=1000", "IDM human drivers"),
        ParamSpec::new("lc_humans", base.lc_humans, "integer in 0..=1000", "lane-changing (IDM + MOBIL) human drivers"),
        ParamSpec::new("v_star", base.target_speed, V_STAR_RANGE, "agents' target speed v* (eftm form: only the warm-up's)"),
        ParamSpec::new("v_star_values", list(&base.target_speed_values), "eftm form: comma-separated distinct m/s in (0, speed_limit]", "the v* a character chooses among, one R1 component each"),
        ParamSpec::new("placement", match base.placement { Placement::Random => "random", Placement::Uniform => "uniform" }, "random or uniform", "initial placement"),
        ParamSpec::new("initial_speed", base.initial_speed, "m/s in [0, speed_limit]", "initial speed of every vehicle"),
        ParamSpec::new("lane_change_time", base.lane_change_time, "seconds in [0, 60]", "duration of a lane change"),
        ParamSpec::new("safety", base.safety, "true or false", "the safety layer (off: collisions can happen and end the episode)"),
        ParamSpec::new("safety_gap", base.safety_gap, "metres in [0, min_spacing]", "gap the safety layer keeps at standstill"),
        ParamSpec::new("sensing_range", base.sensing_range.map_or("none".to_string(), |r| r.to_string()), "none or metres >= 0", "how far agents see leaders and followers"),
        ParamSpec::new("idm_noise", base.idm.noise, "number in [0, 100]", "humans' acceleration noise (per sqrt(s))"),
        ParamSpec::new("default_character", list(&base.default_character), "three comma-separated numbers", "the character reported as each agent's default"),
    ]
}

fn floats(name: &str, raw: &str) -> Result<Vec<f64>, EnvError> {
    raw.split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| EnvError::InvalidParameter {
                    name: name.into(),
                    value: raw.into(),
                    allowed: "comma-separated numbers".into(),
                })
        })
        .collect()
}

/// Build the driving environment `name` (`ring`, `ring-humans`, `ring-single`, with or without
/// `driving/`) with `--param` overrides, as the concrete type (for callers that need the
/// driving-specific API: vehicle states, traces, pictures).
pub fn build(name: &str, params: &Params) -> Result<DrivingEnv, EnvError> {
    let base = builtin(name)?;
    let specs = param_specs(&base);
    let mut r = ParamReader::new(params, &specs)?;
    let mut cfg = starting_config(&mut r, &base)?;
    apply_size_overrides(&mut cfg, &mut r, params)?;
    apply_driver_overrides(&mut cfg, &mut r, params)?;
    apply_character_overrides(&mut cfg, &mut r, params)?;
    cfg.name = base.name.clone();
    check_v_star(&cfg, &mut r, params)?;
    cfg.validate()?;
    DrivingEnv::new(cfg, resolved_params(&specs, params))
}

/// The scenario the overrides start from: the built-in `base`, or the TOML file of
/// `--param file=PATH` (its errors name the file, the line and the key).
fn starting_config(
    r: &mut ParamReader<'_>,
    base: &ScenarioConfig,
) -> Result<ScenarioConfig, EnvError> {
    let file = r.string("file")?;
    if file.is_empty() {
        Ok(base.clone())
    } else {
        let text = std::fs::read_to_string(&file).map_err(|e| EnvError::InvalidParameter {
            name: "file".into(),
            value: file.clone(),
            allowed: format!("a readable scenario TOML file ({e})"),
        })?;
        ScenarioConfig::from_toml(&text).map_err(|e| in_file(&file, &text, base, e))
    }
}

/// The `--param` overrides of the road (`lanes`, `length`, `speed_limit`), the step and
/// episode (`dt`, `horizon`, `warmup_steps`), the vehicle counts and `v_star` (one value for
/// every agent, or one per agent). A new `agents` count drops the file's per-agent
/// `target_speeds` unless `v_star` gives new ones.
fn apply_size_overrides(
    cfg: &mut ScenarioConfig,
    r: &mut ParamReader<'_>,
    params: &Params,
) -> Result<(), EnvError> {
    let given = |k: &str| params.contains_key(k);
    if given("lanes") {
        cfg.lanes = r.usize("lanes", 1, 16)?;
    }
    if given("length") {
        cfg.length = r.float("length", 20.0, 100_000.0)?;
    }
    if given("speed_limit") {
        cfg.speed_limit = r.float("speed_limit", 0.1, 100.0)?;
    }
    if given("dt") {
        cfg.dt = r.float("dt", 0.001, 1.0)?;
    }
    if given("horizon") {
        cfg.horizon = r.usize("horizon", 1, 10_000_000)?;
    }
    if given("warmup_steps") {
        cfg.warmup_steps = r.usize("warmup_steps", 0, 1_000_000)?;
    }
    if given("agents") {
        cfg.agents = r.usize("agents", 1, 1000)?;
        if !given("v_star") && !cfg.target_speeds.is_empty() {
            cfg.target_speeds.clear();
        }
    }
    if given("idm_humans") {
        cfg.idm_humans = r.usize("idm_humans", 0, 1000)?;
    }
    if given("lc_humans") {
        cfg.lc_humans = r.usize("lc_humans", 0, 1000)?;
    }
    if given("v_star") {
        let v = floats("v_star", &r.string("v_star")?)?;
        if v.len() == 1 {
            cfg.target_speed = v[0];
            cfg.target_speeds.clear();
        } else {
            cfg.target_speeds = v;
        }
    }
    Ok(())
}

/// The `--param` overrides of how vehicles start and drive: `placement`, `initial_speed`,
/// `lane_change_time`, the safety layer (`safety`, `safety_gap`), `sensing_range` (`none` or
/// metres) and the humans' `idm_noise`.
fn apply_driver_overrides(
    cfg: &mut ScenarioConfig,
    r: &mut ParamReader<'_>,
    params: &Params,
) -> Result<(), EnvError> {
    let given = |k: &str| params.contains_key(k);
    if given("placement") {
        cfg.placement = match r.string("placement")?.as_str() {
            "random" => Placement::Random,
            "uniform" => Placement::Uniform,
            other => {
                return Err(EnvError::InvalidParameter {
                    name: "placement".into(),
                    value: other.into(),
                    allowed: "random or uniform".into(),
                })
            }
        };
    }
    if given("initial_speed") {
        cfg.initial_speed = r.float("initial_speed", 0.0, 100.0)?;
    }
    if given("lane_change_time") {
        cfg.lane_change_time = r.float("lane_change_time", 0.0, 60.0)?;
    }
    if given("safety") {
        cfg.safety = r.bool("safety")?;
    }
    if given("safety_gap") {
        cfg.safety_gap = r.float("safety_gap", 0.0, 100.0)?;
    }
    if given("sensing_range") {
        let raw = r.string("sensing_range")?;
        cfg.sensing_range = if raw == "none" {
            None
        } else {
            Some(r.float("sensing_range", 0.0, 1e9)?)
        };
    }
    if given("idm_noise") {
        cfg.idm.noise = r.float("idm_noise", 0.0, 100.0)?;
    }
    Ok(())
}

/// The `--param` overrides of the character: `v_star_values` (the `eftm` form only: 1 to 16
/// distinct `v*` in `(0, speed_limit]`; without `default_character` the default keeps its
/// largest `R1` weight, now on the last value) and `default_character`.
fn apply_character_overrides(
    cfg: &mut ScenarioConfig,
    r: &mut ParamReader<'_>,
    params: &Params,
) -> Result<(), EnvError> {
    let given = |k: &str| params.contains_key(k);
    if given("v_star_values") {
        let raw = r.string("v_star_values")?;
        if cfg.reward_form != config::RewardForm::Eftm {
            return Err(EnvError::InvalidParameter {
                name: "v_star_values".into(),
                value: raw,
                allowed: "only on a scenario with reward_form = \"eftm\" (driving/ring-eftm)"
                    .into(),
            });
        }
        let vs = floats("v_star_values", &raw)?;
        let ok = vs.iter().enumerate().all(|(k, v)| {
            v.is_finite() && *v > 0.0 && *v <= cfg.speed_limit && !vs[..k].contains(v)
        });
        if vs.is_empty() || vs.len() > 16 || !ok {
            return Err(EnvError::InvalidParameter {
                name: "v_star_values".into(),
                value: raw,
                allowed: format!(
                    "1 to 16 distinct target speeds v* in (0, speed_limit] = (0, {}] m/s",
                    cfg.speed_limit
                ),
            });
        }
        cfg.target_speed_values = vs;
        if !given("default_character") {
            // One weight per v* now: c1 on the last value (the default v* of the scenario file
            // is its last), c2 and c3 as before.
            let m = cfg.target_speed_values.len();
            let old = &cfg.default_character;
            let (c1, rest) = (
                old[..old.len() - 2].iter().copied().fold(0.0f32, f32::max),
                old[old.len() - 2..].to_vec(),
            );
            let mut c = vec![0.0f32; m];
            c[m - 1] = c1;
            c.extend(rest);
            cfg.default_character = c;
        }
    }
    if given("default_character") {
        cfg.default_character = floats("default_character", &r.string("default_character")?)?
            .into_iter()
            .map(|c| c as f32)
            .collect();
    }
    Ok(())
}

/// When `--param v_star` is given, its values checked against the final speed limit and
/// agent count (one value, or one per agent, each in `[0.01, speed_limit]`); the error names
/// `v_star`, not the file's `target_speed(s)`.
fn check_v_star(
    cfg: &ScenarioConfig,
    r: &mut ParamReader<'_>,
    params: &Params,
) -> Result<(), EnvError> {
    if params.contains_key("v_star") {
        // The scenario file calls it target_speed(s); the user wrote v_star: name that, with
        // the range against the final speed limit.
        let raw = r.string("v_star")?;
        let given_speeds = if cfg.target_speeds.is_empty() {
            std::slice::from_ref(&cfg.target_speed)
        } else {
            &cfg.target_speeds[..]
        };
        let n = given_speeds.len();
        let in_range = given_speeds
            .iter()
            .all(|v| v.is_finite() && (0.01..=cfg.speed_limit).contains(v));
        if !in_range || (n != 1 && n != cfg.agents) {
            return Err(EnvError::InvalidParameter {
                name: "v_star".into(),
                value: raw,
                allowed: format!(
                    "{V_STAR_RANGE} (speed_limit = {}, agents = {})",
                    cfg.speed_limit, cfg.agents
                ),
            });
        }
    }
    Ok(())
}

/// Every `--param` key with the value it resolved to (the user's, else the scenario's
/// default), in [`param_specs`] order: what the spec and checkpoint fingerprints record.
fn resolved_params(specs: &[ParamSpec], params: &Params) -> Vec<(String, String)> {
    let mut resolved: Vec<(String, String)> = specs
        .iter()
        .map(|s| {
            (
                s.name.clone(),
                params
                    .get(&s.name)
                    .cloned()
                    .unwrap_or_else(|| s.default.clone()),
            )
        })
        .collect();
    // Empty keys are left out, so the fingerprints of checkpoints written before they existed
    // still match.
    resolved.retain(|(k, v)| !((k == "file" || k == "v_star_values") && v.is_empty()));
    resolved
}

fn make_ring(p: &Params) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(build("ring", p)?))
}

fn make_ring_humans(p: &Params) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(build("ring-humans", p)?))
}

fn make_ring_single(p: &Params) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(build("ring-single", p)?))
}

fn make_ring_eftm(p: &Params) -> Result<Box<dyn Env>, EnvError> {
    Ok(Box::new(build("ring-eftm", p)?))
}

/// The driving scenarios, as `eftb envs` lists them.
pub fn scenarios() -> Vec<Scenario> {
    let makers: [eftb_api::MakeFn; 4] = [
        make_ring,
        make_ring_humans,
        make_ring_single,
        make_ring_eftm,
    ];
    BUILTIN
        .iter()
        .zip(makers)
        .map(|((name, _), make)| {
            let cfg = builtin(name).expect("built-in scenario files are valid");
            Scenario {
                id: format!("driving/{name}"),
                description: cfg.description.clone(),
                params: param_specs(&cfg),
                make,
            }
        })
        .collect()
}
