//! Building the learner: refusing the action spaces it cannot handle, grouping the agents into
//! units, the joint-row `Layout`, and each unit's actor, critic, targets and optimisers.

use eftb_api::EnvSpec;

use super::{Layout, MaddpgConfig, Unit, UnitActor};
use crate::adam::Adam;
use crate::learner::{team_layout, LearnerError};
use crate::nn::{Activation, Mlp, MlpCache};
use crate::team::{ActionLayout, InputLayout};

/// The refusal of `spec` by `algo` for `reason`.
pub(super) fn unsupported(algo: &str, spec: &EnvSpec, reason: String) -> LearnerError {
    LearnerError::Unsupported {
        algo: algo.into(),
        env: spec.id.clone(),
        reason,
    }
}

/// Refuse an agent whose continuous action box is unbounded (`tanh` is scaled onto it) or whose
/// action space is empty, in agent order.
pub(crate) fn check_actions(spec: &EnvSpec, algo: &str) -> Result<(), LearnerError> {
    for a in &spec.agents {
        if let Some(b) = &a.action.continuous {
            if !b.is_bounded() {
                return Err(unsupported(
                    algo,
                    spec,
                    format!(
                        "agent `{}`: continuous action box is unbounded ({algo} scales tanh onto it)",
                        a.name
                    ),
                ));
            }
        }
        if a.action.continuous_dim() == 0 && a.action.discrete.is_none() {
            return Err(unsupported(
                algo,
                spec,
                format!(
                    "agent `{}` has no continuous and no discrete action part",
                    a.name
                ),
            ));
        }
    }
    Ok(())
}

/// The agents of each unit: the teams under `share_params`, else one unit per agent.
pub(super) fn unit_groups(
    spec: &EnvSpec,
    config: &MaddpgConfig,
    algo: &str,
) -> Result<Vec<Vec<usize>>, LearnerError> {
    Ok(if config.share_params {
        team_layout(spec, algo)?
            .into_iter()
            .map(|(_, m)| m)
            .collect()
    } else if spec.agents.is_empty() {
        return Err(unsupported(algo, spec, "no agents".into()));
    } else {
        (0..spec.n_agents()).map(|i| vec![i]).collect()
    })
}

impl Layout {
    /// The joint-row layout of `spec`'s agents, in agent order.
    pub(crate) fn of(spec: &EnvSpec) -> Self {
        let mut lay = Layout {
            obs_off: Vec::new(),
            obs_dim: Vec::new(),
            act_off: Vec::new(),
            act_dim: Vec::new(),
            mask_off: Vec::new(),
            n_choices: Vec::new(),
            total_obs: 0,
            total_act: 0,
            total_mask: 0,
            state_dim: spec.state_dim(),
            own_state: spec.global_state_dim.is_some(),
        };
        for a in &spec.agents {
            let (od, cd) = (a.observation.dim(), a.action.continuous_dim());
            let nc = a.action.discrete.map_or(0, |d| d.n as usize);
            lay.obs_off.push(lay.total_obs);
            lay.obs_dim.push(od);
            lay.act_off.push(lay.total_act);
            lay.act_dim.push(cd + nc);
            lay.mask_off.push(lay.total_mask);
            lay.n_choices.push(nc);
            lay.total_obs += od;
            lay.total_act += cd + nc;
            lay.total_mask += nc;
        }
        lay
    }
}

/// Each unit's actor (for the policy) and its critic, targets and optimisers: unit 0 seeded
/// with `seed`, later units with their own streams; the critic reads `[s, a_1..a_N, id]`
/// (`centralised`) or `[o, id, a]`.
pub(super) fn build_units(
    spec: &EnvSpec,
    config: &MaddpgConfig,
    lay: &Layout,
    groups: &[Vec<usize>],
    id_dim: usize,
    seed: u64,
    centralised: bool,
) -> (Vec<UnitActor>, Vec<Unit>) {
    let mut actors = Vec::new();
    let mut units = Vec::new();
    for (u, members) in groups.iter().enumerate() {
        let a = &spec.agents[members[0]];
        let (od, ad) = (a.observation.dim(), lay.act_dim[members[0]]);
        // Unit 0 keeps the run's seed; later units get their own streams.
        let us = if u == 0 {
            seed
        } else {
            crate::seed_for(seed, u)
        };
        let mut sizes = vec![od + id_dim];
        sizes.extend_from_slice(&config.hidden);
        sizes.push(ad);
        let actor = Mlp::new(&sizes, Activation::Relu, Activation::Identity, us ^ 0xA11CE);
        let q_in = if centralised {
            lay.state_dim + lay.total_act + id_dim
        } else {
            od + id_dim + ad
        };
        let mut qsizes = vec![q_in];
        qsizes.extend_from_slice(&config.hidden);
        qsizes.push(1);
        let critic = Mlp::new(&qsizes, Activation::Relu, Activation::Identity, us ^ 0xC1);
        let (na, nq) = (actor.n_params(), critic.n_params());
        units.push(Unit {
            agents: members.clone(),
            actor_target: actor.clone(),
            critic_target: critic.clone(),
            critic,
            actor_opt: Adam::new(na, config.actor_lr),
            critic_opt: Adam::new(nq, config.critic_lr),
            cache_a: MlpCache::default(),
            cache_q: MlpCache::default(),
            cache_t: MlpCache::default(),
            grad_a: vec![0.0; na],
            grad_q: vec![0.0; nq],
        });
        actors.push(UnitActor {
            actor,
            input: InputLayout {
                obs_dim: od,
                id_dim,
            },
            action: ActionLayout::of(&a.action),
        });
    }
    (actors, units)
}
