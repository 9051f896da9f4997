//! Building the learner: the check of `levels`, each team's action grid, and a team's learning
//! state (target network, mixers, optimisers, empty replay).

use eftb_api::{AgentSpec, EnvSpec};

use super::{
    ActionGrid, Episode, EpisodeBuffer, Mixer, QmixConfig, RunningMeanStd, Team, UpdateScratch,
    DEFAULT_LEVELS,
};
use crate::adam::Adam;
use crate::learner::LearnerError;
use crate::nn::{Mlp, MlpCache};
use crate::per::ReplayKind;
use crate::rnn::RnnEncoder;
use crate::team::ActionLayout;

/// Refuse `levels` where no agent has a continuous action part to quantise.
pub(super) fn check_levels(
    spec: &EnvSpec,
    config: &QmixConfig,
    algo: &str,
) -> Result<(), LearnerError> {
    let any_continuous = spec.agents.iter().any(|a| a.action.continuous.is_some());
    if let (Some(l), false) = (config.levels, any_continuous) {
        return Err(LearnerError::Config {
            algo: algo.into(),
            field: "levels".into(),
            allowed: format!(
                "none: `{}` has no continuous action part to quantise",
                spec.id
            ),
            value: l.to_string(),
        });
    }
    Ok(())
}

/// The action grid of a team whose first member is `a`: refused when its continuous box is
/// unbounded, when the grid has more than `max_actions` actions, or when it is empty.
pub(super) fn team_grid(
    spec: &EnvSpec,
    a: &AgentSpec,
    config: &QmixConfig,
    algo: &str,
) -> Result<ActionGrid, LearnerError> {
    let continuous = a.action.continuous.clone();
    if let Some(b) = &continuous {
        if !b.is_bounded() {
            return Err(LearnerError::Unsupported {
                algo: algo.into(),
                env: spec.id.clone(),
                reason: format!(
                    "agent `{}`: an unbounded continuous action box cannot be quantised",
                    a.name
                ),
            });
        }
    }
    let levels = if continuous.is_some() {
        config.levels.unwrap_or(DEFAULT_LEVELS)
    } else {
        0
    };
    let grid = ActionGrid {
        action: ActionLayout {
            continuous,
            discrete: a.action.discrete,
        },
        levels,
    };
    let n_actions = grid.n_actions();
    if n_actions > config.max_actions {
        return Err(LearnerError::Config {
            algo: algo.into(),
            field: "levels".into(),
            allowed: format!(
                "a grid of at most max_actions = {} joint actions (agent `{}`: {} levels ^ {} dims x {} choices)",
                config.max_actions,
                a.name,
                levels,
                grid.action.cont_dim(),
                grid.n_disc()
            ),
            value: levels.to_string(),
        });
    }
    if n_actions == 0 || (grid.action.continuous.is_none() && grid.action.discrete.is_none()) {
        return Err(LearnerError::Unsupported {
            algo: algo.into(),
            env: spec.id.clone(),
            reason: format!("agent `{}` has an empty action space", a.name),
        });
    }
    Ok(grid)
}

/// A team's learning state (target network, mixers, optimisers, empty replay) beside its
/// agent network `net`.
pub(super) fn new_team(
    members: &[usize],
    net: &Mlp,
    rnn: Option<&RnnEncoder>,
    mixer: Mixer,
    config: &QmixConfig,
) -> Team {
    Team {
        target_rnn: rnn.cloned(),
        opt_rnn: rnn.map_or_else(Vec::new, |r| {
            vec![
                Adam::new(r.fc.n_params(), config.lr),
                Adam::new(r.gru.n_params(), config.lr),
            ]
        }),
        hidden: Vec::new(),
        act_rnn: Default::default(),
        agents: members.to_vec(),
        target_net: net.clone(),
        target_mixer: mixer.clone(),
        opt_q: Adam::new(net.n_params(), config.lr),
        opt_mix: mixer
            .mlps()
            .iter()
            .map(|m| Adam::new(m.n_params(), config.lr))
            .collect(),
        mixer,
        buffer: match config.replay {
            ReplayKind::Uniform => {
                EpisodeBuffer::new(config.buffer_episodes, config.buffer_transitions)
            }
            ReplayKind::Prioritized => EpisodeBuffer::prioritized(
                config.buffer_episodes,
                config.buffer_transitions,
                config.batch_unit,
                config.per(),
            ),
        },
        current: Episode::default(),
        rms: RunningMeanStd::default(),
        scratch: UpdateScratch::default(),
        act_cache: MlpCache::default(),
    }
}
