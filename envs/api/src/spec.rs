//! What an environment and its agents are: [`EnvSpec`] (id, agents, reward components,
//! parameters) and [`AgentSpec`] (name, team, spaces, default character), with their
//! constructors. Re-exported at the crate root, where the paths are `eftb_api::EnvSpec` and
//! `eftb_api::AgentSpec`.

use serde::{Deserialize, Serialize};

use crate::{ActionSpace, BoxSpace};

/// What one agent is: its name, team, spaces, and the character that reproduces the original
/// environment's reward.
///
/// Build it with [`AgentSpec::new`]: the struct is `#[non_exhaustive]`, so a field added later
/// (with a default) does not break a backend's construction (see
/// [the compatibility rules](crate#compatibility-what-breaks-a-backend)). The fields stay public
/// to read and to change after construction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct AgentSpec {
    /// Name as the original environment spells it (`agent_0`, `adversary_0`, `veh_3`, ...).
    pub name: String,
    /// Team or kind (`agent`, `adversary`, `good`, ...); agents of one team share a policy shape.
    pub team: String,
    /// What [`Env::observe`](crate::Env::observe) writes for this agent: its length is the observation size, and
    /// its bounds are often infinite.
    pub observation: BoxSpace,
    /// What [`Env::step`](crate::Env::step) accepts from this agent: a finite box, a discrete range, or both.
    pub action: ActionSpace,
    /// `c` such that `c . components + fixed` is the original environment's reward.
    pub default_character: Vec<f32>,
}

/// What an environment is: its id, agents, reward components and parameters.
///
/// Build it with [`EnvSpec::new`] (the required fields) and the `with_*` methods (the optional
/// ones: [`EnvSpec::with_fixed_reward`], [`EnvSpec::with_params`],
/// [`EnvSpec::with_global_state_dim`]). The struct is `#[non_exhaustive]`, so a field added later
/// (with a default) does not break a backend's construction (see
/// [the compatibility rules](crate#compatibility-what-breaks-a-backend)). The fields stay public
/// to read and to change after construction.
///
/// ```
/// use eftb_api::{ActionSpace, AgentSpec, BoxSpace, DiscreteSpace, EnvSpec};
///
/// // Only the required fields, as a backend outside this crate writes it.
/// let agent = AgentSpec::new(
///     "agent_0",
///     "agent",
///     BoxSpace::uniform(3, -1.0, 1.0),
///     ActionSpace::discrete(DiscreteSpace::new(2)),
///     vec![1.0],
/// );
/// let spec = EnvSpec::new("mine/task", vec![agent; 2], ["score"], 50, 0.99);
/// assert_eq!(spec.fixed_reward, None);
/// assert!(spec.params.is_empty());
/// assert_eq!(spec.global_state_dim, None);
/// assert_eq!(spec.state_dim(), 6);
///
/// // The optional fields, each by name.
/// let spec = spec
///     .with_fixed_reward("r_fail")
///     .with_params(vec![("n".into(), "2".into())])
///     .with_global_state_dim(4);
/// assert_eq!(spec.fixed_reward.as_deref(), Some("r_fail"));
/// assert_eq!(spec.state_dim(), 4);
/// ```
///
/// A struct literal does not compile outside this crate, so adding a field cannot break one:
///
/// ```compile_fail,E0639
/// use eftb_api::{ActionSpace, AgentSpec, BoxSpace, DiscreteSpace};
///
/// let agent = AgentSpec {
///     name: "agent_0".into(),
///     team: "agent".into(),
///     observation: BoxSpace::uniform(3, -1.0, 1.0),
///     action: ActionSpace::discrete(DiscreteSpace::new(2)),
///     default_character: vec![1.0],
/// };
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct EnvSpec {
    /// `backend/scenario`, e.g. `mpe/simple_spread`, `driving/ring`.
    pub id: String,
    /// One entry per agent, in index order (`0..n_agents()`); every agent has the same `K`
    /// reward components.
    pub agents: Vec<AgentSpec>,
    /// Names of the `K` reward components, in order.
    pub reward_components: Vec<String>,
    /// Name of the fixed term (e.g. `r_fail`), or `None` when it is always zero.
    pub fixed_reward: Option<String>,
    /// Steps after which every agent is truncated.
    pub max_steps: usize,
    /// Discount the paper's learners use on this environment.
    pub gamma: f32,
    /// The parameters this environment was built with, resolved (`name`, `value`).
    pub params: Vec<(String, String)>,
    /// Length of [`Env::global_state`](crate::Env::global_state) when the backend gives its own global state; `None`
    /// means the default, the concatenation of every agent's observation (see
    /// [`EnvSpec::state_dim`]).
    #[serde(default)]
    pub global_state_dim: Option<usize>,
}

impl AgentSpec {
    /// An agent with every field given (all of an agent's fields are required today; a field
    /// added later gets a default here and a `with_*` method).
    pub fn new(
        name: impl Into<String>,
        team: impl Into<String>,
        observation: BoxSpace,
        action: ActionSpace,
        default_character: Vec<f32>,
    ) -> Self {
        Self {
            name: name.into(),
            team: team.into(),
            observation,
            action,
            default_character,
        }
    }
}

impl EnvSpec {
    /// An environment from its required fields; the optional ones take their defaults: no fixed
    /// reward term (`fixed_reward: None`), no parameters, and the default global state
    /// (`global_state_dim: None`). Set them with the `with_*` methods.
    pub fn new<S: Into<String>>(
        id: impl Into<String>,
        agents: Vec<AgentSpec>,
        reward_components: impl IntoIterator<Item = S>,
        max_steps: usize,
        gamma: f32,
    ) -> Self {
        Self {
            id: id.into(),
            agents,
            reward_components: reward_components.into_iter().map(Into::into).collect(),
            fixed_reward: None,
            max_steps,
            gamma,
            params: Vec::new(),
            global_state_dim: None,
        }
    }

    /// The name of the fixed reward term ([`EnvSpec::fixed_reward`], e.g. `r_fail`).
    pub fn with_fixed_reward(mut self, name: impl Into<String>) -> Self {
        self.fixed_reward = Some(name.into());
        self
    }

    /// The resolved parameters the environment was built with ([`EnvSpec::params`]).
    pub fn with_params(mut self, params: Vec<(String, String)>) -> Self {
        self.params = params;
        self
    }

    /// The length of the backend's own global state ([`EnvSpec::global_state_dim`]).
    pub fn with_global_state_dim(mut self, dim: usize) -> Self {
        self.global_state_dim = Some(dim);
        self
    }

    /// `N`, the number of agents (the length of [`EnvSpec::agents`]).
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }

    /// `K`, the number of reward components.
    pub fn n_components(&self) -> usize {
        self.reward_components.len()
    }

    /// Length of the global state [`Env::global_state`](crate::Env::global_state) writes (centralised critics and
    /// mixers read it): the backend's own size, or the sum of the observation sizes.
    pub fn state_dim(&self) -> usize {
        self.global_state_dim
            .unwrap_or_else(|| self.agents.iter().map(|a| a.observation.dim()).sum())
    }

    /// The distinct teams (`AgentSpec::team`) in order of first appearance, each with its
    /// agents' indices. Learners build one network per team.
    pub fn teams(&self) -> Vec<(String, Vec<usize>)> {
        let mut out: Vec<(String, Vec<usize>)> = Vec::new();
        for (i, a) in self.agents.iter().enumerate() {
            match out.iter_mut().find(|(t, _)| *t == a.team) {
                Some((_, v)) => v.push(i),
                None => out.push((a.team.clone(), vec![i])),
            }
        }
        out
    }
}

#[cfg(test)]
#[cfg(test)]
mod tests {
    use super::*;
    use crate::DiscreteSpace;

    /// The constructors give exactly what the struct literals they replace gave: the same value
    /// and byte-identical JSON, with and without the optional fields.
    #[test]
    fn constructors_equal_the_literals_and_their_json() {
        let agent = AgentSpec {
            name: "veh_0".into(),
            team: "agent".into(),
            observation: BoxSpace::unbounded(3),
            action: ActionSpace::hybrid(
                BoxSpace::uniform(1, -3.0, 3.0),
                DiscreteSpace::symmetric(1),
            ),
            default_character: vec![1.0, 0.5],
        };
        let built = AgentSpec::new(
            "veh_0",
            "agent",
            BoxSpace::unbounded(3),
            ActionSpace::hybrid(BoxSpace::uniform(1, -3.0, 3.0), DiscreteSpace::symmetric(1)),
            vec![1.0, 0.5],
        );
        assert_eq!(built, agent);
        let bare = EnvSpec {
            id: "t/bare".into(),
            agents: vec![agent.clone(); 2],
            reward_components: vec!["a".into(), "b".into()],
            fixed_reward: None,
            max_steps: 9,
            gamma: 0.9,
            params: Vec::new(),
            global_state_dim: None,
        };
        let full = EnvSpec {
            id: "t/full".into(),
            fixed_reward: Some("r_fail".into()),
            params: vec![("n".into(), "2".into())],
            global_state_dim: Some(7),
            ..bare.clone()
        };
        let bare_built = EnvSpec::new("t/bare", vec![built.clone(); 2], ["a", "b"], 9, 0.9);
        let full_built = EnvSpec::new("t/full", vec![built; 2], ["a", "b"], 9, 0.9)
            .with_fixed_reward("r_fail")
            .with_params(vec![("n".into(), "2".into())])
            .with_global_state_dim(7);
        for (built, literal) in [(bare_built, bare), (full_built, full)] {
            assert_eq!(built, literal);
            let json = serde_json::to_string(&built).unwrap();
            assert_eq!(json, serde_json::to_string(&literal).unwrap());
            let back: EnvSpec = serde_json::from_str(&json).unwrap();
            assert_eq!(back, literal);
        }
    }

    /// A spec written before `global_state_dim` existed still loads (as `None`).
    #[test]
    fn spec_json_without_global_state_dim_loads() {
        let spec = EnvSpec::new("t/old", Vec::new(), ["a"], 3, 0.5);
        let mut v = serde_json::to_value(&spec).unwrap();
        v.as_object_mut().unwrap().remove("global_state_dim");
        let back: EnvSpec = serde_json::from_value(v).unwrap();
        assert_eq!(back, spec);
    }
}
