//! Conformance checks every backend runs in its tests: `conformance::check_all(&mut env, seed)`.
//!
//! They drive the environment with random valid actions (from a fixed seed) and verify the
//! contract's rules: determinism, `set_state(state())` round trips, fork independence, typed errors
//! that leave the state untouched, and the end-of-episode error.

use crate::{Action, Env, EnvError};

/// What one agent sees after a step: observation, components, fixed term, terminated, truncated.
pub type AgentSnapshot = (Vec<f32>, Vec<f32>, f32, bool, bool);

/// A small deterministic generator so the checks need no PRNG crate.
pub struct CheckRng(u64);

impl CheckRng {
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x5DEE_CE66_D1CE_5EED)
    }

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

/// A uniformly random valid action for every agent.
pub fn random_actions(env: &dyn Env, rng: &mut CheckRng) -> Vec<Action> {
    env.spec()
        .agents
        .iter()
        .map(|a| {
            let continuous = a.action.continuous.as_ref().map_or(Vec::new(), |b| {
                b.low
                    .iter()
                    .zip(&b.high)
                    .map(|(l, h)| l + (h - l) * rng.unit())
                    .collect()
            });
            let discrete = a
                .action
                .discrete
                .map(|d| d.value_at((rng.next_u64() % d.n as u64) as usize));
            Action::new(continuous, discrete)
        })
        .collect()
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

/// Same seed, same actions, same trajectory (bit for bit).
pub fn check_determinism(env: &mut dyn Env, seed: u64, steps: usize) {
    env.reset(seed).unwrap();
    let a = run_random(env, &mut CheckRng::new(seed), steps);
    env.reset(seed).unwrap();
    let b = run_random(env, &mut CheckRng::new(seed), steps);
    assert_eq!(a, b, "same seed and actions gave different trajectories");
}

/// `set_state(state())` restores the state exactly, mid-episode.
pub fn check_state_roundtrip(env: &mut dyn Env, seed: u64, steps: usize) {
    env.reset(seed).unwrap();
    let mut rng = CheckRng::new(seed + 1);
    run_random(env, &mut rng, steps / 2);
    let saved = env.state();
    let count = env.step_count();
    let mut rng_a = CheckRng::new(seed + 2);
    let a = run_random(env, &mut rng_a, steps / 2);
    env.set_state(&saved).unwrap();
    assert_eq!(
        env.step_count(),
        count,
        "set_state did not restore the step count"
    );
    let mut rng_b = CheckRng::new(seed + 2);
    let b = run_random(env, &mut rng_b, steps / 2);
    // The first snapshot after set_state may differ in last-step rewards; compare observations.
    assert_eq!(a.len(), b.len());
    for (sa, sb) in a.iter().zip(&b).skip(1) {
        assert_eq!(sa, sb, "trajectory after set_state(state()) differs");
    }
    for (sa, sb) in a[0].iter().zip(&b[0]) {
        assert_eq!(sa.0, sb.0, "observation after set_state(state()) differs");
    }
}

/// A fork steps without touching the original, and steps like the original would.
pub fn check_fork(env: &mut dyn Env, seed: u64, steps: usize) {
    env.reset(seed).unwrap();
    let mut rng = CheckRng::new(seed + 3);
    run_random(env, &mut rng, steps / 3);
    let before = snapshot(env);
    let count = env.step_count();
    let mut fork = env.fork();
    let mut rng_f = CheckRng::new(seed + 4);
    let forked = run_random(fork.as_mut(), &mut rng_f, steps / 3);
    assert_eq!(
        snapshot(env),
        before,
        "stepping a fork changed the original"
    );
    assert_eq!(env.step_count(), count);
    let mut rng_o = CheckRng::new(seed + 4);
    let original = run_random(env, &mut rng_o, steps / 3);
    assert_eq!(
        forked, original,
        "a fork and its original diverged on the same actions"
    );
}

/// Bad actions are typed errors and change nothing.
pub fn check_errors(env: &mut dyn Env, seed: u64) {
    env.reset(seed).unwrap();
    let before = snapshot(env);
    let state = env.state();
    let mut rng = CheckRng::new(seed + 5);
    let good = random_actions(env, &mut rng);

    let too_few = &good[..good.len() - 1];
    assert!(matches!(
        env.step(too_few),
        Err(EnvError::ActionCount { .. })
    ));

    for i in 0..good.len() {
        let space = env.spec().agents[i].action.clone();
        if let Some(b) = &space.continuous {
            let mut bad = good.clone();
            bad[i].continuous[0] = f32::NAN;
            assert!(matches!(env.step(&bad), Err(EnvError::NonFinite { agent, .. }) if agent == i));
            let mut bad = good.clone();
            bad[i].continuous[0] = b.high[0] + 1.0;
            assert!(
                matches!(env.step(&bad), Err(EnvError::OutOfRange { agent, .. }) if agent == i)
            );
            let mut bad = good.clone();
            bad[i].continuous.push(0.0);
            assert!(
                matches!(env.step(&bad), Err(EnvError::ActionLength { agent, .. }) if agent == i)
            );
        }
        if let Some(d) = space.discrete {
            let mut bad = good.clone();
            bad[i].discrete = Some(d.max() + 1);
            assert!(matches!(
                env.step(&bad),
                Err(EnvError::DiscreteOutOfRange { agent, .. }) if agent == i
            ));
            let mut bad = good.clone();
            bad[i].discrete = None;
            assert!(matches!(
                env.step(&bad),
                Err(EnvError::MissingDiscrete { .. })
            ));
        }
    }
    assert_eq!(
        snapshot(env),
        before,
        "a refused step changed the observations"
    );
    assert_eq!(env.state(), state, "a refused step changed the state");
    assert_eq!(env.step_count(), 0);
}

/// Stepping past the end is [`EnvError::EpisodeFinished`].
pub fn check_episode_end(env: &mut dyn Env, seed: u64) {
    env.reset(seed).unwrap();
    let mut rng = CheckRng::new(seed + 6);
    let max = env.spec().max_steps;
    run_random(env, &mut rng, max + 1);
    assert!(env.is_finished(), "episode not finished after max_steps");
    assert!(env.step_count() <= max);
    let a = random_actions(env, &mut rng);
    assert_eq!(env.step(&a), Err(EnvError::EpisodeFinished));
}

/// Visible agents never include the agent itself and are valid indices; null actions are valid.
pub fn check_visibility_and_null(env: &mut dyn Env, seed: u64) {
    env.reset(seed).unwrap();
    let n = env.n_agents();
    let mut vis = Vec::new();
    for i in 0..n {
        env.visible_agents(i, &mut vis);
        assert!(
            vis.iter().all(|&j| j < n && j != i),
            "bad visible agents for {i}: {vis:?}"
        );
        let null = env.null_action(i);
        env.spec().agents[i]
            .action
            .check(i, &null)
            .expect("null action is valid");
    }
    for a in &env.spec().agents {
        assert_eq!(a.default_character.len(), env.spec().n_components());
    }
}

/// All of the above.
pub fn check_all(env: &mut dyn Env, seed: u64) {
    let steps = env.spec().max_steps.min(60);
    check_visibility_and_null(env, seed);
    check_determinism(env, seed, steps);
    check_state_roundtrip(env, seed, steps);
    check_fork(env, seed, steps);
    check_errors(env, seed);
    check_episode_end(env, seed);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toy::LineWorld;

    #[test]
    fn line_world_conforms() {
        let mut env = LineWorld::new(3, 30);
        check_all(&mut env, 11);
    }
}
