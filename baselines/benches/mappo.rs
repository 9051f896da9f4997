//! MAPPO speed: one PPO update of a full default batch (32 episodes of `mpe/simple_spread`:
//! 2400 agent steps, 10 epochs x 1 minibatch), and frames per second of the whole training loop
//! (collection + update) on `mpe/simple_spread` and on `driving/ring` (21 agents, hybrid actions;
//! 100-step episodes, 4 per iteration).
//!
//! `cargo bench -p eftb-baselines --bench mappo -- --warm-up-time 1 --measurement-time 3`.
//! Frames per second = frames per iteration / time per iteration (printed once).

use criterion::{criterion_group, criterion_main, Criterion};
use eftb_api::{Env, Params};
use eftb_baselines::mappo::{Mappo, MappoConfig};
use eftb_baselines::{Characters, Learner, TrainContext};

fn build(id: &str) -> Box<dyn Env> {
    let mut all = eftb_mpe::scenarios();
    all.extend(eftb_driving::scenarios());
    all.into_iter()
        .find(|s| s.id == id)
        .expect("scenario")
        .build(&Params::new())
        .expect("builds")
}

fn ctx(steps: usize) -> TrainContext {
    TrainContext {
        seed: 0,
        max_steps: steps,
        characters: Characters::Default,
    }
}

fn bench_update(c: &mut Criterion) {
    let env = build("mpe/simple_spread");
    let mut l = Mappo::build(
        env.spec(),
        Characters::Default,
        MappoConfig::default(),
        true,
        0,
    )
    .unwrap();
    let rollouts = l.collect(&*env, &ctx(25)).unwrap();
    c.bench_function("mappo_update_spread_2400_steps_10_epochs", |b| {
        b.iter(|| l.update(&rollouts).unwrap())
    });
}

fn bench_loop(c: &mut Criterion, id: &str, steps: usize, config: MappoConfig) {
    let mut env = build(id);
    let mut l = Mappo::build(env.spec(), Characters::Default, config, true, 0).unwrap();
    let t = std::time::Instant::now();
    let recs = l.train_iteration(&mut *env, &ctx(steps)).unwrap();
    let frames: usize = recs.len() * steps;
    eprintln!(
        "{id}: {frames} frames per iteration; first iteration {:.0} frames/s",
        frames as f64 / t.elapsed().as_secs_f64()
    );
    c.bench_function(&format!("mappo_iteration_{}", id.replace('/', "_")), |b| {
        b.iter(|| l.train_iteration(&mut *env, &ctx(steps)).unwrap())
    });
}

fn bench_spread(c: &mut Criterion) {
    bench_loop(c, "mpe/simple_spread", 25, MappoConfig::default());
}

fn bench_ring(c: &mut Criterion) {
    let config = MappoConfig {
        n_envs: 4,
        ..MappoConfig::default()
    };
    bench_loop(c, "driving/ring", 100, config);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench_update, bench_spread, bench_ring
}
criterion_main!(benches);
