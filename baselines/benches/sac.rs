//! SAC / MASAC speed: one update at batch 128 (every unit's twin critics, actor and
//! temperatures, from one minibatch of joint transitions) and frames per second of the whole
//! training loop (acting, storing, updating every `update_every` frames), on `mpe/simple_spread`
//! (N = 3, discrete), at the default configuration.
//!
//! `cargo bench -p eftb-baselines --bench sac -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use eftb_api::{Env, Params};
use eftb_baselines::runner::Characters;
use eftb_baselines::sac::{Sac, SacConfig, Variant};

/// A learner whose buffer holds `fill` joint transitions (collected without updates).
fn filled(env: &mut dyn Env, fill: usize, steps: usize, variant: Variant) -> Sac {
    let cfg = SacConfig {
        learning_starts: usize::MAX,
        ..SacConfig::default()
    };
    let mut l = Sac::new(env.spec(), Characters::Default, cfg, 0, variant).unwrap();
    let mut ep = 0;
    while l.buffer_len() < fill {
        l.train_episode(env, ep, steps).unwrap();
        ep += 1;
    }
    l.config.learning_starts = SacConfig::default().learning_starts;
    l
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("sac");
    let steps = 25;
    for variant in [Variant::Masac, Variant::Sac] {
        let name = variant.name();
        let mut env = eftb_mpe::make(eftb_mpe::Kind::Spread, &Params::new()).unwrap();
        let mut l = filled(&mut env, 2_000, steps, variant);
        g.throughput(Throughput::Elements(1));
        g.bench_function(format!("update_batch128/{name}/simple_spread"), |b| {
            b.iter(|| l.update())
        });
        // Frames per second of training: whole episodes of 25 frames, updating as it goes.
        g.throughput(Throughput::Elements(steps as u64));
        let mut ep = 1_000;
        g.bench_function(format!("train_frames/{name}/simple_spread"), |b| {
            b.iter(|| {
                ep += 1;
                l.train_episode(&mut env, ep, steps).unwrap()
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
