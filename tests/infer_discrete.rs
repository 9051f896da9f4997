//! Character inference from purely discrete actions (issue 24): the categorical score of the
//! discrete part recovers held-out characters on a discrete toy task and on `mpe/simple_spread`
//! (Discrete(5)), where the paper's penalty, flat inside the observed bins, cannot and is
//! refused.

use eftb::eft::infer::{infer_character, l1, DiscreteKind, InferConfig, Observer, Trajectory};
use eftb_api::toy::LineWorld;
use eftb_api::Env;
use eftb_baselines::td3::{Td3, Td3Config, Td3Policy};
use eftb_baselines::{CharacterSpace, Policy, Scratch};

/// Train the multi-character policy for `episodes` episodes of `steps` steps.
fn train(env: &mut dyn Env, space: &CharacterSpace, episodes: u64, steps: usize) -> Td3Policy {
    let cfg = Td3Config {
        learning_starts: 256,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(env.spec(), space.clone(), cfg, 0).unwrap();
    for ep in 0..episodes {
        td3.train_episode(env, ep, steps).unwrap();
    }
    td3.policy.clone()
}

/// Agent 1's observed behaviour with character `c` (the others at `others`) over `t` steps of
/// episodes of at most `steps` steps, seen by agent 0.
fn observe(
    p: &Td3Policy,
    env: &mut dyn Env,
    c: &[f32],
    others: &[f32],
    t: usize,
    steps: usize,
    seed: u64,
) -> Trajectory {
    let n = env.n_agents();
    let mut seen = Observer::new(0, 0.0, seed);
    let chars: Vec<Vec<f32>> = (0..n)
        .map(|i| if i == 1 { c.to_vec() } else { others.to_vec() })
        .collect();
    let mut scratch = Scratch::default();
    let mut o = Vec::new();
    let (mut total, mut episode) = (0, 0);
    while total < t {
        env.reset(seed * 1000 + episode).unwrap();
        episode += 1;
        for _ in 0..steps {
            let acts: Vec<_> = (0..n)
                .map(|i| {
                    o.resize(env.spec().agents[i].observation.dim(), 0.0);
                    env.observe(i, &mut o);
                    p.act(i, &o, &chars[i], None, &mut scratch)
                })
                .collect();
            seen.record(env, &acts);
            env.step(&acts).unwrap();
            total += 1;
            if total >= t {
                break;
            }
        }
    }
    seen.trajectories.remove(&1).unwrap()
}

/// Infer each held-out character; return the mean L1 from the space's centre and after.
fn recover(
    p: &Td3Policy,
    env: &mut dyn Env,
    space: &CharacterSpace,
    truths: &[[f32; 2]],
    steps: usize,
) -> (f32, f32) {
    let cfg = InferConfig {
        iterations: 400,
        lr: 2e-2,
        ..InferConfig::default()
    };
    let centre = &space.starts()[0];
    let others = centre.clone();
    let (mut from, mut to) = (0.0, 0.0);
    for (k, c) in truths.iter().enumerate() {
        let traj = observe(p, env, c, &others, 300, steps, k as u64 + 1);
        assert!(!traj.has_discrete || traj.cont_dim == 0);
        let r = infer_character(p, 1, &traj, space, &cfg, || {}).unwrap();
        assert!(r.trace.last().unwrap().loglik >= r.trace[0].loglik);
        assert!(r.loglik < 0.0, "a categorical log-likelihood: {}", r.loglik);
        from += l1(centre, c);
        to += l1(&r.character, c);
        // The paper's penalty is refused on these actions, naming the way out.
        let pen = InferConfig {
            discrete: DiscreteKind::Penalty,
            ..cfg.clone()
        };
        let e = infer_character(p, 1, &traj, space, &pen, || {}).unwrap_err();
        assert!(
            e.contains("purely discrete") && e.contains("categorical"),
            "{e}"
        );
    }
    let n = truths.len() as f32;
    (from / n, to / n)
}

#[test]
fn discrete_toy_characters_are_recovered() {
    let space = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap();
    let mut env = LineWorld::discrete(2, 25);
    let p = train(&mut env, &space, 200, 25);
    let (from, to) = recover(
        &p,
        &mut env,
        &space,
        &[[0.35, 1.5], [0.9, 0.3], [0.5, 0.7]],
        25,
    );
    // Five coarse velocities leave a region of characters acting alike: about a third of the
    // starting error remains (0.22-0.24 of 0.72 in L1 at 200-400 training episodes).
    assert!(
        to < 0.4 * from,
        "mean L1 {to} after inference, {from} at the centre"
    );
}

#[test]
fn simple_spread_characters_are_recovered() {
    let params = eftb_api::parse_params::<&str>(&[]).unwrap();
    let mut env = eftb::registry::make("mpe/simple_spread", &params).unwrap();
    assert_eq!(env.spec().agents[0].action.continuous_dim(), 0);
    let space = CharacterSpace::new_box(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap();
    let p = train(env.as_mut(), &space, 300, 25);
    let (from, to) = recover(
        &p,
        env.as_mut(),
        &space,
        &[[0.2, 0.8], [0.8, 0.2], [0.3, 0.7]],
        25,
    );
    // 0.039 against 0.53 at the centre when written.
    assert!(
        to < 0.15 * from,
        "mean L1 {to} after inference, {from} at the centre"
    );
}
