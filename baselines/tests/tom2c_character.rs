//! ToM2C's character variant (issue 27), for environments without targets: it learns `toy/line`
//! (beside random actions, the scripted policy and its untrained self); on the driving ring its
//! ToM net, trained by its own loss on drivers whose actions depend on their characters,
//! estimates the sensed drivers' characters far better than the constant guess (the batch's
//! mean character), and its gates both send and withhold; a run is the same on one and two
//! threads, and a loaded policy acts as the trained one. Fixed seeds.

mod common;

use eftb_api::toy::LineWorld;
use eftb_api::{Action, Env};
use eftb_baselines::learner::{train, Budget, Progress, TrainContext};
use eftb_baselines::runner::{run_episode, PolicyAgent};
use eftb_baselines::tom2c::character::{tom_loss, tom_update, Collector, EpisodeData, Tom2cChar};
use eftb_baselines::tom2c::Tom2cConfig;
use eftb_baselines::{Adam, Characters, Policy};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Training frames of the `toy/line` learning test.
const LINE_FRAMES: usize = 30_000;

fn line_ctx(seed: u64) -> TrainContext {
    TrainContext {
        seed,
        max_steps: 25,
        characters: Characters::Default,
    }
}

fn trained_line(frames: usize, seed: u64) -> Tom2cChar {
    let mut env = LineWorld::new(2, 25);
    let mut l = Tom2cChar::build(
        env.spec(),
        Characters::Default,
        Tom2cConfig::default(),
        seed,
    )
    .unwrap();
    let budget = Budget {
        episodes: None,
        frames: Some(frames),
    };
    train(&mut l, &mut env, &line_ctx(seed), budget, &mut |_, _| {
        Ok(Progress::Continue)
    })
    .unwrap();
    l
}

/// Mean per-agent return of `policy` over 20 fixed episodes of `toy/line` (default characters).
fn eval(policy: &dyn Policy, env: &mut LineWorld) -> f32 {
    let chars = vec![vec![1.0, 0.1]; 2];
    let mut agent = PolicyAgent::new(policy);
    (0..20)
        .map(|k| {
            run_episode(env, 10_000 + k, 25, &chars, &mut agent)
                .unwrap()
                .mean_return()
        })
        .sum::<f32>()
        / 20.0
}

fn random_return(env: &mut LineWorld) -> f32 {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut total = 0.0;
    for k in 0..20u64 {
        env.reset(10_000 + k).unwrap();
        while !env.is_finished() {
            let acts: Vec<Action> = (0..2)
                .map(|_| Action::new(vec![rng.gen_range(-1.0..1.0)], Some(rng.gen_range(0..2))))
                .collect();
            env.step(&acts).unwrap();
            for i in 0..2 {
                total += env.reward_with(i, &[1.0, 0.1]) / 2.0;
            }
        }
    }
    total / 20.0
}

#[test]
fn the_character_variant_learns_toy_line() {
    let mut env = LineWorld::new(2, 25);
    let untrained = {
        let l =
            Tom2cChar::build(env.spec(), Characters::Default, Tom2cConfig::default(), 0).unwrap();
        eval(&l.policy, &mut env)
    };
    let l = trained_line(LINE_FRAMES, 0);
    let trained = eval(&l.policy, &mut env);
    let random = random_return(&mut env);
    let scripted = common::scripted_return(&mut env, &vec![vec![vec![1.0, 0.1]; 2]; 20], 25);
    eprintln!(
        "tom2c (character variant) {LINE_FRAMES} frames, seed 0: {trained:.3} (untrained \
         {untrained:.3}, random {random:.3}, scripted {scripted:.3})"
    );
    assert!(
        common::closes_gap(trained, random, scripted, 0.6) && trained > untrained + 1.0,
        "trained {trained}, untrained {untrained}, random {random}, scripted {scripted}"
    );
}

/// The ring with `horizon` steps (the paper's 21 vehicles on 5 lanes, 300 m).
fn ring(horizon: usize) -> eftb_driving::DrivingEnv {
    let p: eftb_api::Params = [("horizon".to_string(), horizon.to_string())]
        .into_iter()
        .collect();
    eftb_driving::build("driving/ring", &p).unwrap()
}

/// Three groups of seven vehicles at the corners of the ring's character box and its centre.
fn society() -> Vec<Vec<f32>> {
    let groups = [[1.5, 0.1, 0.1], [1.75, 0.3, 0.3], [2.0, 0.5, 0.5]];
    (0..21).map(|i| groups[i * 3 / 21].to_vec()).collect()
}

/// A driver whose acceleration follows its target-speed weight and whose lane changes follow
/// its second weight, both noisy: `u = 2.4 (c_1 - 1.75) + 0.5 e`, a lane change with
/// probability `c_2 / 2` (left or right alike).
fn driver(c: &[f32], _obs: &[f32], rng: &mut ChaCha8Rng) -> (Vec<f32>, Option<u32>) {
    let e: f32 = StandardNormal.sample(rng);
    let u = 2.4 * (c[0] - 1.75) + 0.5 * e;
    let k = if rng.gen::<f32>() < c[1] / 2.0 {
        if rng.gen::<bool>() {
            0
        } else {
            2
        }
    } else {
        1
    };
    (vec![u], Some(k))
}

fn scripted_ring(l: &Tom2cChar, episodes: u64, seed: u64, horizon: usize) -> Vec<EpisodeData> {
    let mut env = ring(horizon);
    let chars = society();
    (0..episodes)
        .map(|e| {
            let rng = ChaCha8Rng::seed_from_u64(seed + e);
            let mut c = Collector::new(&l.policy, rng, l.config.a2c_steps).scripted(driver);
            run_episode(&mut env, seed + e, horizon, &chars, &mut c).unwrap();
            c.data
        })
        .collect()
}

#[test]
fn on_the_ring_the_tom_net_estimates_scripted_drivers_characters_and_gates_both_ways() {
    const HORIZON: usize = 200;
    let env = ring(HORIZON);
    let chars = Characters::Fixed {
        characters: society(),
    };
    let config = Tom2cConfig::default();
    let mut l = Tom2cChar::build(env.spec(), chars, config.clone(), 0).unwrap();
    let train_eps = scripted_ring(&l, 4, 0, HORIZON);
    let test = scripted_ring(&l, 2, 1_000, HORIZON);
    let segments = HORIZON / config.a2c_steps;
    let sensed: Vec<f32> = test
        .iter()
        .flat_map(|d| &d.steps)
        .flat_map(|s| s.gates.iter().zip(&s.inputs.sensed))
        .filter(|(_, j)| **j != eftb_baselines::tom2c::character::NONE)
        .map(|(g, _)| *g)
        .collect();
    let send = sensed.iter().sum::<f32>() / sensed.len() as f32;
    assert!(send > 0.02 && send < 0.98, "send rate {send}");
    let held_out = |l: &Tom2cChar| {
        let eps: Vec<&EpisodeData> = test.iter().collect();
        tom_loss(&l.policy, &l.config, &eps, 0, segments).unwrap().2
    };
    let before = held_out(&l);
    let mut opt: Vec<Adam> = l
        .policy
        .net
        .tom_params_mut()
        .iter()
        .map(|p| Adam::amsgrad(p.len(), config.tom_lr, config.adam_eps))
        .collect();
    let eps: Vec<&EpisodeData> = train_eps.iter().collect();
    let frozen = config.tom_frozen;
    for round in 0..120 {
        let seg0 = (round * frozen) % segments;
        tom_update(&mut l.policy, &mut opt, &config, &eps, seg0, seg0 + frozen).unwrap();
    }
    let after = held_out(&l);
    eprintln!(
        "ring, scripted drivers: character L1 {:.3} before, {:.3} after 120 ToM updates \
         (constant guess {:.3}); send rate {send:.3}",
        before.char_l1, after.char_l1, after.char_l1_mean
    );
    assert!(before.char_l1 > 0.8 * before.char_l1_mean, "{before:?}");
    assert!(after.char_l1 < 0.5 * after.char_l1_mean, "{after:?}");
}

#[test]
fn a_run_is_the_same_on_one_and_two_threads_and_a_loaded_policy_acts_alike() {
    let short = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| trained_line(1_500, 7))
    };
    let (a, b) = (short(1), short(2));
    assert_eq!(a.policy, b.policy);
    let entry = eftb_baselines::registry::find("tom2c").unwrap();
    let loaded = (entry.load_policy)(&a.policy.to_json()).unwrap();
    assert!(loaded.acts_jointly());
    let mut env = ring(50);
    let chars = society();
    // A policy trained on toy/line does not fit the ring; one built for the ring does.
    let l = Tom2cChar::build(env.spec(), Characters::Default, Tom2cConfig::default(), 3).unwrap();
    let loaded_ring = (entry.load_policy)(&l.policy.to_json()).unwrap();
    for s in 0..2u64 {
        let mut pa = PolicyAgent::new(&l.policy);
        let mut pb = PolicyAgent::new(loaded_ring.as_ref());
        let ra = run_episode(&mut env, s, 50, &chars, &mut pa).unwrap();
        let rb = run_episode(&mut env, s, 50, &chars, &mut pb).unwrap();
        assert_eq!(ra.returns, rb.returns);
        assert_eq!(pa.memory, pb.memory);
    }
    let mut line = LineWorld::new(2, 25);
    assert_eq!(eval(&a.policy, &mut line), eval(loaded.as_ref(), &mut line));
    let mut bad = a.policy.to_json();
    bad["net"]["shape"]["pairs"] = serde_json::json!(4);
    let err = (entry.load_policy)(&bad).err().unwrap().to_string();
    assert!(err.contains("ToM2C"), "{err}");
}
