//! The MLP's matrix products at the driving task's sizes (batch 128; the critic
//! 19 -> 64 -> 64 -> 1, the actor 17 -> 64 -> 64 -> 2), forward and forward + backward, and a
//! forward of one row (acting). A TD3 update is about five critic and two actor passes. And
//! MADDPG's centralised critic on `driving/ring` (189 -> 128 -> 128 -> 1 over 128 joint
//! transitions x 21 agents = 2,688 rows), the products the gemm splits between the cores
//! (compare `RAYON_NUM_THREADS=1`).
//!
//! `cargo bench -p eftb-baselines --bench mlp -- --warm-up-time 1 --measurement-time 3`
//! (`Throughput` is multiply-adds, so criterion prints them per second).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use eftb_baselines::nn::{Activation, Mlp, MlpCache};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn macs(sizes: &[usize], batch: usize) -> u64 {
    sizes.windows(2).map(|w| (w[0] * w[1] * batch) as u64).sum()
}

fn bench_mlp(c: &mut Criterion) {
    let mut g = c.benchmark_group("mlp");
    for (name, sizes, batches) in [
        ("critic", [19usize, 64, 64, 1], &[1usize, 128][..]),
        ("actor", [17, 64, 64, 2], &[1, 128][..]),
        ("maddpg_ring_critic", [189, 128, 128, 1], &[2688][..]),
    ] {
        let net = Mlp::new(&sizes, Activation::Relu, Activation::Identity, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for &batch in batches {
            let x: Vec<f32> = (0..batch * sizes[0])
                .map(|_| rng.gen_range(-1.0..1.0))
                .collect();
            let dout: Vec<f32> = (0..batch * sizes[3])
                .map(|_| rng.gen_range(-1.0..1.0))
                .collect();
            let mut cache = MlpCache::default();
            let mut grad = vec![0.0; net.n_params()];
            let mut dx = vec![0.0; x.len()];
            g.throughput(Throughput::Elements(macs(&sizes, batch)));
            g.bench_function(format!("{name}_forward_batch{batch}"), |b| {
                b.iter(|| net.forward(&x, batch, &mut cache)[0])
            });
            if batch > 1 {
                // The backward pass has two products per layer (dW and dX) against one forward.
                g.throughput(Throughput::Elements(3 * macs(&sizes, batch)));
                g.bench_function(format!("{name}_forward_backward_batch{batch}"), |b| {
                    b.iter(|| {
                        net.forward(&x, batch, &mut cache);
                        net.backward(&mut cache, &dout, Some(&mut grad), Some(&mut dx));
                        grad[0]
                    })
                });
            }
        }
    }
    // One square layer, the bulk of the work: the product's own speed.
    let net = Mlp::new(&[64, 64], Activation::Identity, Activation::Identity, 1);
    let x: Vec<f32> = (0..128 * 64).map(|i| (i % 7) as f32 * 0.1).collect();
    let mut cache = MlpCache::default();
    g.throughput(Throughput::Elements(128 * 64 * 64));
    g.bench_function("layer_64x64_forward_batch128", |b| {
        b.iter(|| net.forward(&x, 128, &mut cache)[0])
    });
    g.finish();
}

criterion_group!(benches, bench_mlp);
criterion_main!(benches);
