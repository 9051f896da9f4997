//! Scenarios as data: every knob of the ring road, with documented defaults, read from TOML.
//!
//! A scenario file lists only what differs from [`ScenarioConfig::default`]; unknown keys are
//! refused. The named scenarios live in `envs/driving/scenarios/*.toml` and are embedded in the
//! binary. `--param KEY=VALUE` overrides a field of the chosen scenario (see
//! [`crate::scenarios`]), and `--param file=PATH` starts from a user's own TOML file instead.

use eftb_api::EnvError;
use serde::{Deserialize, Serialize};

mod validate;

/// How vehicles are placed at reset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Placement {
    /// Each vehicle gets a uniformly random lane, then each lane's vehicles a uniformly random
    /// configuration with at least `min_spacing` metres between bumpers, rotated at random.
    Random,
    /// Vehicles are dealt to lanes in turn and spaced evenly in each lane (FLOW's "uniform").
    Uniform,
}

/// Which reward terms the scenario uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RewardForm {
    /// The paper's text (Appendix G): components `R1, R2, R3`, each agent's `v*` fixed by the
    /// scenario (`target_speed`, `target_speeds`), `R3` on normalised bumper gaps, `r_fail` for
    /// a refused lane change. Character `[c1, c2, c3]`.
    #[default]
    Paper,
    /// The authors' code (DongsuLeeTech/flow, `flow/flow/envs/multiagent/ring/MADLC_Des_Ring.py`,
    /// class `TD3MADLC_DESAccelEnv`): `v*` is part of the character, so `R1` is one component per
    /// value of `target_speed_values` (`R1@3.5`, `R1@4.0`, ...), then `R2`, `R3`. Character
    /// `[c1 1{v*=v_1}, ..., c1 1{v*=v_m}, c2, c3]`: exact and linear, so relabelling a stored
    /// transition with any character is exact. See [`crate::env::eftm_components`].
    Eftm,
}

/// Constants of the reward terms (Appendix G, authors' code where the paper is silent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// `t*`, the minimum time headway in `s*` (s). Authors' code: 1.
    pub t_star: f64,
    /// `|A_max|` in `s*`'s `2 sqrt(|A_min A_max|)` (m/s^2). Authors' code: IDM a = 1.
    pub a: f64,
    /// `|A_min|` in `s*` (m/s^2). Authors' code: IDM b = 1.
    pub b: f64,
    /// `s0`, the minimum gap in `s*` (m). Authors' code: 2.
    pub s0: f64,
    /// Lower bound of R2. Authors' code: -5.
    pub r2_floor: f64,
    /// The fixed term for an infeasible lane change. Authors' code: -0.3.
    pub r_fail: f64,
    /// The factor of `R3` in the `eftm` form: the authors' code multiplies the paper's product
    /// of normalised headways by 130 (`MADLC_Des_Ring.py` lines 165-167). Unused by `paper`.
    pub eftm_r3_scale: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            t_star: 1.0,
            a: 1.0,
            b: 1.0,
            s0: 2.0,
            r2_floor: -5.0,
            r_fail: -0.3,
            eftm_r3_scale: 130.0,
        }
    }
}

/// The Intelligent Driver Model of the human drivers (FLOW's `IDMController` defaults, with the
/// authors' desired-speed range and noise).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdmConfig {
    /// Each human's desired speed `v0` is drawn uniformly in `[v0_min, v0_max]` per episode (m/s).
    pub v0_min: f64,
    /// Upper end of the desired-speed range (m/s); at least `v0_min`.
    pub v0_max: f64,
    /// When not empty, the IDM humans' `v0` is drawn uniformly from these values instead (the
    /// authors' config draws from `np.arange(3.0, 4.0, 0.2)`).
    pub v0_values: Vec<f64>,
    /// When not empty, the lane-changing humans' `v0` is drawn uniformly from these values (the
    /// authors' config: `np.arange(3.5, 4.0, 0.2)`); empty: as the IDM humans.
    pub lc_v0_values: Vec<f64>,
    /// Safe time headway `T` (s).
    pub time_headway: f64,
    /// Maximum acceleration `a` (m/s^2).
    pub accel: f64,
    /// Comfortable deceleration `b` (m/s^2).
    pub decel: f64,
    /// Acceleration exponent `delta`.
    pub delta: f64,
    /// Jam distance `s0` (m).
    pub s0: f64,
    /// Standard deviation of the acceleration noise, per sqrt(s): each step adds
    /// `sqrt(dt) * N(0, noise)` to the IDM acceleration (FLOW's convention).
    pub noise: f64,
}

impl Default for IdmConfig {
    fn default() -> Self {
        Self {
            v0_min: 3.0,
            v0_max: 4.0,
            v0_values: Vec::new(),
            lc_v0_values: Vec::new(),
            time_headway: 1.0,
            accel: 1.0,
            decel: 1.5,
            delta: 4.0,
            s0: 2.0,
            noise: 0.2,
        }
    }
}

/// MOBIL lane changing (Kesting, Treiber & Helbing 2007), symmetric rules, for the `lc` humans.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MobilConfig {
    /// Politeness factor `p`.
    pub politeness: f64,
    /// Changing threshold `Delta a_th` (m/s^2).
    pub threshold: f64,
    /// Maximum safe deceleration imposed on the new follower `b_safe` (m/s^2).
    pub b_safe: f64,
    /// Seconds a human waits after a lane change before it considers another.
    pub cooldown: f64,
}

impl Default for MobilConfig {
    fn default() -> Self {
        Self {
            politeness: 0.5,
            threshold: 0.1,
            b_safe: 4.0,
            cooldown: 2.0,
        }
    }
}

/// One driving scenario. Every field has a documented default; see the module docs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScenarioConfig {
    /// Scenario name (the id is `driving/<name>`).
    pub name: String,
    /// One line for `eftb envs`; empty when the file gives none.
    pub description: String,
    /// Number of lanes `L`; lane 0 is the outermost (rightmost), lane `L-1` the innermost.
    pub lanes: usize,
    /// Ring length along the road's centre line (m). Every lane has this length (SUMO's rule:
    /// positions are comparable across lanes).
    pub length: f64,
    /// Lane width (m).
    pub lane_width: f64,
    /// Speed limit, also every vehicle's maximum speed `v_max` (m/s).
    pub speed_limit: f64,
    /// Step length (s).
    pub dt: f64,
    /// Steps per episode after warm-up (every agent is truncated then).
    pub horizon: usize,
    /// Steps simulated inside `reset` before the episode starts, agents driven by IDM with their
    /// own `v*` as desired speed and no lane changes.
    pub warmup_steps: usize,
    /// Vehicle length along the road (m), the same for every vehicle.
    pub vehicle_length: f64,
    /// Vehicle width across the road (m): the collider box's other side.
    pub vehicle_width: f64,
    /// Policy-driven vehicles, the contract's agents (vehicle indices `0..agents`).
    pub agents: usize,
    /// Humans driven by IDM only, never changing lane (indices after the agents).
    pub idm_humans: usize,
    /// Humans driven by IDM that change lane by MOBIL (indices after the IDM humans).
    pub lc_humans: usize,
    /// Every agent's target speed `v*` (m/s), unless `target_speeds` lists one per agent.
    pub target_speed: f64,
    /// Per-agent `v*`; empty means `target_speed` for all.
    pub target_speeds: Vec<f64>,
    /// Acceleration bounds `[a_min, a_max]` (m/s^2), for agents and humans alike; `-a_min` is also
    /// the braking capability the safety layer assumes of every vehicle.
    pub a_min: f64,
    /// Upper acceleration bound (m/s^2), for agents and humans alike.
    pub a_max: f64,
    /// The agents' own acceleration bounds (their action space), when they differ from
    /// `[a_min, a_max]`: the authors' experiment bounds the learning vehicle at +-1 m/s^2 while
    /// the humans keep their car-following limits. `None`: `a_min` / `a_max`.
    pub agent_a_min: Option<f64>,
    /// The agents' own upper acceleration bound (m/s^2); `None`: `a_max`.
    pub agent_a_max: Option<f64>,
    /// The ranges `[low, high]` of `c1`, `c2`, `c3` that the scenario's training draws from, or
    /// empty (no declared space: the harness's default). In the `eftm` form the space is the
    /// union, over the `v*` values, of the boxes with that value's `R1` weight in the `c1` range
    /// and the other `R1` weights 0 ([`ScenarioConfig::character_space`]).
    pub character_ranges: Vec<[f32; 2]>,
    /// Which reward terms (see [`RewardForm`]).
    pub reward_form: RewardForm,
    /// `eftm` form: the target speeds `v*` a character can choose among, one `R1` component
    /// each (m/s, each in `(0, speed_limit]`, distinct). Unused by `paper`.
    pub target_speed_values: Vec<f64>,
    /// Duration of a lane change's lateral move (s); `0` moves in one step. A lane-change command
    /// while a lane change is under way is ignored (not refused, no `r_fail`).
    pub lane_change_time: f64,
    /// How vehicles are placed at reset (default `random`).
    pub placement: Placement,
    /// Smallest bumper-to-bumper gap at placement (m).
    pub min_spacing: f64,
    /// Initial speed of every vehicle (m/s).
    pub initial_speed: f64,
    /// The safety layer (SUMO's default speed mode): caps each vehicle's speed so that it can
    /// always stop behind its leaders. Off: collisions can happen and end the episode.
    pub safety: bool,
    /// Gap the safety layer keeps to every leader even at standstill (m).
    pub safety_gap: f64,
    /// Agents see leaders and followers within this bumper-to-bumper distance (m); `None` (the
    /// default) sees the nearest ones wherever they are on the ring, as FLOW does.
    pub sensing_range: Option<f64>,
    /// The character the contract reports as each agent's default: `[c1, c2, c3]` (`paper`) or
    /// one weight per `target_speed_values` entry, then `c2, c3` (`eftm`).
    pub default_character: Vec<f32>,
    /// Discount the paper's learners use.
    pub gamma: f32,
    /// The reward terms' constants (TOML table `[reward]`).
    pub reward: RewardConfig,
    /// The humans' car-following model (TOML table `[idm]`); agents use it during warm-up.
    pub idm: IdmConfig,
    /// The lane-changing humans' lane-change rule (TOML table `[mobil]`).
    pub mobil: MobilConfig,
}

impl Default for ScenarioConfig {
    fn default() -> Self {
        Self {
            name: "ring".into(),
            description: String::new(),
            lanes: 5,
            length: 300.0,
            lane_width: 3.2,
            speed_limit: 5.0,
            dt: 0.1,
            horizon: 3000,
            warmup_steps: 0,
            vehicle_length: 5.0,
            vehicle_width: 1.8,
            agents: 21,
            idm_humans: 0,
            lc_humans: 0,
            target_speed: 3.5,
            target_speeds: Vec::new(),
            a_min: -3.0,
            a_max: 3.0,
            agent_a_min: None,
            agent_a_max: None,
            character_ranges: Vec::new(),
            reward_form: RewardForm::Paper,
            target_speed_values: Vec::new(),
            lane_change_time: 1.0,
            placement: Placement::Random,
            min_spacing: 1.0,
            initial_speed: 0.0,
            safety: true,
            safety_gap: 0.5,
            sensing_range: None,
            default_character: vec![1.75, 0.3, 0.3],
            gamma: 0.99,
            reward: RewardConfig::default(),
            idm: IdmConfig::default(),
            mobil: MobilConfig::default(),
        }
    }
}

fn bad(name: &str, value: impl std::fmt::Display, allowed: &str) -> EnvError {
    EnvError::InvalidParameter {
        name: name.into(),
        value: value.to_string(),
        allowed: allowed.into(),
    }
}

impl ScenarioConfig {
    /// Parse a scenario from TOML (unknown keys refused) and validate it.
    pub fn from_toml(text: &str) -> Result<Self, EnvError> {
        let c: Self = toml::from_str(text).map_err(|e| bad("scenario", "TOML", &e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// Every vehicle: agents, IDM humans and lane-changing humans.
    pub fn n_vehicles(&self) -> usize {
        self.agents + self.idm_humans + self.lc_humans
    }

    /// The agents' acceleration bounds (their action space).
    pub fn agent_accel_bounds(&self) -> (f64, f64) {
        (
            self.agent_a_min.unwrap_or(self.a_min),
            self.agent_a_max.unwrap_or(self.a_max),
        )
    }

    /// `K`, the number of reward components: 3 (`paper`), or one per `v*` value plus 2 (`eftm`).
    pub fn n_components(&self) -> usize {
        match self.reward_form {
            RewardForm::Paper => 3,
            RewardForm::Eftm => self.target_speed_values.len() + 2,
        }
    }

    /// The reward components' names, in order.
    pub fn component_names(&self) -> Vec<String> {
        match self.reward_form {
            RewardForm::Paper => ["R1", "R2", "R3"].iter().map(|s| s.to_string()).collect(),
            RewardForm::Eftm => self
                .target_speed_values
                .iter()
                .map(|v| format!("R1@{v:?}"))
                .chain(["R2".to_string(), "R3".to_string()])
                .collect(),
        }
    }

    /// The target speed `v*` a character stands for: in the `eftm` form the `v*` value whose
    /// `R1` weight is largest (the first on a tie), in the `paper` form agent `agent`'s
    /// configured `v*`.
    pub fn target_speed_for(&self, agent: usize, character: &[f32]) -> f64 {
        match self.reward_form {
            RewardForm::Paper => self.target_speed_of(agent),
            RewardForm::Eftm => {
                let m = self.target_speed_values.len();
                let mut best = 0;
                for k in 1..m.min(character.len()) {
                    if character[k] > character[best] {
                        best = k;
                    }
                }
                self.target_speed_values
                    .get(best)
                    .copied()
                    .unwrap_or(self.target_speed)
            }
        }
    }

    /// The declared character space as JSON (see [`eftb_api::Env::character_space`]), when
    /// `character_ranges` is given: a box over `[c1, c2, c3]` in the `paper` form, a union of
    /// one box per `v*` value in the `eftm` form.
    pub fn character_space(&self) -> Option<serde_json::Value> {
        if self.character_ranges.is_empty() {
            return None;
        }
        // The ranges as the file writes them (0.1, not the f32's 0.10000000149).
        let dec = |x: f32| -> f64 { x.to_string().parse().unwrap_or(x as f64) };
        let r: Vec<[f64; 2]> = self
            .character_ranges
            .iter()
            .map(|&[a, b]| [dec(a), dec(b)])
            .collect();
        let c23 = |low: &mut Vec<f64>, high: &mut Vec<f64>| {
            for range in &r[1..] {
                low.push(range[0]);
                high.push(range[1]);
            }
        };
        match self.reward_form {
            RewardForm::Paper => {
                let (mut low, mut high) = (vec![r[0][0]], vec![r[0][1]]);
                c23(&mut low, &mut high);
                Some(serde_json::json!({"kind": "box", "low": low, "high": high}))
            }
            RewardForm::Eftm => {
                let m = self.target_speed_values.len();
                let boxes: Vec<serde_json::Value> = (0..m)
                    .map(|k| {
                        let (mut low, mut high) = (vec![0.0f64; m], vec![0.0f64; m]);
                        low[k] = r[0][0];
                        high[k] = r[0][1];
                        c23(&mut low, &mut high);
                        serde_json::json!({"low": low, "high": high})
                    })
                    .collect();
                Some(serde_json::json!({"kind": "union", "boxes": boxes}))
            }
        }
    }

    /// Agent `i`'s target speed `v*`.
    pub fn target_speed_of(&self, agent: usize) -> f64 {
        self.target_speeds
            .get(agent)
            .copied()
            .unwrap_or(self.target_speed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_unknown_keys_refused() {
        ScenarioConfig::default().validate().unwrap();
        let err = ScenarioConfig::from_toml("lanez = 3").unwrap_err();
        assert!(err.to_string().contains("lanez"), "{err}");
        let err = ScenarioConfig::from_toml("lanes = 0").unwrap_err();
        assert!(err.to_string().contains("lanes"), "{err}");
        let err = ScenarioConfig::from_toml("agents = 200\nlanes = 1").unwrap_err();
        assert!(err.to_string().contains("length"), "{err}");
    }
}
