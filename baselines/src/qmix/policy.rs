//! The greedy policy of QMIX / VDN / IQL: one per-agent Q network per team over a finite set
//! of joint actions ([`ActionGrid`]: the discrete choices times a quantisation grid on the
//! continuous part), epsilon-greedy when exploring.

use eftb_api::Action;
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

use crate::learner::LearnerError;
use crate::nn::Mlp;
use crate::policy::{Policy, Scratch};
use crate::team::{ActionLayout, InputLayout, Teams};

use crate::rnn::RnnEncoder;

/// The finite action set of one agent: `levels` evenly spaced values per continuous dimension
/// (both bounds included; one level is the box's centre) times the discrete choices. Action
/// index `a = g * n_disc + k`: grid point `g` (dimension 0 the fastest digit), discrete value
/// `start + k`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionGrid {
    /// The agent's action space.
    #[serde(flatten)]
    pub action: ActionLayout,
    /// Levels per continuous dimension (0 when there is no continuous part).
    pub levels: usize,
}

impl ActionGrid {
    /// Discrete choices (1 without a discrete part: the one "no choice").
    pub fn n_disc(&self) -> usize {
        self.action.discrete.map_or(1, |d| d.n as usize)
    }

    /// Grid points of the continuous part (1 without one).
    pub fn n_grid(&self) -> usize {
        match &self.action.continuous {
            Some(b) => self.levels.saturating_pow(b.dim() as u32),
            None => 1,
        }
    }

    /// Number of joint actions.
    pub fn n_actions(&self) -> usize {
        self.n_grid().saturating_mul(self.n_disc())
    }

    /// The discrete part's index `k` of action `a`.
    pub fn disc_index(&self, a: usize) -> usize {
        a % self.n_disc()
    }

    /// The environment's action of index `a`.
    pub fn action(&self, a: usize) -> Action {
        let nd = self.n_disc();
        let (mut g, k) = (a / nd, a % nd);
        let cont = match &self.action.continuous {
            Some(b) => (0..b.dim())
                .map(|j| {
                    let l = g % self.levels;
                    g /= self.levels;
                    if self.levels == 1 {
                        0.5 * (b.low[j] + b.high[j])
                    } else {
                        b.low[j] + (b.high[j] - b.low[j]) * l as f32 / (self.levels - 1) as f32
                    }
                })
                .collect(),
            None => Vec::new(),
        };
        Action::new(cont, self.action.discrete.map(|d| d.start + k as i32))
    }
}

/// Greedy (arg-max) action over `q`, among the allowed ones (`mask[k]` for the discrete part
/// `k` of each action; empty mask: all allowed). Ties go to the lowest index.
pub fn greedy(q: &[f32], grid: &ActionGrid, mask: &[bool]) -> usize {
    let mut best = usize::MAX;
    let mut bv = f32::NEG_INFINITY;
    for (a, &v) in q.iter().enumerate() {
        if !mask.is_empty() && !mask[grid.disc_index(a)] {
            continue;
        }
        if best == usize::MAX || v > bv {
            best = a;
            bv = v;
        }
    }
    best.min(q.len().saturating_sub(1))
}

/// A uniformly random allowed action.
pub fn random_action(grid: &ActionGrid, mask: &[bool], rng: &mut dyn RngCore) -> usize {
    let n = grid.n_actions();
    if mask.is_empty() || mask.iter().all(|&m| m) {
        return rng.gen_range(0..n);
    }
    let allowed = (0..n).filter(|&a| mask[grid.disc_index(a)]).count();
    if allowed == 0 {
        return rng.gen_range(0..n);
    }
    let pick = rng.gen_range(0..allowed);
    (0..n)
        .filter(|&a| mask[grid.disc_index(a)])
        .nth(pick)
        .unwrap_or(0)
}

/// One team's Q network `Q(o, id) -> R^{n_actions}` and its action grid.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeamQ {
    /// The Q network, `[o, id] ->` one value per action of the grid; with [`TeamQ::rnn`], the
    /// last layer, from the GRU's output.
    pub net: Mlp,
    /// The recurrent agent's fc and GRU (`agent = "rnn"`); absent for an MLP agent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rnn: Option<RnnEncoder>,
    /// The `[o, id]` input.
    #[serde(flatten)]
    pub input: InputLayout,
    /// The finite action set the network scores.
    pub grid: ActionGrid,
}

impl TeamQ {
    /// Width of `[o, id]`.
    pub fn input_dim(&self) -> usize {
        self.input.input_dim()
    }

    /// Append the network input `[o, one_hot(agent)]` to `out`.
    pub fn input(&self, obs: &[f32], agent: usize, out: &mut Vec<f32>) {
        self.input.input(obs, agent, out);
    }

    /// Width of [`TeamQ::net`]'s input: `[o, id]`, or the GRU's output.
    pub fn net_input_dim(&self) -> usize {
        self.rnn
            .as_ref()
            .map_or(self.input_dim(), RnnEncoder::hidden)
    }

    /// Length of an agent's hidden state (0 for an MLP agent).
    pub fn hidden_dim(&self) -> usize {
        self.rnn.as_ref().map_or(0, |r| r.gru.state_dim())
    }

    /// The Q values of `agent` on `obs` (kept in `scratch.cache`): the MLP's, or the recurrent
    /// agent's after advancing `hidden` (from a zero state, discarded, when `hidden` is empty).
    fn q_values<'s>(
        &self,
        agent: usize,
        obs: &[f32],
        hidden: &mut [f32],
        scratch: &'s mut Scratch,
    ) -> &'s [f32] {
        scratch.input.clear();
        self.input(obs, agent, &mut scratch.input);
        let Some(rnn) = &self.rnn else {
            return self.net.forward(&scratch.input, 1, &mut scratch.cache);
        };
        scratch.encoder_step(rnn, hidden);
        self.net.forward(&scratch.output, 1, &mut scratch.cache)
    }
}

/// The QMIX / VDN / IQL policy for every agent: one [`TeamQ`] per team.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QmixPolicy {
    /// `qmix`, `vdn` or `iql`.
    pub algo: String,
    /// The Q networks and each agent's team.
    #[serde(flatten)]
    pub teams: Teams<TeamQ>,
    /// Epsilon of [`Policy::act`] with exploration.
    pub epsilon: f32,
}

impl QmixPolicy {
    /// The Q network of agent `agent`'s team.
    pub fn team_q(&self, agent: usize) -> &TeamQ {
        self.teams.actor_of(agent)
    }

    /// Check shapes after loading.
    pub fn validate(&self) -> Result<(), String> {
        self.teams
            .check(
                "",
                "Q network",
                "team",
                |q| (&q.net, q.net_input_dim(), q.grid.n_actions()),
                |t, q| {
                    if let Some(r) = &q.rnn {
                        r.validate(q.input_dim())
                            .map_err(|e| LearnerError::Checkpoint(format!("team {t}: {e}")))?;
                    }
                    if q.grid.action.continuous.is_some() && q.grid.levels == 0 {
                        return Err(LearnerError::Checkpoint(format!(
                            "team {t}: a grid with zero levels"
                        )));
                    }
                    Ok(())
                },
            )
            .map_err(|e| e.to_string())?;
        if !(0.0..=1.0).contains(&self.epsilon) {
            return Err(format!("epsilon {} outside [0, 1]", self.epsilon));
        }
        Ok(())
    }
}

impl Policy for QmixPolicy {
    fn algo(&self) -> &str {
        &self.algo
    }

    fn n_agents(&self) -> usize {
        self.teams.n_agents()
    }

    fn obs_dim(&self, agent: usize) -> usize {
        self.team_q(agent).input.obs_dim
    }

    fn hidden_dim(&self, agent: usize) -> usize {
        self.team_q(agent).hidden_dim()
    }

    /// The arg-max action over all actions (see [`Policy::act_masked`] for masked choices), or
    /// with `explore` epsilon-greedy.
    fn act(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        explore: Option<&mut dyn RngCore>,
        scratch: &mut Scratch,
    ) -> Action {
        self.act_with_hidden(agent, obs, _character, &mut [], explore, scratch)
    }

    /// [`Policy::act`] from the hidden state `hidden`, which a recurrent agent advances first
    /// (every step, exploring or not).
    fn act_with_hidden(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        hidden: &mut [f32],
        explore: Option<&mut dyn RngCore>,
        scratch: &mut Scratch,
    ) -> Action {
        let t = self.team_q(agent);
        if t.rnn.is_some() && !hidden.is_empty() {
            t.q_values(agent, obs, hidden, scratch);
        }
        if let Some(rng) = explore {
            if rng.gen::<f32>() < self.epsilon {
                return t.grid.action(random_action(&t.grid, &[], rng));
            }
        }
        let q = if t.rnn.is_some() && !hidden.is_empty() {
            scratch.cache.output()
        } else {
            t.q_values(agent, obs, hidden, scratch)
        };
        t.grid.action(greedy(q, &t.grid, &[]))
    }

    /// The arg-max over the actions whose discrete part `mask` allows.
    fn act_masked(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        mask: &[bool],
        scratch: &mut Scratch,
    ) -> Action {
        self.act_masked_with_hidden(agent, obs, _character, mask, &mut [], scratch)
    }

    /// [`Policy::act_masked`] from the hidden state `hidden`, which a recurrent agent advances.
    fn act_masked_with_hidden(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        mask: &[bool],
        hidden: &mut [f32],
        scratch: &mut Scratch,
    ) -> Action {
        let t = self.team_q(agent);
        let q = t.q_values(agent, obs, hidden, scratch);
        let mask = if mask.len() == t.grid.n_disc() {
            mask
        } else {
            &[]
        };
        t.grid.action(greedy(q, &t.grid, mask))
    }

    fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("policy serialises")
    }
}
