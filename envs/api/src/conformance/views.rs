//! What the rest of the contract shows: the global state (length, finiteness, determinism),
//! episode metrics (names, values, restore and fork), visible agents and null actions.

use super::{global_state, random_actions, CheckRng};
use crate::Env;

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
