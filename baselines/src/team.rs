//! What every learner's per-team networks share: the `[o, id]` input layout ([`InputLayout`]),
//! the team's action space ([`ActionLayout`]) and the policy of one network per team
//! ([`Teams`]: the networks, each agent's team, the agent's network, the checks after loading).
//!
//! A learner's own network type (TD3's `TeamActor`, MADDPG's `UnitActor`, MAPPO's `PpoActor`,
//! QMIX's `TeamQ`) holds its [`Mlp`] and these layouts (flattened into its JSON, so the
//! checkpoint fields stay where they were: `obs_dim`, `id_dim`, `continuous`, `discrete`); its
//! policy holds a [`Teams`] of them.

use std::ops::{Deref, DerefMut};

use eftb_api::{ActionSpace, BoxSpace, DiscreteSpace};
use serde::{Deserialize, Serialize};

use crate::learner::{check_network, LearnerError};
use crate::nn::Mlp;

/// The input `[o, id]` of a team network: the observation, then (with parameter-sharing ids)
/// the one-hot agent id. Networks that read more (TD3's character) append it after.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputLayout {
    /// Observation values.
    pub obs_dim: usize,
    /// One-hot agent-id inputs (the number of agents, or 0; absent in checkpoints from before
    /// agent ids: 0).
    #[serde(default)]
    pub id_dim: usize,
}

impl InputLayout {
    /// Width of `[o, id]`.
    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.id_dim
    }

    /// Append `[o, id]` to `out` (the id only when the layout has id inputs). A critic that
    /// reads `[s, id]` passes the state as `obs`.
    pub fn input(&self, obs: &[f32], agent: usize, out: &mut Vec<f32>) {
        out.extend_from_slice(obs);
        push_id(agent, self.id_dim, out);
    }
}

/// Append the one-hot id of `agent` (`id_dim` values; nothing when `id_dim` is 0) to `out`.
pub fn push_id(agent: usize, id_dim: usize, out: &mut Vec<f32>) {
    if id_dim > 0 {
        let at = out.len();
        out.resize(at + id_dim, 0.0);
        eftb_api::one_hot(agent, id_dim, &mut out[at..]);
    }
}

/// A team's action space: a continuous box, a discrete range, or both.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionLayout {
    /// The continuous part's box (`None`: no continuous part).
    pub continuous: Option<BoxSpace>,
    /// The discrete part's values (`None`: no discrete part).
    pub discrete: Option<DiscreteSpace>,
}

impl ActionLayout {
    /// The layout of an agent's action space.
    pub fn of(space: &ActionSpace) -> Self {
        Self {
            continuous: space.continuous.clone(),
            discrete: space.discrete,
        }
    }

    /// Continuous dimensions (0 without a continuous part).
    pub fn cont_dim(&self) -> usize {
        self.continuous.as_ref().map_or(0, BoxSpace::dim)
    }

    /// Discrete choices (0 without a discrete part).
    pub fn n_choices(&self) -> usize {
        self.discrete.map_or(0, |d| d.n as usize)
    }

    /// The continuous action for normalised values `u` (`-1` the box's low edge, `+1` its high
    /// one; clamped onto the box). A dimension with an infinite bound passes `u` through.
    /// Empty without a continuous part.
    pub fn scale_continuous(&self, u: &[f32]) -> Vec<f32> {
        match &self.continuous {
            Some(b) => (0..b.dim())
                .map(|i| {
                    if b.low[i].is_finite() && b.high[i].is_finite() {
                        let c = u[i].clamp(-1.0, 1.0);
                        (b.low[i] + (c + 1.0) * 0.5 * (b.high[i] - b.low[i]))
                            .clamp(b.low[i], b.high[i])
                    } else {
                        u[i]
                    }
                })
                .collect(),
            None => Vec::new(),
        }
    }
}

/// A policy of one network per team: the networks and each agent's team. It derefs to the
/// networks (`teams[t]`, `teams.iter()`); in JSON it is the two fields `teams` and `team_of`,
/// flattened into the learner's policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Teams<A> {
    /// One network per team.
    pub teams: Vec<A>,
    /// Each agent's team (index into `teams`).
    pub team_of: Vec<usize>,
}

impl<A> Teams<A> {
    /// The networks `teams` for `n_agents` agents, team `t` for the agents of the `t`-th
    /// `members`.
    pub fn new<'a>(
        teams: Vec<A>,
        members: impl IntoIterator<Item = &'a Vec<usize>>,
        n_agents: usize,
    ) -> Self {
        let mut team_of = vec![0; n_agents];
        for (t, agents) in members.into_iter().enumerate() {
            for &i in agents {
                team_of[i] = t;
            }
        }
        Self { teams, team_of }
    }

    /// The network of agent `agent`'s team.
    pub fn actor_of(&self, agent: usize) -> &A {
        &self.teams[self.team_of[agent]]
    }

    /// The agents the policy acts for.
    pub fn n_agents(&self) -> usize {
        self.team_of.len()
    }

    /// The same networks for a society whose agent `i` plays the part of trained agent
    /// `trained_agent_of[i]` (so acts with that agent's team); `None` when a trained agent is
    /// out of range.
    pub fn for_society(&self, trained_agent_of: &[usize]) -> Option<Self>
    where
        A: Clone,
    {
        if trained_agent_of.iter().any(|&a| a >= self.team_of.len()) {
            return None;
        }
        Some(Self {
            teams: self.teams.clone(),
            team_of: trained_agent_of.iter().map(|&a| self.team_of[a]).collect(),
        })
    }
}

impl<A> Teams<A> {
    /// Check a loaded policy: each team's network (`shape` gives it with the input and output
    /// widths the policy needs; its weights and sizes are checked, named `{net} of {team} {t}`
    /// in the error) and then `each` of it, team by team, and then that every agent's team
    /// exists (else the error `{prefix}an agent's {team} is out of range`).
    pub fn check(
        &self,
        prefix: &str,
        net: &str,
        team: &str,
        shape: impl Fn(&A) -> (&Mlp, usize, usize),
        mut each: impl FnMut(usize, &A) -> Result<(), LearnerError>,
    ) -> Result<(), LearnerError> {
        for (t, a) in self.teams.iter().enumerate() {
            let (mlp, input, output) = shape(a);
            check_network(&format!("{net} of {team} {t}"), mlp, input, output)?;
            each(t, a)?;
        }
        if self.team_of.iter().any(|&t| t >= self.teams.len()) {
            return Err(LearnerError::Checkpoint(format!(
                "{prefix}an agent's {team} is out of range"
            )));
        }
        Ok(())
    }
}

impl<A> Deref for Teams<A> {
    type Target = [A];

    fn deref(&self) -> &[A] {
        &self.teams
    }
}

impl<A> DerefMut for Teams<A> {
    fn deref_mut(&mut self) -> &mut [A] {
        &mut self.teams
    }
}
