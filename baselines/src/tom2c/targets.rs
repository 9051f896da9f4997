//! How ToM2C's target-oriented task maps onto an environment: which observation entries are
//! the targets, the other agents and the agent itself, which target an agent "covers", and
//! the scripted low-level executor that moves an agent toward the target it chose.
//!
//! ToM2C is defined for target-oriented tasks (its cooperative navigation, `CN.py`, and
//! multi-sensor multi-target coverage). The mapped environment is simple_spread, whose
//! landmarks are CN's targets and whose observation is CN's (`[vel, pos, landmarks - pos,
//! others - pos, comm]`, mpe2's `simple_spread_v3`; CN's has the others first, `CN.py:114-135`,
//! the same entries): `mpe/simple_spread` (this harness's port) and `pz/mpe2.simple_spread_v3`
//! (mpe2 itself through the Python bridge), with discrete actions.

use eftb_api::EnvSpec;

use crate::learner::LearnerError;

/// The ids of the environments with a target mapping.
pub const MAPPED: [&str; 2] = ["mpe/simple_spread", "pz/mpe2.simple_spread_v3"];

/// Where the target-oriented entries lie in every agent's observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TargetLayout {
    /// Agents (`n`).
    pub agents: usize,
    /// Targets (`m`, the landmarks).
    pub targets: usize,
    /// Observation length.
    pub obs_dim: usize,
}

/// The distance under which the executor stands still (`environment.py:38-78`: `max(|dx|,
/// |dy|) < 0.05` is the no-op).
pub const ARRIVED: f32 = 0.05;

impl TargetLayout {
    /// The layout of `spec`, or why it has none.
    pub fn of(spec: &EnvSpec) -> Result<Self, LearnerError> {
        let refuse = |reason: String| LearnerError::Unsupported {
            algo: "tom2c".into(),
            env: spec.id.clone(),
            reason,
        };
        if !MAPPED.contains(&spec.id.as_str()) {
            return Err(refuse(format!(
                "ToM2C chooses targets and needs a target-oriented task; the environments with \
                 a target mapping are {} (landmarks as targets, as the authors' cooperative \
                 navigation)",
                MAPPED.join(", ")
            )));
        }
        let n = spec.n_agents();
        let obs_dim = spec.agents[0].observation.dim();
        // simple_spread: 4 + 2N (landmarks) + 2(N-1) (others) + 2(N-1) (comm) = 6N.
        if n == 0 || obs_dim != 6 * n || spec.agents.iter().any(|a| a.observation.dim() != obs_dim)
        {
            return Err(refuse(format!(
                "expected simple_spread's observation of 6 x {n} values per agent, got {obs_dim}"
            )));
        }
        for a in &spec.agents {
            match (&a.action.continuous, a.action.discrete) {
                (None, Some(d)) if d.n == 5 => {}
                _ => {
                    return Err(refuse(
                        "the scripted executor emits simple_spread's five discrete moves; \
                         `continuous_actions = true` is not supported"
                            .into(),
                    ))
                }
            }
        }
        Ok(Self {
            agents: n,
            targets: n,
            obs_dim,
        })
    }

    /// The agent's own position (simple_spread observes it, `obs[2..4]`).
    pub fn position(&self, obs: &[f32]) -> [f32; 2] {
        [obs[2], obs[3]]
    }

    /// Target `k`'s position relative to the agent whose observation is `obs`.
    pub fn target(&self, obs: &[f32], k: usize) -> [f32; 2] {
        [obs[4 + 2 * k], obs[5 + 2 * k]]
    }

    /// Agent `j`'s position relative to agent `i` (whose observation is `obs`); `j != i`.
    pub fn other(&self, obs: &[f32], i: usize, j: usize) -> [f32; 2] {
        debug_assert_ne!(i, j);
        let slot = if j < i { j } else { j - 1 };
        let at = 4 + 2 * self.targets + 2 * slot;
        [obs[at], obs[at + 1]]
    }

    /// The other agents' relative positions as the observation holds them (`2 (n - 1)`).
    pub fn others<'a>(&self, obs: &'a [f32]) -> &'a [f32] {
        let at = 4 + 2 * self.targets;
        &obs[at..at + 2 * (self.agents - 1)]
    }

    /// The target the agent covers: its nearest (`model.py:772-780`, CN's "cover").
    pub fn cover(&self, obs: &[f32]) -> usize {
        let mut best = (f32::INFINITY, 0);
        for k in 0..self.targets {
            let [x, y] = self.target(obs, k);
            let d = x * x + y * y;
            if d < best.0 {
                best = (d, k);
            }
        }
        best.1
    }

    /// The executor's move toward target `k` (`environment.py:38-78`): none within
    /// [`ARRIVED`] on both axes, else one unit along the axis of the larger distance (mpe's
    /// moves: 1 `-x`, 2 `+x`, 3 `-y`, 4 `+y`).
    pub fn executor(&self, obs: &[f32], k: usize) -> i32 {
        let [dx, dy] = self.target(obs, k);
        if dx.abs().max(dy.abs()) < ARRIVED {
            0
        } else if dx.abs() > dy.abs() {
            if dx > 0.0 {
                2
            } else {
                1
            }
        } else if dy > 0.0 {
            4
        } else {
            3
        }
    }
}
