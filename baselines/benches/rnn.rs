//! The recurrent layers at EPyMARL's agent size (a 64-unit GRU fed by a 64-unit layer) over a
//! 25-step x 32-episode batch: forward, forward + backward (parameter and input gradients,
//! whole sequences), the same with episode starts and truncation, the LSTM beside it, and one
//! step of 32 rows and of one row (acting). `scripts/bench_rnn_torch.py` times the same in
//! PyTorch.
//!
//! `cargo bench -p eftb-baselines --bench rnn -- --warm-up-time 1 --measurement-time 3`
//! (`Throughput` is multiply-adds, so criterion prints them per second).
//!
//! The times are the process's CPU time (`CLOCK_PROCESS_CPUTIME_ID`), not wall time, so that
//! the other jobs of a shared machine do not count (on the loaded 2-core machine, wall times of
//! the same binary ranged over 1.5 - 9 ms); `RNN_BENCH_WALL=1` measures wall time instead.
//! `scripts/bench_rnn_torch.py` reports both for PyTorch.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use eftb_baselines::rnn::{Cell, Recurrent, SeqCache, SeqGrads, SeqShape, StepScratch};
use eftb_baselines::{Gru, Lstm};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::time::{Duration, Instant};

const T: usize = 25;
const B: usize = 32;
const I: usize = 64;
const H: usize = 64;

/// The process's CPU time (wall time off Linux or with `RNN_BENCH_WALL` set).
fn now() -> Duration {
    #[cfg(target_os = "linux")]
    {
        if std::env::var_os("RNN_BENCH_WALL").is_none() {
            let mut ts = libc::timespec {
                tv_sec: 0,
                tv_nsec: 0,
            };
            // SAFETY: a valid clock id and a valid pointer to a timespec.
            let rc = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
            assert_eq!(rc, 0, "clock_gettime");
            return Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32);
        }
    }
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed()
}

/// `iters` runs of `f`, timed by [`now`].
fn timed<T>(iters: u64, mut f: impl FnMut() -> T) -> Duration {
    let t0 = now();
    for _ in 0..iters {
        std::hint::black_box(f());
    }
    now() - t0
}

fn rand_vec(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect()
}

fn bench_layer<C: Cell>(c: &mut Criterion, name: &str, net: &Recurrent<C>) {
    let mut g = c.benchmark_group("rnn");
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let x = rand_vec(&mut rng, T * B * I);
    let d_out = rand_vec(&mut rng, T * B * H);
    let state0 = vec![0.0; B * net.state_dim()];
    // Episodes of 10 steps, staggered: a start somewhere in most rows.
    let starts: Vec<bool> = (0..T * B)
        .map(|r| (r / B + r % B).is_multiple_of(10))
        .collect();
    let shape = SeqShape::new(T, B);
    let mut cache = SeqCache::default();
    let mut grad = vec![0.0; net.n_params()];
    let mut dx = vec![0.0; x.len()];
    let macs = (T * B * C::GATES * H * (I + H)) as u64;
    g.throughput(Throughput::Elements(macs));
    g.bench_function(format!("{name}_forward_T{T}_B{B}"), |b| {
        b.iter_custom(|n| {
            timed(n, || {
                net.forward_seq(&x, shape, &state0, None, &mut cache)[0]
            })
        })
    });
    // Backward: four products (dW_ih, dx, dW_hh, dh_prev) against the forward's two.
    g.throughput(Throughput::Elements(3 * macs));
    for (label, st, bptt) in [
        ("", None, None),
        ("_starts_bptt10", Some(&starts[..]), Some(10)),
    ] {
        g.bench_function(format!("{name}_forward_backward_T{T}_B{B}{label}"), |b| {
            b.iter_custom(|n| {
                timed(n, || {
                    net.forward_seq(&x, shape, &state0, st, &mut cache);
                    let sink = SeqGrads {
                        params: Some(&mut grad),
                        inputs: Some(&mut dx),
                        state0: None,
                    };
                    net.backward_seq(&mut cache, &d_out, None, bptt, sink)
                        .unwrap();
                    grad[0]
                })
            })
        });
    }
    let mut scratch = StepScratch::default();
    for rows in [B, 1] {
        let mut state = vec![0.0; rows * net.state_dim()];
        g.throughput(Throughput::Elements(macs / (T * B / rows) as u64));
        g.bench_function(format!("{name}_step_batch{rows}"), |b| {
            b.iter_custom(|n| {
                timed(n, || {
                    net.step(&x[..rows * I], rows, &mut state, &mut scratch);
                    state[0]
                })
            })
        });
    }
    g.finish();
}

fn bench_rnn(c: &mut Criterion) {
    bench_layer(c, "gru64", &Gru::new(I, H, 1));
    bench_layer(c, "lstm64", &Lstm::new(I, H, 1));
}

criterion_group!(benches, bench_rnn);
criterion_main!(benches);
