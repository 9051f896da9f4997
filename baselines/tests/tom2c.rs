//! ToM2C (issue 27) on `mpe/simple_spread`, its target-oriented mapping (landmarks as
//! targets): it learns (beside the null action and its untrained self) and its gates both send
//! and withhold; its ToM net, trained by its own loss on agents whose landmark is fixed per
//! episode and shows only through their motion, names each other agent's landmark far better
//! than chance; a run is the same on one and two threads, and a loaded policy acts as the
//! trained one. Fixed seeds.

mod common;

use common::spread::{evaluate, null, spread, STEPS};
use eftb_api::Env;
use eftb_baselines::learner::{train, Budget, Progress, TrainContext};
use eftb_baselines::runner::{run_episode, PolicyAgent};
use eftb_baselines::tom2c::{tom_loss, EpisodeData, Tom2c, Tom2cConfig};
use eftb_baselines::{Characters, Policy};

/// Training frames of the learning test.
const FRAMES: usize = 90_000;
/// ToM updates of the learning test's scripted part.
const TOM_ROUNDS: u64 = 600;

fn ctx(seed: u64) -> TrainContext {
    TrainContext {
        seed,
        max_steps: STEPS,
        characters: Characters::Default,
    }
}

fn trained(frames: usize, seed: u64) -> Tom2c {
    let mut env = spread();
    let mut l = Tom2c::build(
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
    train(&mut l, &mut env, &ctx(seed), budget, &mut |_, _| {
        Ok(Progress::Continue)
    })
    .unwrap();
    l
}

/// Share of sensed pairs whose gate was open over the decisions of `data`.
fn send_rate(data: &[EpisodeData]) -> f32 {
    let (mut open, mut pairs) = (0.0f32, 0usize);
    for d in data.iter().flat_map(|e| &e.decisions) {
        for (g, v) in d.gates.iter().zip(&d.inputs.visible) {
            if *v {
                open += g;
                pairs += 1;
            }
        }
    }
    open / pairs as f32
}

#[test]
fn tom2c_learns_simple_spread_sends_selectively_and_infers_the_others_landmarks() {
    let mut env = spread();
    let untrained = {
        let l = Tom2c::build(env.spec(), Characters::Default, Tom2cConfig::default(), 0).unwrap();
        evaluate(&l.policy, &mut env)
    };
    let mut l = trained(FRAMES, 0);
    let ret = evaluate(&l.policy, &mut env);
    let null = null(&mut env);
    let batch = l.collect(&spread(), &ctx(99)).unwrap();
    let data: Vec<EpisodeData> = batch.into_iter().map(|(_, d)| d).collect();
    let send = send_rate(&data);
    eprintln!(
        "tom2c {FRAMES} frames, seed 0: return {ret:.2} (untrained {untrained:.2}, null \
         {null:.2}); send rate {send:.3}"
    );
    assert!(ret > untrained.max(null) + 1.0, "{ret} {untrained} {null}");
    // The sender decides per receiver: both open and closed gates occur.
    assert!(send > 0.02 && send < 0.98, "{send}");

    // The ToM net on agents whose landmark is fixed per episode and shows only through their
    // motion, with the perception the RL loss trained (the ToM heads read it as a constant:
    // untrained, it gives every landmark nearly the same features, `model.py:868`).
    let test = scripted(&l.policy, 60, 1_000_000);
    let accuracy = |l: &Tom2c| {
        let eps: Vec<&EpisodeData> = test.iter().collect();
        tom_loss(&l.policy.net, &l.config, &eps).2.accuracy
    };
    let before = accuracy(&l);
    for round in 0..TOM_ROUNDS {
        let batch = scripted(&l.policy, 12, round);
        let eps: Vec<&EpisodeData> = batch.iter().collect();
        let st = l.tom_update_on(&eps);
        if round % 200 == 0 {
            eprintln!("ToM round {round}: {st:?}");
        }
    }
    let after = accuracy(&l);
    // Chance is 1/3 and the landmark index is uniform over episodes (no constant guess does
    // better); the first decision has seen no motion yet.
    eprintln!(
        "ToM accuracy on held-out scripted episodes: {before:.3} before, {after:.3} after \
         {TOM_ROUNDS} updates (chance 0.333)"
    );
    assert!(after > 0.5 && after > before + 0.1, "{before} -> {after}");
}

/// Episodes in which agent `j` goes to landmark `(j + shift) % 3` for a shift drawn per episode
/// (the scripted executor drives it), recorded as the learner records its own: each agent's
/// target shows only through its motion (the pair input's change of relative position).
fn scripted(
    policy: &eftb_baselines::tom2c::Tom2cPolicy,
    episodes: u64,
    seed: u64,
) -> Vec<EpisodeData> {
    use eftb_baselines::runner::{EpisodeAgent, StepView};
    use eftb_baselines::tom2c::{DecideBufs, Decision};
    struct Scripted<'a> {
        policy: &'a eftb_baselines::tom2c::Tom2cPolicy,
        shift: usize,
        states: Vec<Vec<f32>>,
        bufs: DecideBufs,
        data: EpisodeData,
    }
    impl EpisodeAgent for Scripted<'_> {
        fn act(
            &mut self,
            view: &StepView,
            actions: &mut [eftb_api::Action],
        ) -> Result<(), eftb_api::EnvError> {
            let p = self.policy;
            let n = p.agents();
            if p.decides_now(&self.states[0]) {
                let mut visible = Vec::new();
                p.sensing(view.env, &mut visible);
                let agents: Vec<usize> = (0..n).collect();
                let obs: Vec<&[f32]> = view.obs.iter().map(|o| o.as_slice()).collect();
                let mut rows: Vec<&mut [f32]> =
                    self.states.iter_mut().map(|s| s.as_mut_slice()).collect();
                let mut d = Decision::default();
                p.decide(
                    &agents,
                    &obs,
                    &visible,
                    &mut rows,
                    None,
                    true,
                    &mut self.bufs,
                    &mut d,
                );
                let len = p.state_len();
                for j in 0..n {
                    d.targets[j] = (j + self.shift) % n;
                    self.states[j][len - 2] = d.targets[j] as f32;
                }
                self.data.decisions.push(d);
                self.data.rewards.push(0.0);
            }
            for (i, a) in actions.iter_mut().enumerate() {
                *a = p.execute(&view.obs[i], &mut self.states[i]);
            }
            Ok(())
        }
    }
    let mut env = spread();
    let chars: Vec<Vec<f32>> = env
        .spec()
        .agents
        .iter()
        .map(|s| s.default_character.clone())
        .collect();
    (0..episodes)
        .map(|e| {
            let mut agent = Scripted {
                policy,
                shift: (eftb_api::seed::derive(seed, e) % 3) as usize,
                states: vec![vec![0.0; policy.state_len()]; policy.agents()],
                bufs: DecideBufs::default(),
                data: EpisodeData::default(),
            };
            run_episode(
                &mut env,
                eftb_api::seed::derive(seed, e),
                STEPS,
                &chars,
                &mut agent,
            )
            .unwrap();
            agent.data
        })
        .collect()
}

#[test]
fn a_run_is_the_same_on_one_and_two_threads_and_a_loaded_policy_acts_alike() {
    let short = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| trained(3_000, 7))
    };
    let (a, b) = (short(1), short(2));
    assert_eq!(a.policy, b.policy);
    let entry = eftb_baselines::registry::find("tom2c").unwrap();
    let loaded = (entry.load_policy)(&a.policy.to_json()).unwrap();
    assert!(loaded.acts_jointly());
    let mut env = spread();
    let chars: Vec<Vec<f32>> = env
        .spec()
        .agents
        .iter()
        .map(|s| s.default_character.clone())
        .collect();
    for s in 0..10u64 {
        let mut pa = PolicyAgent::new(&a.policy);
        let mut pb = PolicyAgent::new(loaded.as_ref());
        let ra = run_episode(&mut env, s, STEPS, &chars, &mut pa).unwrap();
        let rb = run_episode(&mut env, s, STEPS, &chars, &mut pb).unwrap();
        assert_eq!(ra.returns, rb.returns);
        assert_eq!(pa.memory, pb.memory);
    }
    // A network that does not fit its agents is refused.
    let mut bad = a.policy.to_json();
    bad["net"]["agents"] = serde_json::json!(4);
    let err = (entry.load_policy)(&bad).err().unwrap().to_string();
    assert!(err.contains("ToM2C"), "{err}");
}
