//! MADDPG speed: one update at batch 128 (every unit, from one minibatch of joint transitions)
//! and frames per second of the whole training loop (acting, storing, updating every
//! `update_every` frames), on `mpe/simple_spread` (N = 3, discrete) and `driving/ring` (21
//! agents, hybrid), at the default configuration.
//!
//! `cargo bench -p eftb-baselines --bench maddpg -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use eftb_api::{Env, Params};
use eftb_baselines::maddpg::{Maddpg, MaddpgConfig};
use eftb_baselines::runner::Characters;

fn spread() -> Box<dyn Env> {
    Box::new(eftb_mpe::make(eftb_mpe::Kind::Spread, &Params::new()).unwrap())
}

fn ring() -> Box<dyn Env> {
    Box::new(eftb_driving::build("ring", &Params::new()).unwrap())
}

/// A learner whose buffer holds `fill` joint transitions (collected without updates).
fn filled(env: &mut dyn Env, fill: usize, steps: usize, centralised: bool) -> Maddpg {
    let cfg = MaddpgConfig {
        learning_starts: usize::MAX,
        ..MaddpgConfig::default()
    };
    let mut l = Maddpg::new(env.spec(), Characters::Default, cfg, 0, centralised).unwrap();
    let mut ep = 0;
    while l.buffer_len() < fill {
        l.train_episode(env, ep, steps).unwrap();
        ep += 1;
    }
    l.config.learning_starts = MaddpgConfig::default().learning_starts;
    l
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("maddpg");
    for (name, make, steps) in [
        ("simple_spread", spread as fn() -> Box<dyn Env>, 25),
        ("driving_ring", ring as fn() -> Box<dyn Env>, 100),
    ] {
        let mut env = make();
        let mut l = filled(env.as_mut(), 2_000, steps, true);
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("update_batch128/{name}"), |b| b.iter(|| l.update()));
        // Frames per second of training: whole episodes of `steps` frames, updating as it goes.
        g.throughput(Throughput::Elements(steps as u64));
        let mut ep = 1_000;
        g.bench_function(format!("train_frames/{name}"), |b| {
            b.iter(|| {
                ep += 1;
                l.train_episode(env.as_mut(), ep, steps).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
