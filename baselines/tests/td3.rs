//! Multi-character TD3 learns on `toy/line`; the post-processor matches the paper's g.

mod common;

use eftb_api::toy::LineWorld;
use eftb_api::{Action, DiscreteSpace, Env};
use eftb_baselines::per::ReplayKind;
use eftb_baselines::td3::{
    evaluate_policy, post_process, post_process_w, proto_bin_centre, Td3, Td3Config,
};
use eftb_baselines::CharacterSpace;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn post_processor_matches_the_paper_and_splits_bins_evenly() {
    for w in 1..=4u32 {
        let d = DiscreteSpace::symmetric(w);
        for i in 0..=2000 {
            let x = -1.0 + i as f32 / 1000.0;
            assert_eq!(
                post_process(x, &d),
                post_process_w(w as f32 * x, w),
                "W={w}, x={x}"
            );
        }
        // Each value owns an equal share of [-W, W].
        let mut counts = vec![0usize; d.n as usize];
        for i in 0..100_000 {
            let x = -1.0 + 2.0 * (i as f32 + 0.5) / 100_000.0;
            counts[d.index_of(post_process(x, &d))] += 1;
        }
        for c in &counts {
            assert!(
                (*c as f32 - 100_000.0 / d.n as f32).abs() < 10.0,
                "{counts:?}"
            );
        }
        for v in d.min()..=d.max() {
            assert_eq!(post_process(proto_bin_centre(v, &d), &d), v);
        }
    }
    // W = 1, the lane change: the thresholds sit at +-1/3.
    assert_eq!(post_process_w(-0.34, 1), -1);
    assert_eq!(post_process_w(-0.32, 1), 0);
    assert_eq!(post_process_w(0.32, 1), 0);
    assert_eq!(post_process_w(0.34, 1), 1);
    assert_eq!(post_process_w(1.0, 1), 1);
    assert_eq!(post_process_w(-1.0, 1), -1);
    // A two-valued space {0, 1} (toy/line's boost).
    assert_eq!(post_process(-0.01, &DiscreteSpace::new(2)), 0);
    assert_eq!(post_process(0.01, &DiscreteSpace::new(2)), 1);
}

#[test]
fn bad_config_names_the_field() {
    let env = LineWorld::new(2, 25);
    let space = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap();
    let cfg = Td3Config {
        tau: 0.0,
        ..Td3Config::default()
    };
    let e = Td3::new(env.spec(), space.clone(), cfg, 0).err().unwrap();
    assert!(e.to_string().contains("`tau`"), "{e}");
    let wrong = CharacterSpace::new_box(vec![0.0], vec![1.0]).unwrap();
    let e = Td3::new(env.spec(), wrong, Td3Config::default(), 0)
        .err()
        .unwrap();
    assert!(e.to_string().contains("expected 2"), "{e}");
}

/// The share of the gap from random actions to the scripted policy a trained policy must close.
const GAP: f32 = 0.8;

fn random_return(env: &mut LineWorld, chars: &[Vec<Vec<f32>>]) -> f32 {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut total = 0.0;
    for (k, ch) in chars.iter().enumerate() {
        env.reset(10_000 + k as u64).unwrap();
        while !env.is_finished() {
            let acts: Vec<Action> = (0..2)
                .map(|_| Action::new(vec![rng.gen_range(-1.0..1.0)], Some(rng.gen_range(0..2))))
                .collect();
            env.step(&acts).unwrap();
            for (i, c) in ch.iter().enumerate() {
                total += env.reward_with(i, c) / 2.0;
            }
        }
    }
    total / chars.len() as f32
}

#[test]
fn multi_character_td3_beats_untrained_and_random_on_toy_line() {
    multi_character_learns(Td3Config {
        learning_starts: 256,
        ..Td3Config::default()
    });
}

#[test]
fn multi_character_td3_with_prioritized_replay_learns_too() {
    multi_character_learns(Td3Config {
        learning_starts: 256,
        replay: ReplayKind::Prioritized,
        // Beta annealed to 1 over the run (4000 steps), RLlib's other defaults.
        per_beta_final: 1.0,
        per_beta_steps: 4000,
        ..Td3Config::default()
    });
}

/// 160 episodes of `cfg` on `toy/line`, for three training seeds: each trained policy closes
/// most of the gap from random actions to the scripted policy (`common::scripted_return`, on
/// the same episodes and characters), beats the untrained one, and uses its character.
fn multi_character_learns(cfg: Td3Config) {
    for seed in 0..3 {
        multi_character_learns_from(cfg.clone(), seed);
    }
}

fn multi_character_learns_from(cfg: Td3Config, seed: u64) {
    let mut env = LineWorld::new(2, 25);
    let space = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap();
    let mut td3 = Td3::new(env.spec(), space.clone(), cfg, seed).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(999);
    let chars: Vec<Vec<Vec<f32>>> = (0..20)
        .map(|_| (0..2).map(|_| space.sample_vec(&mut rng)).collect())
        .collect();
    let eval = |td3: &Td3, env: &mut LineWorld| {
        chars
            .iter()
            .enumerate()
            .map(|(k, ch)| {
                let r = evaluate_policy(&td3.policy, env, ch, 10_000 + k as u64, 25).unwrap();
                r.iter().sum::<f32>() / 2.0
            })
            .sum::<f32>()
            / chars.len() as f32
    };
    let untrained = eval(&td3, &mut env);
    let random = random_return(&mut env, &chars);
    for ep in 0..160 {
        let st = td3.train_episode(&mut env, ep, 25).unwrap();
        assert!(st.critic_loss.is_some_and(f32::is_finite) || st.updates == 0);
    }
    let trained = eval(&td3, &mut env);
    let scripted = common::scripted_return(&mut env, &chars, 25);
    assert!(
        common::closes_gap(trained, random, scripted, GAP) && trained > untrained + 1.0,
        "seed {seed}: trained {trained}, untrained {untrained}, random {random}, scripted {scripted}"
    );
    // The learned policy uses its character: a large effort weight makes it move more gently.
    let mut cache = Default::default();
    let obs = [0.8, -0.4, 0.3];
    let eager = td3.policy.teams[0]
        .act(&obs, &[1.0, 0.0], &mut cache)
        .continuous[0];
    let lazy = td3.policy.teams[0]
        .act(&obs, &[0.2, 2.0], &mut cache)
        .continuous[0];
    assert!(eager > lazy, "eager {eager} vs lazy {lazy}");
}

/// The same seed gives the same weights; the test can fail: updates happened, the weights moved
/// from their initial values, and another seed gives other weights.
#[test]
fn training_is_deterministic_from_the_seed() {
    let run = |seed: u64| {
        let mut env = LineWorld::new(2, 10);
        let space = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap();
        let cfg = Td3Config {
            learning_starts: 32,
            batch_size: 16,
            relabel: 0.5,
            ..Td3Config::default()
        };
        let mut td3 = Td3::new(env.spec(), space, cfg, seed).unwrap();
        let initial = td3.policy.teams[0].actor.params.clone();
        let mut updates = 0;
        for ep in 0..6 {
            updates += td3.train_episode(&mut env, ep, 10).unwrap().updates;
        }
        (initial, td3.policy.teams[0].actor.params.clone(), updates)
    };
    let (initial, a, updates) = run(7);
    assert!(updates > 0, "no update in 60 steps");
    assert_ne!(initial, a, "the actor's weights did not move");
    assert_eq!(a, run(7).1, "the same seed, the same weights");
    assert_ne!(a, run(8).1, "another seed, other weights");
}

#[test]
fn plain_td3_without_character_input_learns_too() {
    let mut env = LineWorld::new(2, 25);
    let space = CharacterSpace::Finite {
        points: vec![vec![1.0, 0.1]],
    };
    let cfg = Td3Config {
        learning_starts: 256,
        character_input: false,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(env.spec(), space, cfg, 1).unwrap();
    assert_eq!(td3.policy.teams[0].input_dim(), 3);
    let chars = vec![vec![1.0, 0.1]; 2];
    let eval = |td3: &Td3, env: &mut LineWorld| {
        (0..10)
            .map(|k| {
                evaluate_policy(&td3.policy, env, &chars, 500 + k, 25)
                    .unwrap()
                    .iter()
                    .sum::<f32>()
            })
            .sum::<f32>()
            / 20.0
    };
    let before = eval(&td3, &mut env);
    for ep in 0..120 {
        td3.train_episode(&mut env, ep, 25).unwrap();
    }
    let after = eval(&td3, &mut env);
    assert!(after > before + 1.0, "before {before}, after {after}");
}

#[test]
fn deterministic_evaluation_respects_action_masks() {
    use eftb_baselines::runner::{run_episode, ActWith, PolicyAgent};
    use eftb_baselines::{Policy, Scratch};
    // A policy that always boosts: its proto-action output is saturated at +1.
    let env = LineWorld::with_boost_mask(2, 25);
    let space = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap();
    let mut td3 = Td3::new(env.spec(), space, Td3Config::default(), 0).unwrap();
    let actor = &mut td3.policy.teams[0].actor;
    let n = actor.params.len();
    actor.params[n - 1] = 50.0; // output bias of the proto-action
    let policy = td3.policy.clone();
    let chars = vec![vec![1.0, 0.1]; 2];
    let mut masked_seen = false;
    for seed in 0..20 {
        let mut env = LineWorld::with_boost_mask(2, 25);
        // Through PolicyAgent (mask-aware) every episode runs to its end...
        let out = run_episode(&mut env, seed, 25, &chars, &mut PolicyAgent::new(&policy)).unwrap();
        assert_eq!(out.steps, 25);
        // ...while the same policy ignoring the mask is refused near the goal.
        let mut s = Scratch::default();
        let blind = run_episode(
            &mut env,
            seed,
            25,
            &chars,
            &mut ActWith(
                |v: &eftb_baselines::runner::StepView, a: &mut [eftb_api::Action]| {
                    for (i, x) in a.iter_mut().enumerate() {
                        *x = policy.act(i, &v.obs[i], &chars[i], None, &mut s);
                    }
                    Ok(())
                },
            ),
        );
        masked_seen |= blind.is_err_and(|e| e.to_string().contains("masked"));
    }
    assert!(
        masked_seen,
        "the always-boost policy never met the mask: the test shows nothing"
    );
}

/// Agents of one team share a network, so a team whose agents differ in observation or action
/// shape is refused by every built-in learner, naming the two agents and the team.
#[test]
fn a_team_with_two_shapes_is_refused_by_every_learner() {
    use eftb_api::BoxSpace;
    use eftb_baselines::registry;
    use eftb_baselines::runner::Characters;
    use eftb_baselines::LearnerSetup;
    let base = LineWorld::new(2, 10).spec().clone();
    let mut wider = base.clone();
    wider.agents[1].observation = BoxSpace::uniform(5, -2.0, 2.0);
    let mut other_action = base.clone();
    other_action.agents[1].action.continuous = Some(BoxSpace::uniform(2, -1.0, 1.0));
    for entry in registry::builtin() {
        let setup = LearnerSetup {
            config: (entry.check_config)(&(entry.default_config)()).unwrap(),
            seed: 0,
            characters: Characters::Default,
            space: entry
                .character_conditioned
                .then(|| CharacterSpace::new_box(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap()),
        };
        // The shapes of toy/line itself are fine.
        assert!((entry.new)(&base, &setup).is_ok(), "{}", entry.name);
        // Independent SAC shares nothing inside a team (one network per agent), so two shapes
        // in one team are fine for it.
        if entry.name == "isac" {
            for spec in [&wider, &other_action] {
                assert!(
                    (entry.new)(spec, &setup).is_ok(),
                    "isac refused per-agent shapes"
                );
            }
            continue;
        }
        // ToM2C's character variant (toy/line has no targets) shares one network across all
        // agents, not per team.
        let want = if entry.name == "tom2c" {
            "agents `agent_0` and `agent_1` differ in observation, action or character shape"
        } else {
            "agents `agent_0` and `agent_1` of team `agent` differ in observation or action space"
        };
        for spec in [&wider, &other_action] {
            let e = (entry.new)(spec, &setup)
                .err()
                .unwrap_or_else(|| panic!("{} accepted two shapes in one team", entry.name))
                .to_string();
            assert!(e.contains(want), "{}: {e}", entry.name);
        }
    }
}

#[test]
fn prioritized_replay_is_deterministic_and_its_priorities_matter() {
    let run = |replay: ReplayKind, alpha: f64| {
        let mut env = LineWorld::new(2, 10);
        let space = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap();
        let cfg = Td3Config {
            learning_starts: 32,
            batch_size: 16,
            relabel: 0.5,
            replay,
            per_alpha: alpha,
            ..Td3Config::default()
        };
        let mut td3 = Td3::new(env.spec(), space, cfg, 7).unwrap();
        for ep in 0..6 {
            td3.train_episode(&mut env, ep, 10).unwrap();
        }
        td3.policy.teams[0].actor.params.clone()
    };
    let per = run(ReplayKind::Prioritized, 0.6);
    assert_eq!(per, run(ReplayKind::Prioritized, 0.6));
    assert_ne!(per, run(ReplayKind::Uniform, 0.6));
    // The priorities steer the draws: another exponent, other draws.
    assert_ne!(per, run(ReplayKind::Prioritized, 0.0));
}

#[test]
fn exploration_scale_follows_rllibs_gaussian_noise_schedule() {
    let cfg = Td3Config {
        random_transitions: 100,
        explore_final_scale: 0.01,
        explore_scale_steps: 1000,
        ..Td3Config::default()
    };
    assert_eq!(cfg.explore_scale(0), 1.0);
    assert_eq!(cfg.explore_scale(100), 1.0);
    assert!((cfg.explore_scale(600) - 0.505).abs() < 1e-6);
    assert_eq!(cfg.explore_scale(1100), 0.01);
    assert_eq!(cfg.explore_scale(1_000_000), 0.01);
    // The default: no decay at all.
    assert_eq!(Td3Config::default().explore_scale(1_000_000), 1.0);
}

#[test]
fn per_exponents_outside_the_unit_interval_are_refused_naming_the_key() {
    let env = LineWorld::new(2, 25);
    let space = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap();
    for (cfg, key) in [
        (
            Td3Config {
                per_alpha: 1.5,
                ..Td3Config::default()
            },
            "per_alpha",
        ),
        (
            Td3Config {
                per_beta: -0.5,
                ..Td3Config::default()
            },
            "per_beta",
        ),
        (
            Td3Config {
                per_beta_final: 2.0,
                ..Td3Config::default()
            },
            "per_beta_final",
        ),
    ] {
        let e = Td3::new(env.spec(), space.clone(), cfg, 0).err().unwrap();
        let msg = e.to_string();
        assert!(
            msg.contains(&format!("`{key}`")) && msg.contains("[0, 1]"),
            "{msg}"
        );
    }
}
