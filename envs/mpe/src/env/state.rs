//! The world state as JSON ([`eftb_api::Env::state`] / [`eftb_api::Env::set_state`]): its layout and the checked
//! conversion from and to an [`MpeEnv`].

use eftb_api::EnvError;
use serde::{Deserialize, Serialize};

use super::{Kind, MpeEnv};

/// The world state as JSON ([`eftb_api::Env::state`] / [`eftb_api::Env::set_state`]).
///
/// ```json
/// {
///   "scenario": "mpe/simple_adversary",
///   "step": 0,
///   "agents": [ { "name": "adversary_0", "pos": [0.1, -0.3], "vel": [0.0, 0.0] }, ... ],
///   "landmarks": [ { "pos": [0.5, 0.2] }, ... ],
///   "goal": 1
/// }
/// ```
///
/// * `agents`: every agent in mpe2's order (see [`eftb_api::Env::spec`]), position and velocity (f64).
/// * `landmarks`: every landmark (spread's landmarks, adversary's landmarks, tag's obstacles);
///   landmarks never move.
/// * `goal`: simple_adversary only, the index of the goal landmark.
/// * `step`: steps taken since the episode started (the episode is truncated at `max_cycles`).
/// * `scenario` and each agent's `name` may be left out; when given they must match.
/// * `contacts`: the count behind the episode metric (simple_spread: colliding agent pairs,
///   simple_tag: tags, summed over the steps taken); left out when 0.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldState {
    /// The scenario id (`mpe/simple_tag`); always written, optional on reading, and refused
    /// when it names another scenario.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    /// Steps taken, at most `max_cycles` (at `max_cycles` the episode is over).
    pub step: usize,
    /// One entry per agent, in the spec's order; the count must match.
    pub agents: Vec<AgentState>,
    /// One entry per landmark (or obstacle); the count must match.
    pub landmarks: Vec<LandmarkState>,
    /// simple_adversary: the goal landmark's index, required; `None` (absent) for the others.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<usize>,
    /// The episode metric's running count (colliding agent pairs or tags); 0 when absent.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub contacts: u64,
}

fn is_zero(x: &u64) -> bool {
    *x == 0
}

/// One agent's part of [`WorldState`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentState {
    /// The agent's name (`adversary_0`); optional on reading, must match the spec when given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Position `[x, y]` in world units (finite).
    pub pos: [f64; 2],
    /// Velocity `[vx, vy]` in world units per unit time (finite; mpe2 integrates with `dt = 0.1`).
    pub vel: [f64; 2],
}

/// One landmark's part of [`WorldState`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LandmarkState {
    /// Position `[x, y]` in world units (finite; fixed for the episode).
    pub pos: [f64; 2],
}

impl MpeEnv {
    /// The current world state (as [`eftb_api::Env::state`] writes it, typed).
    pub fn world_state(&self) -> WorldState {
        let na = self.layout.n_agents();
        WorldState {
            scenario: Some(self.spec.id.clone()),
            step: self.steps,
            agents: (0..na)
                .map(|i| AgentState {
                    name: Some(self.spec.agents[i].name.clone()),
                    pos: self.pos[i],
                    vel: self.vel[i],
                })
                .collect(),
            landmarks: self.pos[na..]
                .iter()
                .map(|&pos| LandmarkState { pos })
                .collect(),
            goal: (self.cfg.kind == Kind::Adversary).then_some(self.goal),
            contacts: self.contacts,
        }
    }

    /// Start from a typed world state (checked: counts, names, goal, finiteness, step).
    pub fn set_world_state(&mut self, s: &WorldState) -> Result<(), EnvError> {
        let na = self.layout.n_agents();
        let nl = self.layout.n_landmarks;
        if let Some(id) = &s.scenario {
            if id != &self.spec.id {
                return Err(EnvError::state(
                    "scenario",
                    format!(
                        "state is for '{id}', this environment is '{}'",
                        self.spec.id
                    ),
                ));
            }
        }
        if s.agents.len() != na {
            return Err(EnvError::state(
                "agents",
                format!("need {na} agents, got {}", s.agents.len()),
            ));
        }
        if s.landmarks.len() != nl {
            return Err(EnvError::state(
                "landmarks",
                format!("need {nl} landmarks, got {}", s.landmarks.len()),
            ));
        }
        for (i, a) in s.agents.iter().enumerate() {
            if let Some(name) = &a.name {
                if name != &self.spec.agents[i].name {
                    return Err(EnvError::state(
                        format!("agents[{i}].name"),
                        format!("expected '{}', got '{name}'", self.spec.agents[i].name),
                    ));
                }
            }
            if !a.pos.iter().chain(&a.vel).all(|v| v.is_finite()) {
                return Err(EnvError::state(
                    format!("agents[{i}]"),
                    "pos and vel must be finite",
                ));
            }
        }
        for (j, l) in s.landmarks.iter().enumerate() {
            if !l.pos.iter().all(|v| v.is_finite()) {
                return Err(EnvError::state(
                    format!("landmarks[{j}].pos"),
                    "must be finite",
                ));
            }
        }
        let goal = match (self.cfg.kind, s.goal) {
            (Kind::Adversary, Some(g)) if g < nl => g,
            (Kind::Adversary, Some(g)) => {
                return Err(EnvError::state(
                    "goal",
                    format!("{g} is not a landmark index in 0..{nl}"),
                ))
            }
            (Kind::Adversary, None) => {
                return Err(EnvError::state(
                    "goal",
                    "simple_adversary needs the goal landmark index",
                ))
            }
            (_, Some(_)) => {
                return Err(EnvError::state(
                    "goal",
                    "only simple_adversary has a goal landmark",
                ))
            }
            (_, None) => 0,
        };
        if s.step > self.cfg.max_cycles {
            return Err(EnvError::state(
                "step",
                format!("{} is past max_cycles = {}", s.step, self.cfg.max_cycles),
            ));
        }
        for (i, a) in s.agents.iter().enumerate() {
            self.pos[i] = a.pos;
            self.vel[i] = a.vel;
        }
        for (j, l) in s.landmarks.iter().enumerate() {
            self.pos[na + j] = l.pos;
        }
        self.goal = goal;
        self.steps = s.step;
        self.contacts = s.contacts;
        self.components.fill(0.0);
        self.ready = true;
        Ok(())
    }
}
