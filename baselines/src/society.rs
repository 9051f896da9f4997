//! Where agents' characters come from ([`Characters`]: each agent's default, a draw per agent
//! and episode from a character space, or fixed ones) and the n-group society of the paper's
//! diversity study ([`Society`], [`group_characters`]). Re-exported by [`crate::runner`], whose
//! episode loop draws them.

use eftb_api::EnvSpec;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::character::CharacterSpace;

/// Where each agent's character comes from, per episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Characters {
    /// Each agent's default character (the original environment's reward).
    Default,
    /// Every agent draws its own character from the space at the start of each episode.
    Space {
        /// The space every agent draws from.
        space: CharacterSpace,
    },
    /// Fixed characters, one per agent (a society).
    Fixed {
        /// One character per agent, in agent order, each `K` values.
        characters: Vec<Vec<f32>>,
    },
}

impl Characters {
    /// The characters of one episode. Only [`Characters::Space`] draws from `rng` (one draw per
    /// agent, in agent order).
    pub fn draw(&self, spec: &EnvSpec, rng: &mut impl Rng) -> Vec<Vec<f32>> {
        match self {
            Characters::Default => spec
                .agents
                .iter()
                .map(|a| a.default_character.clone())
                .collect(),
            Characters::Space { space } => (0..spec.n_agents())
                .map(|_| space.sample_vec(rng))
                .collect(),
            Characters::Fixed { characters } => characters.clone(),
        }
    }
}

/// An n-group society (the paper's diversity study; `../shared/BASELINES.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Society {
    /// Number of groups `n`.
    pub groups: usize,
    /// Each group's character.
    pub group_characters: Vec<Vec<f32>>,
    /// Each agent's group.
    pub group_of: Vec<usize>,
}

impl Society {
    /// Draw `groups` group characters from `space` and split `n_agents` agents into groups of
    /// (nearly) equal size: agent `i` is in group `i * groups / n_agents`.
    pub fn draw(
        n_agents: usize,
        groups: usize,
        space: &CharacterSpace,
        rng: &mut impl Rng,
    ) -> Self {
        let groups = groups.max(1);
        let group_characters: Vec<Vec<f32>> = (0..groups).map(|_| space.sample_vec(rng)).collect();
        let group_of = (0..n_agents).map(|i| i * groups / n_agents).collect();
        Self {
            groups,
            group_characters,
            group_of,
        }
    }

    /// Each agent's character.
    pub fn characters(&self) -> Vec<Vec<f32>> {
        self.group_of
            .iter()
            .map(|&g| self.group_characters[g].clone())
            .collect()
    }
}

/// Characters for `n_agents` agents in `groups` groups (see [`Society::draw`]); returns the
/// characters and each agent's group.
pub fn group_characters(
    n_agents: usize,
    groups: usize,
    space: &CharacterSpace,
    rng: &mut impl Rng,
) -> (Vec<Vec<f32>>, Vec<usize>) {
    let s = Society::draw(n_agents, groups, space, rng);
    (s.characters(), s.group_of)
}
