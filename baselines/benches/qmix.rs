//! QMIX speed: one update at EPyMARL's batch (32 episodes of simple_spread) and at 128
//! transitions on driving/ring (21 agents, the 7 x 3 grid), and frames per second of the
//! whole training loop (acting, replay, updates) on both.
//!
//! `cargo bench -p eftb-baselines --bench qmix -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use eftb_api::Env;
use eftb_baselines::qmix::{BatchUnit, MixerKind, Qmix, QmixConfig};
use eftb_baselines::Characters;

fn spread() -> Box<dyn Env> {
    Box::new(eftb_mpe::make(eftb_mpe::Kind::Spread, &Default::default()).unwrap())
}

fn ring() -> Box<dyn Env> {
    Box::new(eftb_driving::build("ring", &Default::default()).unwrap())
}

/// The driving configuration of the evidence runs: 128 transitions every 25 frames.
fn ring_config() -> QmixConfig {
    QmixConfig {
        batch_unit: BatchUnit::Transitions,
        batch_size: 128,
        update_interval: 25,
        ..QmixConfig::for_mixer(MixerKind::Qmix)
    }
}

/// A learner on `env` that has already run `episodes` episodes of `steps` steps.
fn warmed(env: &mut dyn Env, config: QmixConfig, episodes: u64, steps: usize) -> Qmix {
    let mut l = Qmix::build(env.spec(), Characters::Default, config, 0).unwrap();
    for e in 0..episodes {
        l.train_episode(env, e, steps).unwrap();
    }
    l
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("qmix");
    g.sample_size(10);

    let mut env = spread();
    let mut l = warmed(env.as_mut(), QmixConfig::default(), 40, 25);
    g.bench_function("update/simple_spread/32_episodes", |b| {
        b.iter(|| l.update_all())
    });

    let mut env = ring();
    let mut l = warmed(env.as_mut(), ring_config(), 1, 200);
    g.bench_function("update/ring/128_transitions", |b| b.iter(|| l.update_all()));

    // Whole loop, one episode per iteration, after the buffer holds a batch.
    let mut env = spread();
    let mut l = warmed(env.as_mut(), QmixConfig::default(), 40, 25);
    let mut e = 1000;
    g.throughput(Throughput::Elements(25));
    g.bench_function("train_loop/simple_spread/frames", |b| {
        b.iter(|| {
            e += 1;
            l.train_episode(env.as_mut(), e, 25).unwrap()
        })
    });

    let mut env = ring();
    let mut l = warmed(env.as_mut(), ring_config(), 1, 200);
    g.throughput(Throughput::Elements(200));
    g.bench_function("train_loop/ring/frames", |b| {
        b.iter(|| {
            e += 1;
            l.train_episode(env.as_mut(), e, 200).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
