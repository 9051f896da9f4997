//! TD3 update speed with prioritized vs uniform replay: one update (sample 128, both critics,
//! the delayed actor step every second update) of the `eft` learner on `driving/ring`'s shapes,
//! from a buffer holding 100 000 transitions (capacity 100 000: full). Under prioritized replay
//! the update also draws from the sum tree, computes the importance weights and writes back 128
//! priorities.
//!
//! The sampler alone: one batch of 128 slots with their importance weights and the write-back
//! of 128 new priorities, from a sum tree over 3 000 000 filled slots (the `eftm-td3` preset's
//! buffer), beside 128 uniform indices.
//!
//! `cargo bench -p eftb-baselines --bench td3_per -- --warm-up-time 1 --measurement-time 3`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use eftb_api::Params;
use eftb_baselines::per::{PerSettings, Prioritized, ReplayKind};
use eftb_baselines::{CharacterSpace, Td3, Td3Config};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FILL: usize = 100_000;

fn learner(replay: ReplayKind) -> Td3 {
    let env = eftb_driving::build("ring", &Params::new()).unwrap();
    let spec = eftb_api::Env::spec(&env).clone();
    let k = spec.n_components();
    let space = CharacterSpace::new_box(vec![0.0; k], vec![1.0; k]).unwrap();
    let cfg = Td3Config {
        buffer_size: FILL,
        batch_size: 128,
        replay,
        ..Td3Config::default()
    };
    let mut td3 = Td3::new(&spec, space, cfg, 0).unwrap();
    let a = &spec.agents[0];
    let (od, ad) = (
        a.observation.dim(),
        a.action.continuous_dim() + usize::from(a.action.discrete.is_some()),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut v = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect() };
    let buf = td3.buffer_mut(0);
    for _ in 0..FILL {
        let (o, act, comps, next, c) = (v(od), v(ad), v(k), v(od), v(k));
        buf.push(&o, &act, &comps, 0.0, &next, false, &c);
    }
    td3.sync_priorities(0);
    // Warm the priorities up (a spread of TD errors, as in training).
    for _ in 0..200 {
        td3.update(0);
    }
    td3
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("td3_update_batch128_full100k");
    g.throughput(Throughput::Elements(1));
    for (name, replay) in [
        ("uniform", ReplayKind::Uniform),
        ("prioritized", ReplayKind::Prioritized),
    ] {
        let mut td3 = learner(replay);
        g.bench_function(name, |b| b.iter(|| td3.update(0)));
    }
    g.finish();
}

fn sampler(c: &mut Criterion) {
    const SLOTS: usize = 3_000_000;
    const BATCH: usize = 128;
    let mut g = c.benchmark_group("per_sample_batch128_of_3M");
    g.throughput(Throughput::Elements(BATCH as u64));
    let mut tree = Prioritized::new(SLOTS, PerSettings::default());
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for s in 0..SLOTS {
        tree.insert(s);
    }
    // A spread of priorities, as after training.
    let all: Vec<usize> = (0..SLOTS).collect();
    let td: Vec<f32> = (0..SLOTS).map(|_| rng.gen_range(0.0..5.0)).collect();
    tree.update(&all, &td);
    let (mut slots, mut weights) = (Vec::new(), Vec::new());
    let new_td: Vec<f32> = (0..BATCH).map(|_| rng.gen_range(0.0..5.0)).collect();
    g.bench_function("prioritized_sample_and_update", |b| {
        b.iter(|| {
            tree.sample(BATCH, SLOTS, 1000, &mut rng, &mut slots, &mut weights);
            tree.update(&slots, &new_td);
        })
    });
    let mut idx = Vec::with_capacity(BATCH);
    g.bench_function("uniform_indices", |b| {
        b.iter(|| {
            idx.clear();
            idx.extend((0..BATCH).map(|_| rng.gen_range(0..SLOTS)));
            criterion::black_box(&idx);
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench, sampler
}
criterion_main!(benches);
