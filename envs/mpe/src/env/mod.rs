//! [`MpeEnv`]: the three scenarios behind one [`Env`] implementation: the scenario set-up and
//! the step and observations here, the JSON world state in [`state`], rewards and episode
//! metrics in [`rewards`].

use eftb_api::{
    Action, ActionSpace, AgentSpec, AgentStatus, BoxSpace, Collect, DiscreteSpace, Env, EnvError,
    EnvSpec,
};
use serde::Deserialize;

use crate::rng::NumpyRng;
use crate::world::{self, AgentProps, Layout};

/// Number of action choices / continuous action dimension: `[no_action, left, right, down, up]`.
pub const ACTION_DIM: usize = 5;
/// Discount the paper's learners use on MPE.
pub const GAMMA: f32 = 0.95;

/// Which mpe2 scenario an [`MpeEnv`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// `simple_spread_v3`: `N` agents cover `N` landmarks without colliding.
    Spread,
    /// `simple_adversary_v3`: one adversary, `N` good agents, `N` landmarks (one is the goal).
    Adversary,
    /// `simple_tag_v3`: adversaries (slow) chase good agents (fast) around obstacles.
    Tag,
}

impl Kind {
    /// The scenario id, e.g. `mpe/simple_spread`.
    pub fn id(self) -> &'static str {
        match self {
            Kind::Spread => "mpe/simple_spread",
            Kind::Adversary => "mpe/simple_adversary",
            Kind::Tag => "mpe/simple_tag",
        }
    }

    /// Names of the two reward components.
    pub fn components(self) -> [&'static str; 2] {
        match self {
            Kind::Spread => ["distance", "collision"],
            Kind::Adversary => ["good_distance", "adversary_distance"],
            Kind::Tag => ["tag", "boundary"],
        }
    }
}

/// The resolved parameters of one MPE scenario (mpe2's constructor arguments).
#[derive(Clone, Debug, PartialEq)]
pub struct MpeConfig {
    /// The scenario; it decides which of the other fields are read.
    pub kind: Kind,
    /// Spread: agents = landmarks = `N`. Adversary: good agents = landmarks = `N`.
    pub n: usize,
    /// Tag only.
    pub num_good: usize,
    /// Tag only (adversary always has one).
    pub num_adversaries: usize,
    /// Tag only.
    pub num_obstacles: usize,
    /// Spread only: weight of the local (collision) reward.
    pub local_ratio: f64,
    /// Steps until every agent is truncated (mpe2's default 25); at least 1.
    pub max_cycles: usize,
    /// `Box(0, 1)^5` actions (mpe2's `continuous_actions=True`) instead of `Discrete(5)`.
    pub continuous_actions: bool,
}

impl MpeConfig {
    /// mpe2's defaults for a scenario.
    pub fn default_for(kind: Kind) -> Self {
        Self {
            kind,
            n: match kind {
                Kind::Spread => 3,
                _ => 2,
            },
            num_good: 1,
            num_adversaries: 3,
            num_obstacles: 2,
            local_ratio: 0.5,
            max_cycles: 25,
            continuous_actions: false,
        }
    }

    /// The same config with [`MpeConfig::continuous_actions`] set to `yes`.
    pub fn continuous(mut self, yes: bool) -> Self {
        self.continuous_actions = yes;
        self
    }
}

mod render;
pub mod rewards;
pub mod state;

pub use rewards::OCCUPIED_DISTANCE;
pub use state::{AgentState, LandmarkState, WorldState};

/// One of mpe2's simple_spread / simple_adversary / simple_tag, with mpe2 1.1.1's physics,
/// observations and rewards. See the [crate docs](crate).
#[derive(Clone, Debug)]
pub struct MpeEnv {
    spec: EnvSpec,
    cfg: MpeConfig,
    layout: Layout,
    n_adversaries: usize,
    /// Every entity: agents first, then landmarks.
    pos: Vec<[f64; 2]>,
    vel: Vec<[f64; 2]>,
    force: Vec<[f64; 2]>,
    goal: usize,
    steps: usize,
    ready: bool,
    /// `K = 2` components per agent, agent-major.
    components: Vec<f32>,
    /// simple_spread: colliding agent pairs, simple_tag: tags, summed over the episode's steps.
    contacts: u64,
}

impl MpeEnv {
    /// Build a scenario. User parameters go through [`crate::config_from_params`], which
    /// range-checks them; a config built by hand must have at least one agent of each kind the
    /// scenario needs and `max_cycles >= 1` (a programmer error panics here).
    pub fn new(cfg: MpeConfig) -> Self {
        let needs = match cfg.kind {
            Kind::Spread | Kind::Adversary => cfg.n >= 1,
            Kind::Tag => cfg.num_good >= 1 && cfg.num_adversaries >= 1,
        };
        assert!(
            needs && cfg.max_cycles >= 1,
            "MpeConfig needs at least one agent of each kind and max_cycles >= 1: {cfg:?}"
        );
        let (agents, n_landmarks, landmark_size, landmark_collide, names) = scenario_agents(&cfg);
        let n_adversaries = agents.iter().filter(|a| a.adversary).count();
        let layout = Layout::new(agents, n_landmarks, landmark_size, landmark_collide);
        let na = layout.n_agents();
        let agent_specs = agent_specs(&cfg, &layout, n_adversaries, names);
        let spec = EnvSpec::new(
            cfg.kind.id(),
            agent_specs,
            cfg.kind.components(),
            cfg.max_cycles,
            GAMMA,
        )
        .with_params(resolved_params(&cfg));
        let ne = layout.n_entities();
        Self {
            spec,
            n_adversaries,
            pos: vec![[0.0; 2]; ne],
            vel: vec![[0.0; 2]; na],
            force: vec![[0.0; 2]; na],
            goal: 0,
            steps: 0,
            ready: false,
            components: vec![0.0; 2 * na],
            contacts: 0,
            layout,
            cfg,
        }
    }

    /// The configuration this environment was built from (after parameter resolution).
    pub fn config(&self) -> &MpeConfig {
        &self.cfg
    }

    /// The action force of one agent (`SimpleEnv._set_action`).
    #[inline]
    fn action_force(&self, agent: usize, a: &Action) -> [f64; 2] {
        let mut u = [0.0f64; 2];
        if self.cfg.continuous_actions {
            let c = &a.continuous;
            // mpe2 takes the differences in f32 (the action's dtype), then widens.
            u[0] += (c[2] - c[1]) as f64;
            u[1] += (c[4] - c[3]) as f64;
        } else {
            // `[no_action, left, right, down, up]`, looked up rather than branched on: random
            // choices made the branch unpredictable.
            const MOVES: [[f64; 2]; ACTION_DIM] =
                [[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]];
            if let Some(m) = a.discrete.and_then(|d| MOVES.get(usize::try_from(d).ok()?)) {
                u = *m;
            }
        }
        let s = self.layout.agents[agent].sensitivity;
        [u[0] * s, u[1] * s]
    }

    /// Whether a step may be taken now.
    #[inline]
    fn check_steppable(&self) -> Result<(), EnvError> {
        if !self.ready {
            return Err(EnvError::NotReset);
        }
        if self.steps >= self.cfg.max_cycles {
            return Err(EnvError::EpisodeFinished);
        }
        Ok(())
    }

    /// One step with checked actions: the action forces, the physics, the rewards.
    #[inline]
    fn advance(&mut self, actions: &[Action]) {
        for (i, a) in actions.iter().enumerate() {
            self.force[i] = self.action_force(i, a);
        }
        world::step(&self.layout, &mut self.pos, &mut self.vel, &mut self.force);
        self.steps += 1;
        self.compute_rewards();
    }

    /// Draw mpe2's initial state from `rng` (`Scenario.reset_world`).
    fn draw_initial(&mut self, rng: &mut NumpyRng) {
        let na = self.layout.n_agents();
        let nl = self.layout.n_landmarks;
        if self.cfg.kind == Kind::Adversary {
            self.goal = rng.integers(nl as u32) as usize;
        }
        for i in 0..na {
            self.pos[i] = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
            self.vel[i] = [0.0, 0.0];
        }
        let r = if self.cfg.kind == Kind::Tag { 0.9 } else { 1.0 };
        for j in 0..nl {
            self.pos[na + j] = [rng.uniform(-r, r), rng.uniform(-r, r)];
        }
    }
}
/// What [`scenario_agents`] returns: every agent's properties, the number of landmarks, their
/// radius, whether they collide, and every agent's `(name, team)`.
type ScenarioAgents = (
    Vec<AgentProps>,
    usize,
    f64,
    bool,
    Vec<(String, &'static str)>,
);

/// mpe2's `make_world` of the scenario: the agents (adversaries first) with their size,
/// sensitivity, speed limit and collision flag, the landmarks (or obstacles), and the names.
fn scenario_agents(cfg: &MpeConfig) -> ScenarioAgents {
    match cfg.kind {
        Kind::Spread => {
            let a = AgentProps {
                size: 0.15,
                sensitivity: world::DEFAULT_SENSITIVITY,
                max_speed: None,
                collide: true,
                adversary: false,
            };
            let names: Vec<(String, &str)> = (0..cfg.n)
                .map(|i| (format!("agent_{i}"), "agent"))
                .collect();
            (vec![a; cfg.n], cfg.n, 0.05, false, names)
        }
        Kind::Adversary => {
            let props = |adversary| AgentProps {
                size: 0.15,
                sensitivity: world::DEFAULT_SENSITIVITY,
                max_speed: None,
                collide: false,
                adversary,
            };
            let mut agents = vec![props(true)];
            agents.extend(std::iter::repeat_n(props(false), cfg.n));
            let mut names = vec![("adversary_0".to_string(), "adversary")];
            names.extend((0..cfg.n).map(|i| (format!("agent_{i}"), "good")));
            (agents, cfg.n, 0.08, false, names)
        }
        Kind::Tag => {
            let props = |adversary: bool| AgentProps {
                size: if adversary { 0.075 } else { 0.05 },
                sensitivity: if adversary { 3.0 } else { 4.0 },
                max_speed: Some(if adversary { 1.0 } else { 1.3 }),
                collide: true,
                adversary,
            };
            let mut agents = vec![props(true); cfg.num_adversaries];
            agents.extend(std::iter::repeat_n(props(false), cfg.num_good));
            let mut names: Vec<(String, &str)> = (0..cfg.num_adversaries)
                .map(|i| (format!("adversary_{i}"), "adversary"))
                .collect();
            names.extend((0..cfg.num_good).map(|i| (format!("agent_{i}"), "good")));
            (agents, cfg.num_obstacles, 0.2, true, names)
        }
    }
}

/// Every agent's [`AgentSpec`]: its observation length (mpe2's `observation` of the
/// scenario), the action space of the config, and the default character that reproduces
/// mpe2's reward.
fn agent_specs(
    cfg: &MpeConfig,
    layout: &Layout,
    n_adversaries: usize,
    names: Vec<(String, &'static str)>,
) -> Vec<AgentSpec> {
    let n_landmarks = layout.n_landmarks;
    let na = layout.n_agents();
    let n_good = na - n_adversaries;
    let action = if cfg.continuous_actions {
        ActionSpace::continuous(BoxSpace::uniform(ACTION_DIM, 0.0, 1.0))
    } else {
        ActionSpace::discrete(DiscreteSpace::new(ACTION_DIM as u32))
    };
    let lr = cfg.local_ratio as f32;
    names
        .into_iter()
        .enumerate()
        .map(|(i, (name, team))| {
            let adversary = layout.agents[i].adversary;
            let obs_dim = match cfg.kind {
                Kind::Spread => 4 + 2 * n_landmarks + 4 * (na - 1),
                Kind::Adversary if adversary => 2 * n_landmarks + 2 * (na - 1),
                Kind::Adversary => 2 + 2 * n_landmarks + 2 * (na - 1),
                Kind::Tag => {
                    4 + 2 * n_landmarks + 2 * (na - 1) + 2 * (n_good - usize::from(!adversary))
                }
            };
            let default_character = match cfg.kind {
                Kind::Spread => vec![1.0 - lr, lr],
                Kind::Adversary if adversary => vec![0.0, -1.0],
                Kind::Adversary => vec![1.0, 1.0],
                Kind::Tag if adversary => vec![1.0, 0.0],
                Kind::Tag => vec![1.0, 1.0],
            };
            AgentSpec::new(
                name,
                team,
                BoxSpace::unbounded(obs_dim),
                action.clone(),
                default_character,
            )
        })
        .collect()
}

/// The resolved parameters the spec lists (`EnvSpec::params`): the scenario's own, then
/// `max_cycles` and `continuous_actions`, each as `eftb envs` names it.
fn resolved_params(cfg: &MpeConfig) -> Vec<(String, String)> {
    let mut params = Vec::new();
    match cfg.kind {
        Kind::Spread => {
            params.push(("N".into(), cfg.n.to_string()));
            params.push(("local_ratio".into(), cfg.local_ratio.to_string()));
        }
        Kind::Adversary => params.push(("N".into(), cfg.n.to_string())),
        Kind::Tag => {
            params.push(("num_good".into(), cfg.num_good.to_string()));
            params.push(("num_adversaries".into(), cfg.num_adversaries.to_string()));
            params.push(("num_obstacles".into(), cfg.num_obstacles.to_string()));
        }
    }
    params.push(("max_cycles".into(), cfg.max_cycles.to_string()));
    params.push((
        "continuous_actions".into(),
        cfg.continuous_actions.to_string(),
    ));
    params
}

/// Write `to - from` into `out[0..2]`, as f32.
#[inline]
fn rel(out: &mut [f32], to: [f64; 2], from: [f64; 2]) {
    out[0] = (to[0] - from[0]) as f32;
    out[1] = (to[1] - from[1]) as f32;
}

/// Write `p - from` for every `p` of `points` into the front of `out` (two entries each, as
/// f32); returns the rest of `out`. One bounds check for the whole run (panics when `out` is
/// too short, like indexing).
#[inline]
fn put_rel<'a>(out: &'a mut [f32], points: &[[f64; 2]], from: [f64; 2]) -> &'a mut [f32] {
    let (head, rest) = out.split_at_mut(2 * points.len());
    for (o, p) in head.chunks_exact_mut(2).zip(points) {
        o[0] = (p[0] - from[0]) as f32;
        o[1] = (p[1] - from[1]) as f32;
    }
    rest
}

/// Write `v` for every `v` of `vels` into the front of `out`, as f32; returns the rest.
#[inline]
fn put_vec<'a>(out: &'a mut [f32], vels: &[[f64; 2]]) -> &'a mut [f32] {
    let (head, rest) = out.split_at_mut(2 * vels.len());
    for (o, v) in head.chunks_exact_mut(2).zip(vels) {
        o[0] = v[0] as f32;
        o[1] = v[1] as f32;
    }
    rest
}

impl Env for MpeEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    /// Exactly mpe2's `env.reset(seed=seed)`: the same initial world state.
    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        let mut rng = NumpyRng::new(seed);
        self.draw_initial(&mut rng);
        self.steps = 0;
        self.contacts = 0;
        self.components.fill(0.0);
        self.ready = true;
        Ok(())
    }

    fn set_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s =
            WorldState::deserialize(state).map_err(|e| EnvError::state("state", e.to_string()))?;
        self.set_world_state(&s)
    }

    fn state(&self) -> serde_json::Value {
        serde_json::to_value(self.world_state()).expect("a world state serialises")
    }

    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        self.check_steppable()?;
        self.check_actions(actions)?;
        self.advance(actions);
        Ok(())
    }

    /// One pass: the step without the second check of the actions, then the components
    /// (every fixed term is 0) and statuses (every agent is truncated together).
    fn step_collect(
        &mut self,
        actions: &[Action],
        characters: &[f32],
        out: Collect<'_>,
    ) -> Result<bool, EnvError> {
        self.check_steppable()?;
        debug_assert!(self.check_actions(actions).is_ok());
        self.advance(actions);
        out.components.copy_from_slice(&self.components);
        out.fixed.fill(0.0);
        for ((r, c), comps) in out
            .rewards
            .iter_mut()
            .zip(characters.chunks_exact(2))
            .zip(self.components.chunks_exact(2))
        {
            *r = eftb_api::reward(c, comps, 0.0);
        }
        let finished = self.steps >= self.cfg.max_cycles;
        out.terminated.fill(false);
        out.truncated.fill(finished);
        Ok(finished)
    }

    fn observe_all(&self, stride: usize, out: &mut [f32]) {
        for (i, a) in self.spec.agents.iter().enumerate() {
            let dim = a.observation.dim();
            self.observe(i, &mut out[i * stride..i * stride + dim]);
        }
    }

    /// The contract's check, with a fast path for the usual well-formed joint action (every
    /// action is checked on every step, so walking the spaces showed in profiles); anything
    /// the fast path does not accept goes through the spaces, which name what is wrong.
    fn check_actions(&self, actions: &[Action]) -> Result<(), EnvError> {
        let well_formed = actions.len() == self.layout.n_agents()
            && if self.cfg.continuous_actions {
                actions.iter().all(|a| {
                    a.discrete.is_none()
                        && a.continuous.len() == ACTION_DIM
                        && a.continuous.iter().all(|&v| (0.0..=1.0).contains(&v))
                })
            } else {
                actions.iter().all(|a| {
                    a.continuous.is_empty()
                        && matches!(a.discrete, Some(d) if (0..ACTION_DIM as i32).contains(&d))
                })
            };
        if well_formed {
            return Ok(());
        }
        let agents = &self.spec.agents;
        if actions.len() != agents.len() {
            return Err(EnvError::ActionCount {
                expected: agents.len(),
                got: actions.len(),
            });
        }
        for (i, (a, s)) in actions.iter().zip(agents).enumerate() {
            s.action.check(i, a)?;
        }
        Ok(())
    }

    fn observe(&self, agent: usize, out: &mut [f32]) {
        let na = self.layout.n_agents();
        let me = self.pos[agent];
        let (agents, landmarks) = self.pos.split_at(na);
        // Every landmark's, then every other agent's position relative to mine (written run by
        // run: no per-entry index arithmetic in this hot path).
        let landmarks_and_others = |out: &mut [f32]| -> usize {
            let before = out.len();
            let rest = put_rel(out, landmarks, me);
            let rest = put_rel(rest, &agents[..agent], me);
            let rest = put_rel(rest, &agents[agent + 1..], me);
            before - rest.len()
        };
        match self.cfg.kind {
            Kind::Spread => {
                let rest = put_vec(out, &self.vel[agent..agent + 1]);
                let rest = put_vec(rest, &[me]);
                let k = landmarks_and_others(rest);
                // The others' communication state: spread's agents are silent, so zeros.
                rest[k..k + 2 * (na - 1)].fill(0.0);
            }
            Kind::Adversary => {
                let mut k = 0;
                if agent >= self.n_adversaries {
                    rel(out, landmarks[self.goal], me);
                    k = 2;
                }
                landmarks_and_others(&mut out[k..]);
            }
            Kind::Tag => {
                let rest = put_vec(out, &self.vel[agent..agent + 1]);
                let rest = put_vec(rest, &[me]);
                let k = landmarks_and_others(rest);
                // The other good agents' velocities.
                let good = self.n_adversaries;
                let rest = &mut rest[k..];
                if agent < good {
                    put_vec(rest, &self.vel[good..na]);
                } else {
                    let rest = put_vec(rest, &self.vel[good..agent]);
                    put_vec(rest, &self.vel[agent + 1..na]);
                }
            }
        }
    }

    fn reward_components(&self, agent: usize) -> &[f32] {
        &self.components[2 * agent..2 * agent + 2]
    }

    fn fixed_reward(&self, _agent: usize) -> f32 {
        0.0
    }

    fn status(&self, _agent: usize) -> AgentStatus {
        AgentStatus {
            terminated: false,
            truncated: self.ready && self.steps >= self.cfg.max_cycles,
        }
    }

    /// Every other agent: each scenario's observation holds every other agent's position.
    fn visible_agents(&self, agent: usize, out: &mut Vec<usize>) {
        out.clear();
        out.extend((0..self.layout.n_agents()).filter(|&j| j != agent));
    }

    /// Discrete 0 (`no_action`), or the zero vector in continuous mode.
    fn null_action(&self, _agent: usize) -> Action {
        if self.cfg.continuous_actions {
            Action::continuous(vec![0.0; ACTION_DIM])
        } else {
            Action::discrete(0)
        }
    }

    fn render(&self) -> Option<&dyn eftb_api::Render> {
        Some(self)
    }

    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.clone())
    }

    fn step_count(&self) -> usize {
        self.steps
    }

    /// simple_spread: `collisions` and `occupied_landmarks`; simple_tag: `tags`;
    /// simple_adversary: none (see [`MpeEnv::metrics`]).
    fn episode_metrics(&self) -> Vec<(String, f64)> {
        self.metrics()
    }
}
