//! Building the learner: the check of the character spaces, and each team's actor, twin
//! critics, targets, optimisers and replay buffer.

use eftb_api::{BoxSpace, EnvSpec};

use super::{update, Td3Config, Team, TeamActor};
use crate::adam::Adam;
use crate::character::CharacterSpace;
use crate::learner::LearnerError;
use crate::nn::{Activation, Mlp, MlpCache};
use crate::per::{Prioritized, ReplayKind};
use crate::replay::{Batch, ReplayBuffer};
use crate::runner::Characters;
use crate::team::{ActionLayout, InputLayout};

/// Check the character spaces against the `k` reward components and refuse relabelling where
/// it cannot happen (no character input or no space to draw from).
pub(super) fn check_characters(
    config: &Td3Config,
    space: Option<&CharacterSpace>,
    characters: &Characters,
    k: usize,
    algo: &str,
) -> Result<(), LearnerError> {
    if let Some(s) = space {
        s.validate(Some(k))?;
    }
    if let Characters::Space { space } = characters {
        space.validate(Some(k))?;
    }
    if config.relabel > 0.0 && (space.is_none() || !config.character_input) {
        return Err(LearnerError::Config {
            algo: algo.into(),
            field: "relabel".into(),
            allowed: "0 unless the policy takes a character and a character space is given".into(),
            value: config.relabel.to_string(),
        });
    }
    Ok(())
}

/// One team's actor (for the policy) and its critics, targets, optimisers and replay buffer,
/// seeded `ts`; refused when its first member's action box is unbounded or its action space
/// empty.
#[allow(clippy::too_many_arguments)]
pub(super) fn build_team(
    spec: &EnvSpec,
    members: &[usize],
    ts: u64,
    config: &Td3Config,
    id_dim: usize,
    char_dim: usize,
    k: usize,
    algo: &str,
) -> Result<(Team, TeamActor), LearnerError> {
    let a = &spec.agents[members[0]];
    let continuous = a.action.continuous.clone();
    if let Some(b) = &continuous {
        if !b.is_bounded() {
            return Err(LearnerError::Unsupported {
                algo: algo.into(),
                env: spec.id.clone(),
                reason: format!("agent `{}`: continuous action box is unbounded", a.name),
            });
        }
    }
    let discrete = a.action.discrete;
    let obs_dim = a.observation.dim();
    let act_dim = continuous.as_ref().map_or(0, BoxSpace::dim) + usize::from(discrete.is_some());
    if act_dim == 0 {
        return Err(LearnerError::Unsupported {
            algo: algo.into(),
            env: spec.id.clone(),
            reason: format!("agent `{}` has an empty action space", a.name),
        });
    }
    let in_dim = obs_dim + id_dim + char_dim;
    let mut sizes = vec![in_dim];
    sizes.extend_from_slice(&config.hidden);
    sizes.push(act_dim);
    let actor = Mlp::new(&sizes, Activation::Relu, Activation::Tanh, ts ^ 0xA11CE);
    let mut qsizes = vec![in_dim + act_dim];
    qsizes.extend_from_slice(&config.hidden);
    qsizes.push(1);
    let q1 = Mlp::new(&qsizes, Activation::Relu, Activation::Identity, ts ^ 0xC1);
    let q2 = Mlp::new(&qsizes, Activation::Relu, Activation::Identity, ts ^ 0xC2);
    let (na, nq) = (actor.n_params(), q1.n_params());
    let team = Team {
        agents: members.to_vec(),
        actor_target: actor.clone(),
        critic_targets: [q1.clone(), q2.clone()],
        critics: [q1, q2],
        actor_opt: Adam::new(na, config.actor_lr),
        critic_opts: [
            Adam::new(nq, config.critic_lr),
            Adam::new(nq, config.critic_lr),
        ],
        buffer: ReplayBuffer::new(config.buffer_size, obs_dim + id_dim, act_dim, k),
        per: (config.replay == ReplayKind::Prioritized)
            .then(|| Prioritized::new(config.buffer_size, config.per())),
        batch: Batch::default(),
        cache_a: MlpCache::default(),
        cache_act: MlpCache::default(),
        cache_q: [MlpCache::default(), MlpCache::default()],
        grad_a: vec![0.0; na],
        grad_q: [vec![0.0; nq], vec![0.0; nq]],
        xbuf: Vec::new(),
        dbuf: [Vec::new(), Vec::new()],
        work: update::Work::default(),
    };
    let actor = TeamActor {
        actor,
        input: InputLayout { obs_dim, id_dim },
        char_dim,
        action: ActionLayout {
            continuous,
            discrete,
        },
    };
    Ok((team, actor))
}
