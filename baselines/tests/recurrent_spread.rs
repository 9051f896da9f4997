//! MAPPO's and IPPO's recurrent variant (`agent = "rnn"`, every other key at its default) learns
//! `mpe/simple_spread`: after 800 training episodes (20,000 frames; IPPO, whose local critics
//! learn more slowly, 1,200 episodes) its deterministic policy
//! beats both its untrained self and the null action by a real margin on 20 evaluation episodes
//! (seeds not trained on). One training seed per learner; the memory task (`recurrent_ppo.rs`)
//! has three.
//!
//! QMIX, VDN and IQL with the GRU agent are not here: at a test's budget they do not clear the
//! null action on this task (600 episodes with a 5,000-frame epsilon schedule, lr 1e-3, batch
//! 16 and target updates every 50: -24.9, -25.0, -24.1 against the null action's -23.6). Their
//! learning tests are the memory task's (`recurrent.rs`, three seeds each); on simple_spread
//! they are measured at 300k frames against their MLP agents (`results/rnn/README.md`).

use eftb_api::Env;
use eftb_baselines::runner::{run_episode, PolicyAgent};
use eftb_baselines::{registry, Characters, LearnerSetup, Policy, TrainContext};

const STEPS: usize = 25;

fn spread() -> eftb_mpe::MpeEnv {
    eftb_mpe::make(eftb_mpe::Kind::Spread, &Default::default()).unwrap()
}

fn chars(env: &dyn Env) -> Vec<Vec<f32>> {
    let spec = env.spec();
    spec.agents
        .iter()
        .map(|a| a.default_character.clone())
        .collect()
}

/// Mean return per agent of `policy` (deterministic) over 20 evaluation episodes.
fn evaluate(policy: &dyn Policy, env: &mut dyn Env) -> f32 {
    let c = chars(env);
    let mut agent = PolicyAgent::new(policy);
    (0..20u64)
        .map(|s| {
            run_episode(env, 1_000_000 + s, STEPS, &c, &mut agent)
                .unwrap()
                .mean_return()
        })
        .sum::<f32>()
        / 20.0
}

/// The null action's mean return on the same 20 episodes.
fn null(env: &mut dyn Env) -> f32 {
    let c = chars(env);
    let mut total = 0.0;
    for s in 0..20u64 {
        let mut agent = eftb_baselines::runner::ActWith(
            |v: &eftb_baselines::runner::StepView, acts: &mut [eftb_api::Action]| {
                for (i, a) in acts.iter_mut().enumerate() {
                    *a = v.env.null_action(i);
                }
                Ok(())
            },
        );
        total += run_episode(env, 1_000_000 + s, STEPS, &c, &mut agent)
            .unwrap()
            .mean_return();
    }
    total / 20.0
}

fn learns(algo: &str, budget: usize) -> (f32, f32, f32) {
    let mut env = spread();
    let entry = registry::find(algo).unwrap();
    let mut config = (entry.default_config)();
    config["agent"] = "rnn".into();
    let setup = LearnerSetup {
        config: (entry.check_config)(&config).unwrap(),
        seed: 1,
        characters: Characters::Default,
        space: None,
    };
    let mut learner = (entry.new)(env.spec(), &setup).unwrap();
    assert!(learner.policy().is_recurrent(), "{algo}");
    let untrained = evaluate(learner.policy().as_ref(), &mut env);
    let ctx = TrainContext {
        seed: 1,
        max_steps: STEPS,
        characters: Characters::Default,
    };
    let mut episodes = 0;
    while episodes < budget {
        episodes += learner.train_iteration(&mut env, &ctx).unwrap().len();
    }
    let trained = evaluate(learner.policy().as_ref(), &mut env);
    (trained, untrained, null(&mut env))
}

#[test]
fn the_recurrent_ppo_variants_learn_simple_spread() {
    std::thread::scope(|s| {
        let runs: Vec<_> = [("mappo", 800), ("ippo", 1200)]
            .into_iter()
            .map(|(algo, budget)| s.spawn(move || (algo, learns(algo, budget))))
            .collect();
        let results: Vec<_> = runs.into_iter().map(|h| h.join().unwrap()).collect();
        for (algo, (trained, untrained, null)) in &results {
            eprintln!("{algo} rnn: trained {trained:.2}, untrained {untrained:.2}, null {null:.2}");
        }
        for (algo, (trained, untrained, null)) in results {
            assert!(
                trained > untrained.max(null) + 2.0,
                "{algo} rnn: trained {trained}, untrained {untrained}, null {null}"
            );
        }
    });
}
