//! ToM2C speed: frames per second of the whole training loop on `mpe/simple_spread` (the
//! mapped environment): one iteration collects `n_envs` = 12 episodes of 25 steps (5
//! decisions each), then one A2C update, and every 5th iteration a ToM update on the last 5
//! iterations' episodes. And on `driving/ring` (21 vehicles, 5 lanes, 300 m; the character
//! variant): an iteration of 2 episodes of 60 steps (every step a decision of the society:
//! the ToM step over the sensed pairs, the sender's graph network per vehicle, the actor), then
//! 3 A2C updates (segments of 20 steps) and a ToM update; the per-frame cost of the paper's
//! 3000-step episodes is the same per step.
//!
//! `cargo bench -p eftb-baselines --bench tom2c -- --warm-up-time 1 --measurement-time 5`.
//! Frames per second = frames per iteration / time per iteration.

use criterion::{criterion_group, criterion_main, Criterion};
use eftb_api::{Env, Params};
use eftb_baselines::tom2c::character::Tom2cChar;
use eftb_baselines::tom2c::{Tom2c, Tom2cConfig};
use eftb_baselines::{Characters, Learner, TrainContext};

fn bench_spread(c: &mut Criterion) {
    let mut env = eftb_mpe::make(eftb_mpe::Kind::Spread, &Params::new()).unwrap();
    let mut l = Tom2c::build(env.spec(), Characters::Default, Tom2cConfig::default(), 0).unwrap();
    let ctx = TrainContext {
        seed: 0,
        max_steps: 25,
        characters: Characters::Default,
    };
    let t = std::time::Instant::now();
    let mut frames = 0;
    for _ in 0..5 {
        frames += l.train_iteration(&mut env, &ctx).unwrap().len() * 25;
    }
    eprintln!(
        "mpe/simple_spread: {frames} frames in 5 iterations (one ToM update): {:.0} frames/s",
        frames as f64 / t.elapsed().as_secs_f64()
    );
    c.bench_function("tom2c_iteration_mpe_simple_spread", |b| {
        b.iter(|| l.train_iteration(&mut env, &ctx).unwrap())
    });
}

fn bench_ring(c: &mut Criterion) {
    const HORIZON: usize = 60;
    let p: Params = [("horizon".to_string(), HORIZON.to_string())]
        .into_iter()
        .collect();
    let mut env = eftb_driving::build("driving/ring", &p).unwrap();
    let config = Tom2cConfig {
        n_envs: 2,
        ..Tom2cConfig::default()
    };
    let mut l = Tom2cChar::build(env.spec(), Characters::Default, config, 0).unwrap();
    let ctx = TrainContext {
        seed: 0,
        max_steps: HORIZON,
        characters: Characters::Default,
    };
    let t = std::time::Instant::now();
    let mut frames = 0;
    for _ in 0..3 {
        frames += l.train_iteration(&mut env, &ctx).unwrap().len() * HORIZON;
    }
    eprintln!(
        "driving/ring: {frames} frames in 3 iterations: {:.0} frames/s",
        frames as f64 / t.elapsed().as_secs_f64()
    );
    c.bench_function("tom2c_iteration_driving_ring", |b| {
        b.iter(|| l.train_iteration(&mut env, &ctx).unwrap())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_spread, bench_ring
}
criterion_main!(benches);
