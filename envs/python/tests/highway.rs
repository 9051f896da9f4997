//! The highway-env backend: multi-agent rollouts, per-vehicle rewards and crashes, forks.
#![cfg(feature = "python")]

mod common;
use common::{make_err, params};

use eftb_api::conformance::{self, CheckRng};
use eftb_api::{Action, Env, EnvError, Params};
use eftb_python::pyo3::prelude::*;

const FAST: &str = "highway/highway-fast-v0";

/// Each controlled vehicle's (crashed, on_road).
fn crashed(env: &eftb_python::PyEnv) -> Vec<(bool, bool)> {
    env.with_python_env(|_py, e| {
        e.getattr("controlled_vehicles")?
            .try_iter()?
            .map(|v| {
                let v = v?;
                Ok((
                    v.getattr("crashed")?.extract::<bool>()?,
                    v.getattr("on_road")?.extract::<bool>()?,
                ))
            })
            .collect()
    })
    .unwrap()
}

/// Step to the end with random actions, checking the per-vehicle rewards against highway-env's
/// own reward function at every step. Returns whether some step had some, not all, crashed.
fn rollout_checking_rewards(env: &mut eftb_python::PyEnv, seed: u64) -> bool {
    rollout_checking(env, seed, true)
}

/// `first_is_env_reward`: whether `env.step`'s own reward is vehicle 0's (highway; racetrack
/// scores vehicle 0 with the norm of the *joint* action, so it is not).
fn rollout_checking(env: &mut eftb_python::PyEnv, seed: u64, first_is_env_reward: bool) -> bool {
    env.reset(seed).unwrap();
    let mut rng = CheckRng::new(seed);
    let n = env.n_agents();
    let mut partial = false;
    while !env.is_finished() {
        let before: Vec<bool> = (0..n).map(|i| env.status(i).done()).collect();
        let a = conformance::random_actions(env, &mut rng);
        env.step(&a).unwrap();
        for (i, &was_done) in before.iter().enumerate() {
            let r = env.default_reward(i);
            if was_done {
                assert!(env.reward_components(i).iter().all(|&c| c == 0.0));
                assert!(env.status(i).done(), "a done vehicle came back");
            } else {
                let native = env.native_rewards()[i];
                assert!(
                    (r as f64 - native).abs() < 1e-5,
                    "vehicle {i}: {r} vs env {native}"
                );
            }
        }
        if first_is_env_reward && !before[0] {
            // highway's env.step reward describes the first controlled vehicle.
            let first = env.env_step_reward().unwrap().unwrap();
            assert!((env.default_reward(0) as f64 - first).abs() < 1e-5);
        }
        // Terminated exactly when crashed, or off the road where the env ends episodes there
        // (racetrack's terminate_off_road); never because another vehicle crashed.
        for (i, &(crash, on_road)) in crashed(env).iter().enumerate() {
            let t = env.status(i).terminated;
            if crash {
                assert!(t, "vehicle {i} crashed but is not terminated");
            } else if t {
                assert!(
                    !on_road || before[i],
                    "vehicle {i} terminated, not crashed, on road"
                );
            }
        }
        let done = (0..n).filter(|&i| env.status(i).terminated).count();
        partial |= done > 0 && done < n;
    }
    assert!(env.step_count() <= env.spec().max_steps);
    partial
}

#[test]
fn multi_agent_discrete_meta_rollouts() {
    let p = params(&[
        ("controlled_vehicles", "3"),
        ("duration", "12"),
        ("vehicles_count", "12"),
    ]);
    let mut env = eftb_python::make_py(FAST, &p).unwrap();
    let spec = env.spec().clone();
    assert_eq!(spec.n_agents(), 3);
    assert_eq!(spec.max_steps, 12);
    assert_eq!(
        spec.reward_components,
        ["collision", "right_lane", "high_speed", "on_road"]
    );
    // highway-fast: collision -1, right lane 0.1, high speed 0.4, normalised over [-1, 0.5].
    let c = &spec.agents[0].default_character;
    let want = [-1.0 / 1.5, 0.1 / 1.5, 0.4 / 1.5, 1.0 / 1.5];
    assert!(
        c.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6),
        "{c:?}"
    );
    for a in &spec.agents {
        assert_eq!(a.observation.dim(), 25);
        let d = a.action.discrete.unwrap();
        assert_eq!((d.min(), d.max()), (0, 4));
    }
    assert_eq!(env.null_action(0), Action::discrete(1));
    let mut partial = false;
    for seed in 0..3 {
        partial |= rollout_checking_rewards(&mut env, seed);
    }
    assert!(
        partial,
        "no step had some but not all vehicles crashed: per-vehicle termination is untested"
    );
}

#[test]
fn multi_agent_continuous_rollouts() {
    let p = params(&[
        ("controlled_vehicles", "2"),
        ("action", "continuous"),
        ("duration", "10"),
        ("vehicles_count", "10"),
    ]);
    let mut env = eftb_python::make_py(FAST, &p).unwrap();
    for a in &env.spec().agents {
        let b = a.action.continuous.as_ref().unwrap();
        assert_eq!(
            (b.low.as_slice(), b.high.as_slice()),
            (&[-1.0, -1.0][..], &[1.0, 1.0][..])
        );
        assert!(a.action.discrete.is_none());
    }
    assert_eq!(env.null_action(1), Action::continuous(vec![0.0, 0.0]));
    rollout_checking_rewards(&mut env, 4);
    // The vehicles moved as commanded: full throttle beats full brake.
    let speed = |env: &eftb_python::PyEnv| -> f64 {
        env.with_python_env(|_py, e| {
            e.getattr("controlled_vehicles")?
                .get_item(0)?
                .getattr("speed")?
                .extract()
        })
        .unwrap()
    };
    env.reset(1).unwrap();
    let mut fast = env.fork();
    for _ in 0..3 {
        env.step(&[
            Action::continuous(vec![-1.0, 0.0]),
            Action::continuous(vec![0.0, 0.0]),
        ])
        .unwrap();
        fast.step(&[
            Action::continuous(vec![1.0, 0.0]),
            Action::continuous(vec![0.0, 0.0]),
        ])
        .unwrap();
    }
    let slow_speed = speed(&env);
    let mut o_slow = vec![0.0; 25];
    let mut o_fast = vec![0.0; 25];
    env.observe(0, &mut o_slow);
    fast.observe(0, &mut o_fast);
    // Observation row 0 is the ego vehicle: [presence, x, y, vx, vy], vx normalised.
    assert!(o_fast[3] > o_slow[3], "{o_fast:?} vs {o_slow:?}");
    assert!(slow_speed < 25.0);
}

#[test]
fn fork_determinism_and_independence() {
    let p = params(&[("controlled_vehicles", "3"), ("duration", "10")]);
    let mut env = eftb_python::make(FAST, &p).unwrap();
    let env = env.as_mut();
    conformance::check_fork(env, 2, 9);
    conformance::check_determinism(env, 3, 6);
    // Original and fork stepped with the same actions stay identical, step by step.
    env.reset(5).unwrap();
    let mut rng = CheckRng::new(5);
    for _ in 0..2 {
        let a = conformance::random_actions(env, &mut rng);
        env.step(&a).unwrap();
    }
    let mut fork = env.fork();
    for _ in 0..4 {
        if env.is_finished() {
            break;
        }
        let a = conformance::random_actions(env, &mut rng);
        env.step(&a).unwrap();
        fork.step(&a).unwrap();
        assert_eq!(
            conformance::snapshot(env),
            conformance::snapshot(fork.as_ref())
        );
    }
}

#[test]
fn conformance_checks_that_apply() {
    let p = params(&[("controlled_vehicles", "2"), ("duration", "4")]);
    let mut env = eftb_python::make(FAST, &p).unwrap();
    let env = env.as_mut();
    assert_eq!(
        env.spec().global_state_dim,
        None,
        "highway-env has no state()"
    );
    conformance::check_all_with(env, 1, conformance::Checks { restorable: false });
    let err = env.set_state(&env.state()).unwrap_err();
    assert!(err.to_string().contains("cannot restore a state"), "{err}");
}

#[test]
fn zero_controlled_vehicles_is_refused_before_python() {
    let err = match eftb_python::make(FAST, &params(&[("controlled_vehicles", "0")])) {
        Ok(_) => panic!("controlled_vehicles=0 accepted"),
        Err(e) => e.to_string(),
    };
    assert_eq!(
        err,
        "parameter 'controlled_vehicles' = '0' is invalid: a positive integer"
    );
    assert!(!err.contains("Traceback"));
}

#[test]
fn visible_agents_are_the_controlled_vehicles_in_view() {
    // No other traffic: the controlled vehicles are each other's nearest neighbours.
    let p = params(&[
        ("controlled_vehicles", "3"),
        ("vehicles_count", "0"),
        ("duration", "3"),
    ]);
    let mut env = eftb_python::make_py(FAST, &p).unwrap();
    env.reset(0).unwrap();
    let mut vis = Vec::new();
    let mut seen = 0;
    for i in 0..3 {
        env.visible_agents(i, &mut vis);
        assert!(!vis.contains(&i));
        let mut o = vec![0.0; 25];
        env.observe(i, &mut o);
        // Rows 1.. of the Kinematics observation: presence flags of the observed vehicles.
        let present = (1..5).filter(|r| o[r * 5] == 1.0).count();
        assert_eq!(
            vis.len(),
            present,
            "agent {i}: {vis:?} vs {present} observed rows"
        );
        seen += vis.len();
    }
    assert!(seen > 0, "no vehicle saw another");
}

#[test]
fn config_keys_are_checked() {
    let err = make_err(FAST, &params(&[("controled_vehicles", "2")]));
    match &err {
        EnvError::UnknownParameter { name, allowed } => {
            assert_eq!(name, "controled_vehicles");
            assert!(allowed.contains("controlled_vehicles") && allowed.contains("lanes_count"));
        }
        other => panic!("{other}"),
    }
    let err = make_err(FAST, &params(&[("action", "teleport")]));
    assert!(err.to_string().contains("discrete_meta"), "{err}");
    let err = make_err(FAST, &params(&[("bridge.max_steps", "9")]));
    assert!(err.to_string().contains("duration"), "{err}");
    let err = make_err("highway/intersection-v0", &Params::new());
    assert!(
        err.to_string().contains("HighwayEnv, RacetrackEnv"),
        "{err}"
    );
    let err = make_err("highway/no-such-env-v0", &Params::new());
    assert!(
        err.to_string().contains("NameNotFound") || err.to_string().contains("doesn't exist"),
        "{err}"
    );
    // Dotted keys reach the per-agent configs.
    let env = eftb_python::make(
        FAST,
        &params(&[
            ("controlled_vehicles", "2"),
            ("observation.vehicles_count", "7"),
        ]),
    )
    .unwrap();
    assert_eq!(env.spec().agents[0].observation.dim(), 35);
}

#[test]
fn racetrack_per_vehicle_rewards() {
    let p = params(&[("controlled_vehicles", "2"), ("duration", "3")]);
    let mut env = eftb_python::make_py("highway/racetrack-v1", &p).unwrap();
    let spec = env.spec().clone();
    assert_eq!(
        spec.reward_components,
        ["lane_centering", "action", "collision", "on_road"]
    );
    // Racetrack steers only: one continuous value per vehicle.
    assert_eq!(spec.agents[1].action.continuous_dim(), 1);
    rollout_checking(&mut env, 3, false);
    // Vehicle 0 earns something on its first step (it starts on the road, centred).
    env.reset(3).unwrap();
    env.step(&[env.null_action(0), env.null_action(1)]).unwrap();
    assert!(env.native_rewards()[0] > 0.0, "{:?}", env.native_rewards());
    assert!((env.default_reward(0) as f64 - env.native_rewards()[0]).abs() < 1e-5);
}
