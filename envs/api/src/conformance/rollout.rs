//! What the checks drive an environment with: [`CheckRng`], random valid actions (masks
//! respected), the rollout [`run_random`], and the [`snapshot`] of what every agent sees.

use crate::{Action, Env};

/// What one agent sees after a step: observation, components, fixed term, terminated, truncated.
pub type AgentSnapshot = (Vec<f32>, Vec<f32>, f32, bool, bool);

/// A small deterministic generator so the checks need no PRNG crate.
pub struct CheckRng(u64);

impl CheckRng {
    /// A generator whose stream is fixed by `seed` (the same seed, the same draws).
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x5DEE_CE66_D1CE_5EED)
    }

    /// The next 64 bits (SplitMix64: a Weyl step, then the SplitMix finaliser).
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A uniformly random valid action for every agent; the discrete part is drawn among the
/// choices [`Env::action_mask`] allows (all of them by default).
pub fn random_actions(env: &dyn Env, rng: &mut CheckRng) -> Vec<Action> {
    let mut mask = Vec::new();
    env.spec()
        .agents
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let continuous = a.action.continuous.as_ref().map_or(Vec::new(), |b| {
                b.low
                    .iter()
                    .zip(&b.high)
                    .map(|(l, h)| l + (h - l) * rng.unit())
                    .collect()
            });
            let discrete = a.action.discrete.map(|d| {
                allowed_choices(env, i, &mut mask);
                if mask.is_empty() || env.status(i).done() {
                    d.value_at((rng.next_u64() % d.n as u64) as usize)
                } else {
                    d.value_at(mask[(rng.next_u64() % mask.len() as u64) as usize])
                }
            });
            Action::new(continuous, discrete)
        })
        .collect()
}

/// The indices `k` (value `start + k`) of agent `agent`'s discrete choices its mask allows now
/// (empty when it has no discrete part).
pub fn allowed_choices(env: &dyn Env, agent: usize, out: &mut Vec<usize>) {
    out.clear();
    if let Some(d) = env.spec().agents[agent].action.discrete {
        let mut mask = vec![true; d.n as usize];
        env.action_mask(agent, &mut mask);
        out.extend(mask.iter().enumerate().filter(|(_, m)| **m).map(|(k, _)| k));
    }
}

/// The global state [`Env::global_state`] writes now (length [`crate::EnvSpec::state_dim`];
/// values it leaves unwritten stay NaN, which the checks catch).
pub fn global_state(env: &dyn Env) -> Vec<f32> {
    let mut s = vec![f32::NAN; env.spec().state_dim()];
    env.global_state(&mut s);
    s
}

/// Everything an agent sees after a step: observation, components, fixed term, status.
pub fn snapshot(env: &dyn Env) -> Vec<AgentSnapshot> {
    (0..env.n_agents())
        .map(|i| {
            let mut o = vec![0.0; env.spec().agents[i].observation.dim()];
            env.observe(i, &mut o);
            let s = env.status(i);
            (
                o,
                env.reward_components(i).to_vec(),
                env.fixed_reward(i),
                s.terminated,
                s.truncated,
            )
        })
        .collect()
}

/// Run `steps` random steps (stopping at the episode's end), returning each step's snapshot.
pub fn run_random(env: &mut dyn Env, rng: &mut CheckRng, steps: usize) -> Vec<Vec<AgentSnapshot>> {
    let mut out = vec![snapshot(env)];
    for _ in 0..steps {
        if env.is_finished() {
            break;
        }
        let a = random_actions(env, rng);
        env.step(&a).expect("a valid random action is accepted");
        out.push(snapshot(env));
    }
    out
}

/// Bit patterns, so that NaN compares equal to itself where it must.
pub(super) fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}
