//! Conformance checks every backend runs in its tests: `conformance::check_all(&mut env, seed)`.
//!
//! They drive the environment with random valid actions (from a fixed seed) and verify the
//! contract's rules: determinism, `set_state(state())` round trips, fork independence, typed errors
//! that leave the state untouched, the end-of-episode error, different seeds giving different
//! initial states, and the centralised-training views: the global state (length, finiteness,
//! determinism), action masks (an allowed choice for every active agent, a masked choice refused
//! with nothing changed) and episode metrics (stable names, finite values, restored by
//! `set_state` and copied by `fork`).
//!
//! A backend that cannot restore a state from JSON (the Python bridge) runs
//! [`check_all_with`] with [`Checks::restorable`] off.

use crate::{Action, Collect, Env, EnvError};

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

/// [`Env::step_collect`] and [`Env::observe_all`] give exactly what [`Env::step`] and the
/// per-agent calls give (a backend's overrides included), over a whole episode, with a
/// character per agent that is not its default.
pub fn check_fused_calls(env: &mut dyn Env, seed: u64, steps: usize) {
    let n = env.n_agents();
    let k = env.spec().n_components();
    let stride = env
        .spec()
        .agents
        .iter()
        .map(|a| a.observation.dim())
        .max()
        .unwrap_or(0)
        + 1;
    let characters: Vec<f32> = (0..n * k).map(|j| 0.25 + 0.5 * (j % 3) as f32).collect();
    env.reset(seed).unwrap();
    let mut fused = env.fork();
    let mut rng = CheckRng::new(seed + 9);
    for t in 0..steps {
        let mut all = vec![f32::NAN; n * stride];
        fused.observe_all(stride, &mut all);
        for (i, a) in env.spec().agents.iter().enumerate() {
            let mut o = vec![0.0; a.observation.dim()];
            env.observe(i, &mut o);
            let row = &all[i * stride..(i + 1) * stride];
            assert_eq!(
                &row[..o.len()],
                &o[..],
                "observe_all: agent {i} at step {t}"
            );
            assert!(
                row[o.len()..].iter().all(|v| v.is_nan()),
                "observe_all wrote past agent {i}'s observation"
            );
        }
        if env.is_finished() {
            break;
        }
        let a = random_actions(env, &mut rng);
        env.step(&a).expect("a valid random action is accepted");
        let (mut comp, mut fix, mut rew) = (vec![0.0; n * k], vec![0.0; n], vec![0.0; n]);
        let (mut term, mut trunc) = (vec![false; n], vec![false; n]);
        let finished = fused
            .step_collect(
                &a,
                &characters,
                Collect {
                    components: &mut comp,
                    fixed: &mut fix,
                    rewards: &mut rew,
                    terminated: &mut term,
                    truncated: &mut trunc,
                },
            )
            .expect("a checked action is accepted");
        assert_eq!(
            finished,
            env.is_finished(),
            "step_collect: finished at step {t}"
        );
        for i in 0..n {
            let c = env.reward_components(i);
            assert_eq!(
                &comp[i * k..(i + 1) * k],
                c,
                "step_collect: components of agent {i}"
            );
            assert_eq!(
                fix[i],
                env.fixed_reward(i),
                "step_collect: fixed term of agent {i}"
            );
            assert_eq!(
                rew[i].to_bits(),
                env.reward_with(i, &characters[i * k..(i + 1) * k])
                    .to_bits(),
                "step_collect: reward of agent {i}"
            );
            let st = env.status(i);
            assert_eq!(
                (term[i], trunc[i]),
                (st.terminated, st.truncated),
                "step_collect: status of agent {i}"
            );
        }
        assert_eq!(
            snapshot(fused.as_ref()),
            snapshot(env),
            "step_collect left another state at step {t}"
        );
    }
}

/// Bad actions are typed errors and change nothing.
pub fn check_errors(env: &mut dyn Env, seed: u64) {
    env.reset(seed).unwrap();
    let before = snapshot(env);
    let state = env.state();
    let global = global_state(env);
    let metrics = env.episode_metrics();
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
    assert_eq!(
        bits(&global_state(env)),
        bits(&global),
        "a refused step changed the global state"
    );
    assert_eq!(
        env.episode_metrics(),
        metrics,
        "a refused step changed the episode metrics"
    );
    assert_eq!(env.step_count(), 0);
}

/// Bit patterns, so that NaN compares equal to itself where it must.
fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Different seeds give different episodes: among `reset(seed + 1..=seed + 3)` at least one
/// differs from `reset(seed)` in some observation or the global state, right after the reset or
/// within the next five steps of null actions (a backend whose initial observations are fixed,
/// such as uniform placement, still differs in its stochastic dynamics). A `reset` that ignores
/// its seed fails here.
pub fn check_seeds(env: &mut dyn Env, seed: u64) {
    let episode = |env: &mut dyn Env, s: u64| {
        env.reset(s).unwrap();
        let mut out = vec![(snapshot(env), bits(&global_state(env)))];
        for _ in 0..5 {
            if env.is_finished() {
                break;
            }
            let null: Vec<Action> = (0..env.n_agents()).map(|i| env.null_action(i)).collect();
            env.step(&null).expect("null actions are accepted");
            out.push((snapshot(env), bits(&global_state(env))));
        }
        out
    };
    let base = episode(env, seed);
    let differs = (1..=3).any(|k| episode(env, seed.wrapping_add(k)) != base);
    assert!(
        differs,
        "reset({seed}) and reset({}..={}) gave the same observations and global states: \
         does reset use its seed?",
        seed.wrapping_add(1),
        seed.wrapping_add(3)
    );
}

/// The global state has [`crate::EnvSpec::state_dim`] finite values on every step, and the same
/// seed and actions give the same global states.
pub fn check_global_state(env: &mut dyn Env, seed: u64, steps: usize) {
    let run = |env: &mut dyn Env| {
        env.reset(seed).unwrap();
        let mut rng = CheckRng::new(seed + 7);
        let mut out = vec![global_state(env)];
        for _ in 0..steps {
            if env.is_finished() {
                break;
            }
            let a = random_actions(env, &mut rng);
            env.step(&a).expect("a valid random action is accepted");
            out.push(global_state(env));
        }
        out
    };
    let a = run(env);
    for (t, s) in a.iter().enumerate() {
        assert_eq!(s.len(), env.spec().state_dim());
        if let Some(k) = s.iter().position(|x| !x.is_finite()) {
            panic!(
                "global state at step {t}: value {k} of {} is {} (not finite, or not written)",
                s.len(),
                s[k]
            );
        }
    }
    let b = run(env);
    assert_eq!(a, b, "same seed and actions gave different global states");
}

/// Every active agent with a discrete part has at least one allowed choice on every step; where a
/// choice is masked, stepping with it is [`EnvError::MaskedAction`] naming the agent and changes
/// nothing. Returns how many masked choices were tried (0 for a backend that masks nothing).
pub fn check_masks(env: &mut dyn Env, seed: u64, steps: usize) -> usize {
    env.reset(seed).unwrap();
    let mut rng = CheckRng::new(seed + 8);
    let mut tried = 0;
    let mut allowed = Vec::new();
    for _ in 0..=steps {
        if env.is_finished() {
            break;
        }
        let good = random_actions(env, &mut rng);
        for i in 0..env.n_agents() {
            let Some(d) = env.spec().agents[i].action.discrete else {
                continue;
            };
            if env.status(i).done() {
                continue;
            }
            allowed_choices(env, i, &mut allowed);
            assert!(
                !allowed.is_empty(),
                "agent {i} at step {}: every discrete choice is masked",
                env.step_count()
            );
            if let Some(k) = (0..d.n as usize).find(|k| !allowed.contains(k)) {
                let before = (snapshot(env), env.state(), bits(&global_state(env)));
                let metrics = env.episode_metrics();
                let count = env.step_count();
                let mut bad = good.clone();
                bad[i].discrete = Some(d.value_at(k));
                match env.step(&bad) {
                    Err(EnvError::MaskedAction { agent, value, .. }) => {
                        assert_eq!((agent, value), (i, d.value_at(k)));
                    }
                    other => panic!(
                        "agent {i}: masked choice {} gave {other:?}, expected MaskedAction",
                        d.value_at(k)
                    ),
                }
                assert_eq!(
                    (snapshot(env), env.state(), bits(&global_state(env))),
                    before,
                    "a refused masked action changed the state"
                );
                assert_eq!(env.episode_metrics(), metrics);
                assert_eq!(env.step_count(), count);
                tried += 1;
            }
        }
        env.step(&good).expect("a valid random action is accepted");
    }
    tried
}

/// Episode metrics keep their names (in order) on every step and have finite values; a fork
/// reports the same metrics as its original; with `restorable`, `set_state(state())` restores
/// them mid-episode.
pub fn check_metrics(env: &mut dyn Env, seed: u64, steps: usize, restorable: bool) {
    env.reset(seed).unwrap();
    let names = |m: &[(String, f64)]| m.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    let first = env.episode_metrics();
    let want = names(&first);
    let mut rng = CheckRng::new(seed + 9);
    let mut saved = None;
    for t in 0..=steps {
        let m = env.episode_metrics();
        assert_eq!(names(&m), want, "episode metric names changed at step {t}");
        for (n, v) in &m {
            assert!(v.is_finite(), "episode metric {n} is {v} at step {t}");
        }
        assert_eq!(
            env.fork().episode_metrics(),
            m,
            "a fork reports other metrics"
        );
        if t == steps / 2 && restorable {
            saved = Some((env.state(), m.clone()));
        }
        if env.is_finished() {
            break;
        }
        let a = random_actions(env, &mut rng);
        env.step(&a).expect("a valid random action is accepted");
    }
    if let Some((state, m)) = saved {
        env.set_state(&state).unwrap();
        assert_eq!(
            env.episode_metrics(),
            m,
            "set_state(state()) did not restore the episode metrics"
        );
    }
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

/// Which checks apply to a backend.
#[derive(Clone, Copy, Debug)]
pub struct Checks {
    /// Whether `set_state(state())` restores a state (off for the Python bridge, which keeps its
    /// state in Python objects): the round-trip check and the metric restore are skipped.
    pub restorable: bool,
}

impl Default for Checks {
    fn default() -> Self {
        Self { restorable: true }
    }
}

/// All of the above.
pub fn check_all(env: &mut dyn Env, seed: u64) {
    check_all_with(env, seed, Checks::default());
}

/// All of the above that `checks` says apply.
pub fn check_all_with(env: &mut dyn Env, seed: u64, checks: Checks) {
    let steps = env.spec().max_steps.min(60);
    check_visibility_and_null(env, seed);
    check_seeds(env, seed);
    check_determinism(env, seed, steps);
    if checks.restorable {
        check_state_roundtrip(env, seed, steps);
    }
    check_fork(env, seed, steps);
    let episode = env.spec().max_steps.min(200);
    check_fused_calls(env, seed, episode);
    check_errors(env, seed);
    check_global_state(env, seed, steps);
    check_masks(env, seed, steps);
    check_metrics(env, seed, steps, checks.restorable);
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

    #[test]
    fn discrete_line_world_conforms() {
        let mut env = LineWorld::discrete(3, 30);
        check_all(&mut env, 11);
    }

    #[test]
    fn masked_line_world_conforms_and_masked_choices_are_tried() {
        let mut env = LineWorld::with_boost_mask(3, 30);
        check_all(&mut env, 11);
        // Over a few seeds some agent is near its goal, so masked boosts get tried.
        let tried: usize = (0..8).map(|s| check_masks(&mut env, s, 30)).sum();
        assert!(tried > 0);
    }

    /// A backend whose reset ignores its seed (issue 17): the seed check refuses it.
    struct SeedBlind(LineWorld);

    impl Env for SeedBlind {
        fn spec(&self) -> &crate::EnvSpec {
            self.0.spec()
        }
        fn reset(&mut self, _seed: u64) -> Result<(), EnvError> {
            self.0.reset(42)
        }
        fn set_state(&mut self, s: &serde_json::Value) -> Result<(), EnvError> {
            self.0.set_state(s)
        }
        fn state(&self) -> serde_json::Value {
            self.0.state()
        }
        fn step(&mut self, a: &[Action]) -> Result<(), EnvError> {
            self.0.step(a)
        }
        fn observe(&self, i: usize, out: &mut [f32]) {
            self.0.observe(i, out)
        }
        fn reward_components(&self, i: usize) -> &[f32] {
            self.0.reward_components(i)
        }
        fn fixed_reward(&self, i: usize) -> f32 {
            self.0.fixed_reward(i)
        }
        fn status(&self, i: usize) -> crate::AgentStatus {
            self.0.status(i)
        }
        fn visible_agents(&self, i: usize, out: &mut Vec<usize>) {
            self.0.visible_agents(i, out)
        }
        fn null_action(&self, i: usize) -> Action {
            self.0.null_action(i)
        }
        fn fork(&self) -> Box<dyn Env> {
            Box::new(SeedBlind(self.0.clone()))
        }
        fn step_count(&self) -> usize {
            self.0.step_count()
        }
    }

    #[test]
    #[should_panic(expected = "does reset use its seed")]
    fn a_reset_that_ignores_its_seed_fails() {
        check_seeds(&mut SeedBlind(LineWorld::new(2, 10)), 3);
    }
}
