//! Throughput of the driving world on one thread: env-steps/s of the 21-vehicle `ring`
//! (random actions, pre-drawn), with and without every agent's observation, the same for
//! `ring-humans`, and the cost of `fork`.
//!
//! `cargo bench -p eftb-driving --bench throughput`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use eftb_api::conformance::{random_actions, CheckRng};
use eftb_api::{Action, Env, Params};
use std::hint::black_box;

fn env(name: &str) -> eftb_driving::DrivingEnv {
    let mut p = Params::new();
    p.insert("horizon".into(), "10000000".into());
    let mut e = eftb_driving::build(name, &p).expect("scenario builds");
    e.reset(1).expect("reset");
    e
}

fn actions(e: &dyn Env, n: usize) -> Vec<Vec<Action>> {
    let mut rng = CheckRng::new(7);
    (0..n).map(|_| random_actions(e, &mut rng)).collect()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("driving");
    g.throughput(Throughput::Elements(1));
    for name in ["ring", "ring-humans"] {
        let mut e = env(name);
        // Warm the road up so lane changes, refusals and interventions are all in play.
        let warm = actions(&e, 500);
        for a in &warm {
            e.step(a).expect("step");
        }
        let acts = actions(&e, 4096);
        let mut k = 0usize;
        g.bench_function(format!("{name}/step"), |b| {
            b.iter(|| {
                e.step(&acts[k & 4095]).expect("step");
                k += 1;
            })
        });
        let mut obs = vec![0.0f32; 14];
        g.bench_function(format!("{name}/step+observe_all"), |b| {
            b.iter(|| {
                e.step(&acts[k & 4095]).expect("step");
                k += 1;
                for i in 0..e.n_agents() {
                    e.observe(i, &mut obs);
                    black_box(&obs);
                }
            })
        });
        g.bench_function(format!("{name}/fork"), |b| b.iter(|| black_box(e.fork())));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
