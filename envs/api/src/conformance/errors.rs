//! Typed errors that change nothing: bad actions, masked choices, and stepping past the end of
//! the episode.

use super::rollout::bits;
use super::{allowed_choices, global_state, random_actions, run_random, snapshot, CheckRng};
use crate::{Env, EnvError};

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
