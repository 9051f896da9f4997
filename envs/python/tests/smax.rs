//! `smax/<map>`: JaxMARL's SMAX through the bridge. Every test that steps uses `smax/2s3z` with
//! the default parameters, so the process compiles SMAX's reset and step once (they are shared).
#![cfg(feature = "python")]

mod common;
use common::{make_err, params};

use eftb_api::conformance::{self, CheckRng};
use eftb_api::{Action, Env, EnvError, Params};

const MAP: &str = "smax/2s3z";
/// SMAX's discrete actions: 0..3 move, 4 stop, 5.. attack enemy k - 5.
const STOP: i32 = 4;
const EAST: i32 = 1;

fn mask(env: &dyn Env, i: usize) -> Vec<bool> {
    let mut m = vec![true; env.spec().agents[i].action.discrete.unwrap().n as usize];
    env.action_mask(i, &mut m);
    m
}

/// Attack the first enemy in range, else walk east (towards the enemy's side), dead units stop.
fn scripted(env: &dyn Env) -> Vec<Action> {
    (0..env.n_agents())
        .map(|i| {
            let m = mask(env, i);
            let a = match (5..m.len()).find(|&k| m[k]) {
                Some(k) => k as i32,
                None if m[EAST as usize] => EAST,
                None => STOP,
            };
            Action::discrete(a)
        })
        .collect()
}

/// Uniform among the allowed choices.
fn random(env: &dyn Env, rng: &mut CheckRng) -> Vec<Action> {
    (0..env.n_agents())
        .map(|i| {
            let allowed: Vec<i32> = mask(env, i)
                .iter()
                .enumerate()
                .filter(|(_, m)| **m)
                .map(|(k, _)| k as i32)
                .collect();
            Action::discrete(allowed[(rng.next_u64() % allowed.len() as u64) as usize])
        })
        .collect()
}

fn metric(env: &dyn Env, name: &str) -> f64 {
    env.episode_metrics()
        .into_iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no metric {name}"))
        .1
}

#[test]
fn listed_maps_map_onto_the_contract() {
    // (id, allies, enemies): obs = 13 * (allies - 1 + enemies) + 10, state = 12 * units.
    for (id, allies, enemies) in [
        ("smax/2s3z", 5, 5),
        ("smax/3s5z_vs_3s6z", 8, 9),
        ("smax/6h_vs_8z", 6, 8),
    ] {
        let env = eftb_python::make(id, &Params::new()).unwrap();
        let spec = env.spec();
        assert_eq!(spec.n_agents(), allies, "{id}");
        assert_eq!(spec.reward_components, ["damage", "win"]);
        assert_eq!(spec.max_steps, 100);
        assert!((spec.gamma - 0.99).abs() < 1e-6);
        assert_eq!(spec.state_dim(), 12 * (allies + enemies), "{id}");
        for (i, a) in spec.agents.iter().enumerate() {
            assert_eq!(a.name, format!("ally_{i}"));
            assert_eq!(a.team, "ally");
            assert_eq!(
                a.observation.dim(),
                13 * (allies - 1 + enemies) + 10,
                "{id}"
            );
            assert_eq!(a.action.discrete.unwrap().n as usize, 5 + enemies, "{id}");
            assert!(a.action.continuous.is_none());
            assert_eq!(a.default_character, [1.0, 1.0]);
            assert_eq!(env.null_action(i), Action::discrete(STOP));
        }
        let names: Vec<String> = env.episode_metrics().into_iter().map(|(n, _)| n).collect();
        assert_eq!(names, ["won", "allies_alive", "enemies_alive"]);
    }
    let env = eftb_python::make(MAP, &params(&[("won_battle_bonus", "2.5")])).unwrap();
    assert_eq!(env.spec().agents[0].default_character, [1.0, 2.5]);
}

#[test]
fn conforms_except_json_state() {
    let mut env = eftb_python::make(MAP, &Params::new()).unwrap();
    let env = env.as_mut();
    conformance::check_all_with(env, 3, conformance::Checks { restorable: false });
    // Enemies start out of range, so attack choices are masked and were tried.
    assert!(conformance::check_masks(env, 4, 10) > 0);
    let err = env.set_state(&env.state()).unwrap_err();
    assert!(err.to_string().contains("cannot restore a state"), "{err}");
}

#[test]
fn same_seed_same_episode_in_separate_envs_and_forks() {
    let run = |env: &mut dyn Env, seed: u64| {
        env.reset(seed).unwrap();
        let mut rng = CheckRng::new(9);
        let mut out = Vec::new();
        let mut obs = vec![0.0; env.spec().agents[0].observation.dim()];
        let mut state = vec![0.0; env.spec().state_dim()];
        while !env.is_finished() {
            let a = random(env, &mut rng);
            env.step(&a).unwrap();
            env.observe(0, &mut obs);
            env.global_state(&mut state);
            out.push((
                obs.clone(),
                state.clone(),
                env.reward_components(0).to_vec(),
                env.episode_metrics(),
            ));
        }
        out
    };
    let mut a = eftb_python::make(MAP, &Params::new()).unwrap();
    let mut b = eftb_python::make(MAP, &Params::new()).unwrap();
    let first = run(a.as_mut(), 11);
    assert!(!first.is_empty());
    assert_eq!(first, run(b.as_mut(), 11), "same seed, same actions");
    assert_ne!(first, run(b.as_mut(), 12), "another seed, another episode");

    // A fork mid-episode goes on exactly as its original would, and leaves it alone.
    a.reset(5).unwrap();
    let mut rng = CheckRng::new(1);
    for _ in 0..10 {
        let act = random(a.as_ref(), &mut rng);
        a.step(&act).unwrap();
    }
    let mut fork = a.fork();
    let mut obs_a = vec![0.0; a.spec().agents[0].observation.dim()];
    let mut obs_f = obs_a.clone();
    for _ in 0..20 {
        if a.is_finished() {
            break;
        }
        let act = scripted(a.as_ref());
        a.step(&act).unwrap();
        fork.step(&act).unwrap();
        a.observe(0, &mut obs_a);
        fork.observe(0, &mut obs_f);
        assert_eq!(obs_a, obs_f);
        assert_eq!(a.reward_components(2), fork.reward_components(2));
        assert_eq!(a.episode_metrics(), fork.episode_metrics());
    }
}

#[test]
fn reward_splits_into_damage_and_win_and_won_is_reported() {
    let mut env = eftb_python::make_py(MAP, &Params::new()).unwrap();
    let (mut wins, mut losses) = (0, 0);
    for seed in 0..12 {
        env.reset(seed).unwrap();
        let mut ret = 0.0;
        while !env.is_finished() {
            let a = scripted(&env);
            env.step(&a).unwrap();
            for i in 0..env.n_agents() {
                // c . components is SMAX's own reward, for every ally (dead ones too).
                let native = env.native_rewards()[i] as f32;
                assert!((env.default_reward(i) - native).abs() < 1e-6);
                assert_eq!(env.reward_components(i), env.reward_components(0));
            }
            let c = env.reward_components(0);
            assert!(c[0] >= 0.0 && (c[1] == 0.0 || c[1] == 1.0), "{c:?}");
            if c[1] == 1.0 {
                assert!(env.is_finished(), "the win comes on the last step");
            }
            ret += env.default_reward(0);
        }
        let (won, allies, enemies) = (
            metric(&env, "won"),
            metric(&env, "allies_alive"),
            metric(&env, "enemies_alive"),
        );
        assert_eq!(won == 1.0, enemies == 0.0 && allies > 0.0);
        let over = allies == 0.0 || enemies == 0.0;
        for i in 0..env.n_agents() {
            // The episode ends for everyone: terminated when a side is wiped out, else
            // truncated at max_steps.
            assert_eq!(env.status(i).terminated, over);
            assert_eq!(env.status(i).truncated, !over);
        }
        assert!(over || env.step_count() == 100);
        if won == 1.0 {
            wins += 1;
            assert_eq!(env.reward_components(0)[1], 1.0);
            assert!(ret > 1.0, "a win returns the damage and the bonus: {ret}");
        } else if allies == 0.0 {
            losses += 1;
        }
    }
    // The scripted policy wins some and loses some on these seeds (fixed: SMAX is deterministic).
    assert!(wins > 0 && losses > 0, "wins {wins}, losses {losses}");
}

#[test]
fn dead_units_may_only_stop_and_masked_actions_are_refused() {
    let mut env = eftb_python::make(MAP, &Params::new()).unwrap();
    env.reset(0).unwrap();
    // At the start every enemy is out of range: attacks are masked, moving and stopping are not.
    let m = mask(env.as_ref(), 0);
    assert_eq!(&m[..5], &[true; 5]);
    assert!(m[5..].iter().all(|x| !x));
    let mut a: Vec<Action> = (0..5).map(|_| Action::discrete(STOP)).collect();
    a[3] = Action::discrete(7);
    let err = env.step(&a).unwrap_err();
    assert_eq!(
        err,
        EnvError::MaskedAction {
            agent: 3,
            value: 7,
            allowed: "0, 1, 2, 3, 4".into()
        }
    );
    assert_eq!(
        err.to_string(),
        "agent 3: discrete action 7 is masked (not available now); available: 0, 1, 2, 3, 4"
    );
    assert_eq!(env.step_count(), 0, "a refused step changes nothing");
    // Play until a unit dies: from then on its mask allows only stop, and it is still active.
    let mut seen_dead = false;
    for seed in 0..6 {
        env.reset(seed).unwrap();
        while !env.is_finished() && !seen_dead {
            let a = scripted(env.as_ref());
            env.step(&a).unwrap();
            for i in 0..env.n_agents() {
                let m = mask(env.as_ref(), i);
                if m.iter().filter(|x| **x).count() == 1 && !env.is_finished() {
                    assert!(m[STOP as usize]);
                    assert!(!env.status(i).done(), "a dead unit stays in the episode");
                    let mut a = scripted(env.as_ref());
                    a[i] = Action::discrete(EAST);
                    let err = env.step(&a).unwrap_err();
                    assert!(
                        matches!(err, EnvError::MaskedAction { agent, value: 1, .. } if agent == i),
                        "{err}"
                    );
                    seen_dead = true;
                }
            }
        }
    }
    assert!(seen_dead, "some ally died within six scripted episodes");
}

#[test]
fn bad_maps_and_parameters_are_clear_errors() {
    let err = make_err("smax/4z_vs_nothing", &Params::new());
    let text = err.to_string();
    assert!(matches!(err, EnvError::UnknownEnv { .. }), "{text}");
    for known in ["smax/2s3z", "smax/3s5z_vs_3s6z", "smax/6h_vs_8z", "smax/3m"] {
        assert!(text.contains(known), "{text}");
    }
    let err = make_err(MAP, &params(&[("num_allies", "3")]));
    assert!(
        matches!(&err, EnvError::UnknownParameter { name, allowed }
            if name == "num_allies" && allowed.contains("won_battle_bonus")),
        "{err}"
    );
    let err = make_err(MAP, &params(&[("attack_mode", "nearest")]));
    assert_eq!(
        err.to_string(),
        "parameter 'attack_mode' = 'nearest' is invalid: closest or random"
    );
    let err = make_err(MAP, &params(&[("max_steps", "0")]));
    assert!(err.to_string().contains("'max_steps'"), "{err}");
    let err = make_err(MAP, &params(&[("bridge.max_steps", "50")]));
    assert!(err.to_string().contains("max_steps=N"), "{err}");
    let err = make_err(MAP, &params(&[("won_battle_bonus", "big")]));
    assert!(err.to_string().contains("a finite number"), "{err}");
}
