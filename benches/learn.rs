//! Learning-core speed: TD3 updates at batch 128, inference iterations at T = 1000, and one
//! EFT decision for every agent of a 21-agent society.
//!
//! `cargo bench --bench learn`. Network sizes follow the driving task: 14 observations + 3
//! character inputs, hidden [64, 64], continuous acceleration + one lane-change proto-action.

use criterion::{criterion_group, criterion_main, Criterion};
use eftb::eft::infer::{infer_character, InferConfig, Trajectory};
use eftb::eft::think::{ExactImagination, Method, Society, Thinkers};
use eftb_api::toy::LineWorld;
use eftb_api::{Action, ActionSpace, AgentSpec, BoxSpace, DiscreteSpace, Env, EnvSpec};
use eftb_baselines::td3::{Td3, Td3Config};
use eftb_baselines::{CharacterSpace, Policy, Scratch};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn driving_like_spec() -> EnvSpec {
    let agent = AgentSpec::new(
        "veh_0",
        "vehicle",
        BoxSpace::uniform(14, -1.0, 1.0),
        ActionSpace::hybrid(BoxSpace::uniform(1, -3.0, 3.0), DiscreteSpace::symmetric(1)),
        vec![1.0, 1.0, 1.0],
    );
    EnvSpec::new(
        "bench/driving_like",
        vec![agent; 21],
        ["r1", "r2", "r3"],
        3000,
        0.99,
    )
    .with_fixed_reward("r_fail")
}

fn space() -> CharacterSpace {
    CharacterSpace::new_box(vec![0.0; 3], vec![1.0; 3]).unwrap()
}

/// A driving-sized TD3 learner with `n` random transitions in its buffer of `capacity`.
fn td3_with(n: usize, capacity: usize) -> Td3 {
    let spec = driving_like_spec();
    let config = Td3Config {
        buffer_size: capacity,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(&spec, space(), config, 0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let sp = space();
    for _ in 0..n {
        let o: [f32; 14] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let o2: [f32; 14] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let a = [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)];
        let r = [rng.gen::<f32>(), rng.gen::<f32>(), rng.gen::<f32>()];
        let ch = sp.sample_vec(&mut rng);
        td3.buffer_mut(0).push(&o, &a, &r, 0.0, &o2, false, &ch);
    }
    td3
}

fn bench_td3(c: &mut Criterion) {
    // As `eftb train` runs it: this thread is worker 0 of rayon's pool, so an update's
    // `rayon::join`s start here instead of being handed to a pool thread and waited for.
    let _ = rayon::ThreadPoolBuilder::new()
        .use_current_thread()
        .build_global();
    let mut td3 = td3_with(10_000, Td3Config::default().buffer_size);
    c.bench_function("td3_update_batch128", |b| b.iter(|| td3.update(0)));
    // The paper's full 4e6-transition buffer (600 MB, filled on first use only): sampling
    // reads rows from all of it, as a paper-budget run does after its first 63 episodes.
    let mut full = None;
    c.bench_function("td3_update_batch128_full_4e6", |b| {
        let td3 = full.get_or_insert_with(|| td3_with(4_000_000, 4_000_000));
        b.iter(|| td3.update(0))
    });
}

fn bench_infer(c: &mut Criterion) {
    let spec = driving_like_spec();
    let td3 = Td3::new(&spec, space(), Td3Config::default(), 0).unwrap();
    let policy = td3.policy.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut traj = Trajectory::for_agent(&spec.agents[1]);
    let truth = [0.3, 0.6, 0.9];
    let mut scratch = Scratch::default();
    for _ in 0..1000 {
        let o: Vec<f32> = (0..14).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let a: Action = policy.act(1, &o, &truth, None, &mut scratch);
        traj.push(&o, &a);
    }
    // 100 iterations per sample; criterion reports the time of 100.
    let cfg = InferConfig {
        iterations: 100,
        ..InferConfig::default()
    };
    c.bench_function("infer_100_iterations_T1000", |b| {
        b.iter(|| infer_character(&policy, 1, &traj, &space(), &cfg, || {}).unwrap())
    });
}

fn bench_eft_decision(c: &mut Criterion) {
    // Stand-in world until the driving backend is wired in: toy/line with 21 agents
    // (observation 22), every agent thinking ahead with D exact (21 forks and steps).
    let mut env = LineWorld::new(21, 3000);
    let sp = CharacterSpace::new_box(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap();
    let td3 = Td3::new(env.spec(), sp.clone(), Td3Config::default(), 0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let chars: Vec<Vec<f32>> = (0..21).map(|_| sp.sample_vec(&mut rng)).collect();
    let soc = Society {
        policy: &td3.policy,
        characters: chars,
        thinkers: Thinkers::All,
        method: Method::Oracle,
        imagination: &ExactImagination,
        space: &sp,
        infer: InferConfig::default(),
        observe_steps: 0,
        noise: 0.0,
        without_policy: None,
    };
    env.reset(0).unwrap();
    c.bench_function("eft_decision_21_agents_toy_line_exact", |b| {
        b.iter(|| soc.run_episode(&mut env, 0, 1, None).unwrap())
    });
}

fn bench_eft_decision_driving(c: &mut Criterion) {
    // driving/ring, 21 agents, an untrained multi-character policy (speed does not depend on
    // the weights), every agent thinking ahead once: 21 predictions per visible neighbour set,
    // 21 imagined next observations, 21 decisions, then the real step.
    let params = eftb_api::Params::new();
    let mut env = eftb::registry::make("driving/ring", &params).unwrap();
    let sp = space();
    let td3 = Td3::new(env.spec(), sp.clone(), Td3Config::default(), 0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let chars: Vec<Vec<f32>> = (0..21).map(|_| sp.sample_vec(&mut rng)).collect();
    let kinematic =
        eftb::eft::kinematic::KinematicImagination::for_driving("driving/ring", &params).unwrap();
    for (name, imagination) in [
        (
            "eft_decision_21_agents_driving_exact",
            &ExactImagination as &dyn eftb::eft::think::Imagination,
        ),
        ("eft_decision_21_agents_driving_kinematic", &kinematic),
    ] {
        let soc = Society {
            policy: &td3.policy,
            characters: chars.clone(),
            thinkers: Thinkers::All,
            method: Method::Oracle,
            imagination,
            space: &sp,
            infer: InferConfig::default(),
            observe_steps: 0,
            noise: 0.0,
            without_policy: None,
        };
        c.bench_function(name, |b| {
            b.iter(|| soc.run_episode(env.as_mut(), 0, 1, None).unwrap())
        });
    }
    let soc = Society {
        policy: &td3.policy,
        characters: chars.clone(),
        thinkers: Thinkers::All,
        method: Method::Without,
        imagination: &ExactImagination,
        space: &sp,
        infer: InferConfig::default(),
        observe_steps: 0,
        noise: 0.0,
        without_policy: None,
    };
    c.bench_function("no_thinking_step_21_agents_driving", |b| {
        b.iter(|| soc.run_episode(env.as_mut(), 0, 1, None).unwrap())
    });
}

criterion_group!(
    benches,
    bench_td3,
    bench_infer,
    bench_eft_decision,
    bench_eft_decision_driving
);
criterion_main!(benches);
