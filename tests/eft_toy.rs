//! The EFT agent on `toy/line`: a briefly trained multi-character policy, character inference
//! (Algorithm 2) recovering held-out characters, and future thinking (Algorithm 3).

use std::sync::OnceLock;

use eftb::eft::infer::{infer_character, l1, InferConfig, Observer};
use eftb::eft::think::{ExactImagination, Method, Society, Thinkers};
use eftb_api::toy::LineWorld;
use eftb_api::Env;
use eftb_baselines::td3::{Td3, Td3Config, Td3Policy};
use eftb_baselines::{CharacterModel, CharacterSpace, Policy, Scratch};

fn space() -> CharacterSpace {
    CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap()
}

/// One policy for the whole file, trained once (about 160 short episodes).
fn policy() -> &'static Td3Policy {
    static P: OnceLock<Td3Policy> = OnceLock::new();
    P.get_or_init(|| {
        let mut env = LineWorld::new(2, 25);
        let cfg = Td3Config {
            learning_starts: 256,
            ..Td3Config::default()
        };
        let mut td3 = Td3::new(env.spec(), space(), cfg, 0).unwrap();
        for ep in 0..160 {
            td3.train_episode(&mut env, ep, 25).unwrap();
        }
        td3.policy.clone()
    })
}

/// Observe agent 1 (true character `c`) for `t` steps from agent 0.
fn observe(c: &[f32], t: usize, noise: f32, seed: u64) -> eftb::eft::infer::Trajectory {
    let p = policy();
    let mut env = LineWorld::new(2, t);
    let mut obs_o = Observer::new(0, noise, seed);
    let chars = [vec![0.6, 0.5], c.to_vec()];
    let mut scratch = Scratch::default();
    let mut o = vec![0.0; 3];
    let mut episode = 0;
    let mut total = 0;
    // Several short resets so the trajectory covers many situations.
    while total < t {
        env.reset(seed * 100 + episode).unwrap();
        episode += 1;
        for _ in 0..25 {
            let acts: Vec<_> = (0..2)
                .map(|i| {
                    env.observe(i, &mut o);
                    p.act(i, &o, &chars[i], None, &mut scratch)
                })
                .collect();
            obs_o.record(&env, &acts);
            env.step(&acts).unwrap();
            total += 1;
            if total >= t {
                break;
            }
        }
    }
    obs_o.trajectories.remove(&1).unwrap()
}

#[test]
fn inference_recovers_held_out_characters() {
    let p = policy();
    let cfg = InferConfig {
        iterations: 500,
        lr: 2e-2,
        restarts: 8,
        ..InferConfig::default()
    };
    let mut start_err = 0.0;
    let mut end_err = 0.0;
    for (k, c) in [[0.35, 1.5], [0.9, 0.3], [0.5, 0.7]].iter().enumerate() {
        let traj = observe(c, 300, 0.0, k as u64 + 1);
        assert_eq!(traj.len(), 300);
        let r = infer_character(p, 1, &traj, &space(), &cfg, || {}).unwrap();
        assert_eq!(r.trace.len(), 500);
        let centre = [0.6, 1.0];
        let mut lik = p
            .likelihood(1, &traj, cfg.sigma, cfg.discrete_weight)
            .unwrap();
        let at_truth = lik.eval(c, &mut [0.0; 2]);
        // The optimiser finds at least as good a fit as the truth.
        assert!(
            r.loglik >= at_truth - 1e-3,
            "{c:?}: {} < {at_truth}",
            r.loglik
        );
        start_err += l1(&centre, c);
        end_err += l1(&r.character, c);
        // The objective climbs.
        assert!(r.trace.last().unwrap().loglik >= r.trace[0].loglik);
        // The last row carries the objective at the returned character (what infer prints).
        assert_eq!(r.trace.last().unwrap().loglik, r.loglik);
        assert!(space().contains(&r.character));
    }
    assert!(
        end_err < 0.05 * start_err,
        "mean L1 after inference {} vs from the centre {}",
        end_err / 3.0,
        start_err / 3.0
    );
}

#[test]
fn inference_gradient_matches_finite_differences() {
    let p = policy();
    let traj = observe(&[0.5, 0.8], 100, 0.0, 9);
    let mut lik = p.likelihood(1, &traj, 0.4, 0.0).unwrap();
    let c = [0.45, 1.1];
    let mut g = [0.0; 2];
    lik.eval(&c, &mut g);
    let mut tmp = [0.0; 2];
    for i in 0..2 {
        let eps = 1e-3;
        let mut a = c;
        a[i] += eps;
        let mut b = c;
        b[i] -= eps;
        let fd = (lik.eval(&a, &mut tmp) - lik.eval(&b, &mut tmp)) / (2.0 * eps);
        assert!(
            (fd - g[i]).abs() < 2e-2 * (1.0 + fd.abs()),
            "{i}: fd {fd} vs {}",
            g[i]
        );
    }
}

#[test]
fn noise_hurts_inference_gracefully() {
    let p = policy();
    let c = [0.8, 0.4];
    let cfg = InferConfig::default();
    let clean = infer_character(p, 1, &observe(&c, 300, 0.0, 3), &space(), &cfg, || {}).unwrap();
    let noisy = infer_character(p, 1, &observe(&c, 300, 0.3, 3), &space(), &cfg, || {}).unwrap();
    assert!(clean.loglik > noisy.loglik, "noise should lower the fit");
}

#[test]
fn inference_refuses_plain_td3_and_empty_trajectories() {
    let mut p = policy().clone();
    let traj = eftb::eft::infer::Trajectory::new(3, 1, true);
    let e = infer_character(&p, 1, &traj, &space(), &InferConfig::default(), || {}).unwrap_err();
    assert!(e.contains("empty trajectory"), "{e}");
    // A policy without character input offers no character model at all.
    p.teams[0].char_dim = 0;
    assert!(p.character_model().is_none());
    let e = infer_character(&p, 1, &traj, &space(), &InferConfig::default(), || {}).unwrap_err();
    assert!(e.contains("no character input"), "{e}");
    let bad = InferConfig {
        iterations: 0,
        ..InferConfig::default()
    };
    assert!(bad.validate().unwrap_err().contains("iterations"));
}

#[test]
fn future_thinking_runs_every_method_deterministically() {
    let p = policy();
    let sp = space();
    let mut env = LineWorld::new(3, 25);
    // A policy for 2-agent observations does not fit 3 agents: use 2.
    let mut env2 = LineWorld::new(2, 25);
    let chars = vec![vec![0.9, 0.2], vec![0.3, 1.8]];
    let mut results = Vec::new();
    for method in [
        Method::Without,
        Method::Fce,
        Method::Oracle,
        Method::Proposed,
    ] {
        for thinkers in [Thinkers::One, Thinkers::All] {
            let soc = Society {
                policy: p,
                characters: chars.clone(),
                thinkers,
                method,
                imagination: &ExactImagination,
                space: &sp,
                infer: InferConfig {
                    iterations: 50,
                    ..InferConfig::default()
                },
                observe_steps: 25,
                noise: 0.0,
                without_policy: None,
            };
            let inferred = (method == Method::Proposed)
                .then(|| soc.infer_characters(&mut env2, 77, || {}).unwrap());
            let a = soc
                .run_episode(&mut env2, 5, 25, inferred.as_ref())
                .unwrap();
            let b = soc
                .run_episode(&mut env2, 5, 25, inferred.as_ref())
                .unwrap();
            assert_eq!(a.returns, b.returns);
            assert_eq!(a.thinking[0], method != Method::Without);
            assert_eq!(
                a.thinking[1],
                method != Method::Without && thinkers == Thinkers::All
            );
            if method == Method::Proposed {
                assert_eq!(
                    a.assumed.len(),
                    2.min(if thinkers == Thinkers::All { 2 } else { 1 })
                );
                assert_eq!(a.unseen, 0);
            }
            results.push(a.returns);
        }
    }
    // Thinking ahead changes what the thinker does on this world (its observation depends on
    // where the others will be): `without` differs from `oracle`.
    assert_ne!(results[0], results[4]);
    let _ = env.reset(0);
}

#[test]
fn without_can_use_a_plain_td3_policy_for_the_focal_agent() {
    let p = policy();
    let sp = space();
    let mut env = LineWorld::new(2, 25);
    let cfg = Td3Config {
        character_input: false,
        ..Td3Config::default()
    };
    let plain = Td3::new(env.spec(), sp.clone(), cfg, 5).unwrap().policy;
    let chars = vec![vec![0.9, 0.2], vec![0.3, 1.8]];
    let run = |wp: Option<&dyn Policy>, env: &mut LineWorld| {
        let soc = Society {
            policy: p,
            characters: chars.clone(),
            thinkers: Thinkers::One,
            method: Method::Without,
            imagination: &ExactImagination,
            space: &sp,
            infer: InferConfig::default(),
            observe_steps: 0,
            noise: 0.0,
            without_policy: wp,
        };
        soc.run_episode(env, 4, 25, None).unwrap().returns
    };
    let shared = run(None, &mut env);
    let own = run(Some(&plain), &mut env);
    // Agent 0 acts with the other policy, so its return changes.
    assert_ne!(shared[0], own[0]);
}
