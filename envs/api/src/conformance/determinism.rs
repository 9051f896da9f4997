//! The same inputs give the same bits: determinism, `set_state(state())` round trips, forks,
//! the fused calls against the per-agent ones, and different seeds giving different episodes.

use super::rollout::bits;
use super::{global_state, random_actions, run_random, snapshot, CheckRng};
use crate::{Action, Collect, Env};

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
