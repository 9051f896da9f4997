//! What a checkpoint records of the environment it was trained on ([`EnvFingerprint`]), and
//! the checks that refuse another one, naming the field, or map a larger society onto the
//! recorded agents.

use eftb_api::{ActionSpace, BoxSpace, EnvSpec};
use serde::{Deserialize, Serialize};

use super::CheckpointError;

/// Scenario parameters that may differ between training and use: episode lengths change
/// neither the observation nor the action.
pub const FREE_PARAMS: &[&str] = &["horizon", "max_steps"];

/// Scenario parameters that set how many agents share the world and nothing of any one agent's
/// spaces (the driving backend's vehicle counts). They may differ between training and use for
/// a policy that can act for any number of agents ([`eftb_baselines::Policy::for_society`]): a TD3 / EFT
/// policy trained with one learning vehicle drives each vehicle of the paper's 21-agent society.
pub const POPULATION_PARAMS: &[&str] = &["agents", "idm_humans", "lc_humans"];

/// One agent's shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentShape {
    /// As the environment spells it (`agent_0`, `veh_3`); empty in a checkpoint upgraded from version 1.
    pub name: String,
    /// Team or kind (`agent`, `adversary`, ...); empty in a checkpoint upgraded from version 1.
    pub team: String,
    /// Its observation box (dimension and bounds).
    pub observation: BoxSpace,
    /// Its action space (continuous box or discrete choices).
    pub action: ActionSpace,
}

/// What a policy was trained on: enough to refuse a mismatched environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvFingerprint {
    /// `backend/scenario`.
    pub id: String,
    /// The part of `id` before the `/` (`mpe`, `driving`, ...).
    pub backend: String,
    /// The environment's resolved parameters (`name`, `value`); [`EnvFingerprint::check`] lets the free ones differ.
    pub params: Vec<(String, String)>,
    /// Number of agents; equals `agents.len()` in a valid checkpoint.
    pub n_agents: usize,
    /// Every agent's shapes, in agent order.
    pub agents: Vec<AgentShape>,
    /// Names of the K reward components, in order (K is the character's length).
    pub reward_components: Vec<String>,
    /// The fixed reward term's name (e.g. `r_fail`), `None` when it is always zero.
    pub fixed_reward: Option<String>,
}

impl EnvFingerprint {
    /// Record `spec` as it is now.
    pub fn of(spec: &EnvSpec) -> Self {
        Self {
            id: spec.id.clone(),
            backend: spec.id.split('/').next().unwrap_or("").to_string(),
            params: spec.params.clone(),
            n_agents: spec.n_agents(),
            agents: spec
                .agents
                .iter()
                .map(|a| AgentShape {
                    name: a.name.clone(),
                    team: a.team.clone(),
                    observation: a.observation.clone(),
                    action: a.action.clone(),
                })
                .collect(),
            reward_components: spec.reward_components.clone(),
            fixed_reward: spec.fixed_reward.clone(),
        }
    }
}

impl EnvFingerprint {
    /// Refuse an environment other than the one recorded here. Parameters named in
    /// `free_params` (e.g. a horizon) may differ.
    pub fn check(&self, spec: &EnvSpec, free_params: &[&str]) -> Result<(), CheckpointError> {
        let now = EnvFingerprint::of(spec);
        let ck = self;
        if ck.id != now.id {
            return Err(mismatch(spec, "scenario id", &ck.id, &now.id));
        }
        if ck.n_agents != now.n_agents {
            return Err(mismatch(
                spec,
                "number of agents",
                ck.n_agents,
                now.n_agents,
            ));
        }
        for (i, (a, b)) in ck.agents.iter().zip(&now.agents).enumerate() {
            same_agent(spec, i, a, b)?;
        }
        same_rest(spec, ck, &now, free_params)
    }

    /// For an environment with another number of agents than recorded: which recorded agent
    /// each of its agents acts as (the first of the same team with the same spaces), refusing
    /// what [`EnvFingerprint::check`] refuses except the agent count and the
    /// [`POPULATION_PARAMS`]. `None` when the numbers match and [`EnvFingerprint::check`]
    /// passes.
    pub fn society_map(
        &self,
        spec: &EnvSpec,
        free_params: &[&str],
    ) -> Result<Option<Vec<usize>>, CheckpointError> {
        if self.n_agents == spec.n_agents() {
            return self.check(spec, free_params).map(|()| None);
        }
        let now = EnvFingerprint::of(spec);
        if self.id != now.id {
            return Err(mismatch(spec, "scenario id", &self.id, &now.id));
        }
        let mut map = Vec::with_capacity(now.agents.len());
        for (j, b) in now.agents.iter().enumerate() {
            let team: Vec<(usize, &AgentShape)> = self
                .agents
                .iter()
                .enumerate()
                .filter(|(_, a)| a.team.is_empty() || a.team == b.team)
                .collect();
            let Some(&(i0, a0)) = team.first() else {
                return Err(mismatch(
                    spec,
                    &format!("{} team", who(j, b)),
                    self.agents
                        .iter()
                        .map(|a| a.team.as_str())
                        .collect::<Vec<_>>()
                        .join(","),
                    &b.team,
                ));
            };
            match team
                .iter()
                .find(|(i, a)| same_agent(spec, *i, a, b).is_ok())
            {
                Some(&(i, _)) => map.push(i),
                // Name what differs from the team's first recorded agent, and that the agent
                // count is why its shape was compared.
                None => {
                    same_agent(spec, j, a0, b).map_err(|e| {
                        mismatch(
                            spec,
                            "number of agents",
                            self.n_agents,
                            format!(
                                "{} (no recorded agent has the shape of this one: {e})",
                                now.n_agents
                            ),
                        )
                    })?;
                    map.push(i0);
                }
            }
        }
        let mut free: Vec<&str> = free_params.to_vec();
        free.extend_from_slice(POPULATION_PARAMS);
        same_rest(spec, self, &now, &free)?;
        Ok(Some(map))
    }
}

fn mismatch(
    spec: &EnvSpec,
    field: &str,
    checkpoint: impl ToString,
    actual: impl ToString,
) -> CheckpointError {
    CheckpointError::Mismatch {
        env: spec.id.clone(),
        field: field.into(),
        checkpoint: checkpoint.to_string(),
        actual: actual.to_string(),
    }
}

fn who(i: usize, b: &AgentShape) -> String {
    if b.name.is_empty() {
        format!("agent {i}")
    } else {
        format!("agent {i} ({})", b.name)
    }
}

/// Refuse agent `b` of `spec` acting as the recorded agent `a` when their spaces or teams
/// differ.
fn same_agent(
    spec: &EnvSpec,
    i: usize,
    a: &AgentShape,
    b: &AgentShape,
) -> Result<(), CheckpointError> {
    let who = who(i, b);
    if a.observation.dim() != b.observation.dim() {
        return Err(mismatch(
            spec,
            &format!("{who} observation size"),
            a.observation.dim(),
            b.observation.dim(),
        ));
    }
    if a.observation != b.observation {
        return Err(mismatch(
            spec,
            &format!("{who} observation bounds"),
            eftb_api::describe_box(&a.observation),
            eftb_api::describe_box(&b.observation),
        ));
    }
    if a.action != b.action {
        return Err(mismatch(
            spec,
            &format!("{who} action space"),
            a.action.describe(),
            b.action.describe(),
        ));
    }
    if !a.team.is_empty() && a.team != b.team {
        return Err(mismatch(spec, &format!("{who} team"), &a.team, &b.team));
    }
    Ok(())
}

/// Refuse other reward components, or scenario parameters other than `free_params` that differ.
fn same_rest(
    spec: &EnvSpec,
    ck: &EnvFingerprint,
    now: &EnvFingerprint,
    free_params: &[&str],
) -> Result<(), CheckpointError> {
    if ck.reward_components != now.reward_components {
        return Err(mismatch(
            spec,
            "reward components",
            ck.reward_components.join(","),
            now.reward_components.join(","),
        ));
    }
    let keep = |ps: &[(String, String)]| -> Vec<(String, String)> {
        ps.iter()
            .filter(|(k, _)| !free_params.contains(&k.as_str()))
            .cloned()
            .collect()
    };
    let (a, b) = (keep(&ck.params), keep(&now.params));
    if a != b {
        // Name the parameters that differ, with both values.
        let get = |v: &[(String, String)], k: &str| {
            v.iter()
                .find(|(x, _)| x == k)
                .map_or("(unset)".to_string(), |(_, x)| x.clone())
        };
        let mut keys: Vec<&str> = a.iter().chain(&b).map(|(k, _)| k.as_str()).collect();
        keys.sort();
        keys.dedup();
        let diff: Vec<&str> = keys
            .into_iter()
            .filter(|k| get(&a, k) != get(&b, k))
            .collect();
        let show = |v: &[(String, String)]| {
            diff.iter()
                .map(|k| format!("{k}={}", get(v, k)))
                .collect::<Vec<_>>()
                .join(" ")
        };
        return Err(mismatch(
            spec,
            &format!("scenario parameter(s) {}", diff.join(", ")),
            show(&a),
            show(&b),
        ));
    }
    Ok(())
}
