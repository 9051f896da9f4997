//! Finite-difference checks of every layer, activation, the input gradient and the MSE loss.

use eftb_baselines::nn::{mse_loss, Activation, Mlp, MlpCache};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Loss = sum(w_r * y_r) for fixed random weights, so dL/dy = w; also the ReLU pattern (which
/// hidden units are active), so a finite difference that crosses a kink can be recognised.
fn weighted_loss_and_pattern(net: &Mlp, x: &[f32], batch: usize, w: &[f32]) -> (f64, Vec<bool>) {
    let mut c = MlpCache::default();
    let y = net.forward(x, batch, &mut c).to_vec();
    let relu_layers = if net.hidden == Activation::Relu {
        net.n_layers()
    } else {
        1
    };
    let pattern = (1..relu_layers)
        .flat_map(|l| {
            c.activations(l)
                .iter()
                .map(|v| *v > 0.0)
                .collect::<Vec<_>>()
        })
        .collect();
    (
        y.iter().zip(w).map(|(a, b)| *a as f64 * *b as f64).sum(),
        pattern,
    )
}

/// Central difference, or `None` when the two sides have different ReLU patterns.
fn central(a: (f64, Vec<bool>), b: (f64, Vec<bool>), eps: f32) -> Option<f64> {
    (a.1 == b.1).then(|| (a.0 - b.0) / (2.0 * eps as f64))
}

/// Central differences with step `eps` against the analytic gradients; the worst relative error
/// must stay below `tol`.
fn check_net_with(
    hidden: Activation,
    output: Activation,
    batch: usize,
    seed: u64,
    eps: f32,
    tol: f64,
) {
    let net = Mlp::new(&[5, 7, 6, 3], hidden, output, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
    let x: Vec<f32> = (0..batch * 5).map(|_| rng.gen_range(-1.5..1.5)).collect();
    let w: Vec<f32> = (0..batch * 3).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut cache = MlpCache::default();
    net.forward(&x, batch, &mut cache);
    let mut grad = vec![0.0; net.n_params()];
    let mut dx = vec![0.0; x.len()];
    net.backward(&mut cache, &w, Some(&mut grad), Some(&mut dx));
    let mut worst = 0.0f64;
    let mut errs = Vec::new();
    let mut skipped = 0usize;
    // parameters
    for (p, &analytic) in grad.iter().enumerate() {
        let mut a = net.clone();
        a.params[p] += eps;
        let mut b = net.clone();
        b.params[p] -= eps;
        let Some(fd) = central(
            weighted_loss_and_pattern(&a, &x, batch, &w),
            weighted_loss_and_pattern(&b, &x, batch, &w),
            eps,
        ) else {
            skipped += 1;
            continue;
        };
        let err = (fd - analytic as f64).abs() / (1.0 + fd.abs());
        worst = worst.max(err);
        errs.push(err);
    }
    // inputs
    for i in 0..x.len() {
        let mut xa = x.clone();
        xa[i] += eps;
        let mut xb = x.clone();
        xb[i] -= eps;
        let Some(fd) = central(
            weighted_loss_and_pattern(&net, &xa, batch, &w),
            weighted_loss_and_pattern(&net, &xb, batch, &w),
            eps,
        ) else {
            skipped += 1;
            continue;
        };
        let err = (fd - dx[i] as f64).abs() / (1.0 + fd.abs());
        worst = worst.max(err);
        errs.push(err);
    }
    // Every difference that does not cross a ReLU kink must match; few may cross one.
    assert!(
        skipped * 10 <= errs.len() + skipped,
        "batch {batch}: {skipped} of {} entries crossed a kink",
        errs.len() + skipped
    );
    assert!(
        worst < tol,
        "{hidden:?}/{output:?} batch {batch}: worst relative error {worst} (tolerance {tol})"
    );
}

/// Smooth (or piecewise-linear) networks: step 2e-3, whose truncation error (tanh's third
/// derivative times eps^2) and f32 rounding stay below 5e-3 relative.
fn check_net(hidden: Activation, output: Activation, batch: usize, seed: u64) {
    check_net_with(hidden, output, batch, seed, 2e-3, 5e-3);
}

#[test]
fn tanh_network_gradients_match_finite_differences() {
    for batch in [1, 4, 9] {
        check_net(Activation::Tanh, Activation::Identity, batch, 1);
        check_net(Activation::Tanh, Activation::Tanh, batch, 2);
    }
}

#[test]
fn relu_network_gradients_match_finite_differences() {
    for batch in [1, 3, 17] {
        check_net(Activation::Relu, Activation::Identity, batch, 3);
        check_net(Activation::Relu, Activation::Tanh, batch, 4);
    }
}

/// An identity network is linear in each single parameter and in each input (the others held
/// fixed), so a central difference of any step has no truncation error: with step 0.5 the only
/// error is f32 rounding of the loss (about 1e-7 relative per evaluation, over a difference of
/// 2 x 0.5; the worst seen is 4e-8), so "exact" is checked to 1e-6, 5000 times tighter than the
/// smooth networks' 5e-3.
#[test]
fn identity_network_gradient_is_exact_linear_map() {
    for (batch, seed) in [(1, 5), (5, 6), (9, 7)] {
        check_net_with(
            Activation::Identity,
            Activation::Identity,
            batch,
            seed,
            0.5,
            1e-6,
        );
    }
}

#[test]
fn gradient_accumulates_across_calls() {
    let net = Mlp::new(&[3, 4, 2], Activation::Tanh, Activation::Identity, 9);
    let x = [0.1, -0.2, 0.3];
    let mut c = MlpCache::default();
    let mut g1 = vec![0.0; net.n_params()];
    net.forward(&x, 1, &mut c);
    net.backward(&mut c, &[1.0, 0.5], Some(&mut g1), None);
    // A zero gradient would make the doubling below trivially true.
    assert!(
        g1.iter().filter(|v| v.abs() > 1e-6).count() > net.n_params() / 2,
        "the first gradient is mostly zero: {g1:?}"
    );
    let mut g2 = g1.clone();
    net.forward(&x, 1, &mut c);
    net.backward(&mut c, &[1.0, 0.5], Some(&mut g2), None);
    for (a, b) in g1.iter().zip(&g2) {
        assert!((2.0 * a - b).abs() < 1e-6);
    }
}

#[test]
fn batched_forward_equals_row_by_row() {
    let net = Mlp::new(&[6, 16, 16, 2], Activation::Relu, Activation::Tanh, 11);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let x: Vec<f32> = (0..40 * 6).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut c = MlpCache::default();
    let yb = net.forward(&x, 40, &mut c).to_vec();
    let mut c1 = MlpCache::default();
    let mut y1 = [0.0; 2];
    for r in 0..40 {
        net.forward1(&x[r * 6..(r + 1) * 6], &mut y1, &mut c1);
        for j in 0..2 {
            assert!((y1[j] - yb[r * 2 + j]).abs() < 1e-5);
        }
    }
}

#[test]
fn mse_gradient_matches_finite_differences() {
    let y = [0.3f32, -1.2, 2.0, 0.0];
    let t = [0.1f32, 0.4, 1.5, -0.7];
    let mut g = [0.0; 4];
    mse_loss(&y, &t, &mut g);
    let eps = 1e-3;
    let mut tmp = [0.0; 4];
    for i in 0..4 {
        let mut a = y;
        a[i] += eps;
        let mut b = y;
        b[i] -= eps;
        let fd = (mse_loss(&a, &t, &mut tmp) - mse_loss(&b, &t, &mut tmp)) / (2.0 * eps);
        assert!((fd - g[i]).abs() < 1e-3, "{i}: fd {fd} vs {}", g[i]);
    }
}

#[test]
fn seeded_init_soft_update_and_save_load() {
    let a = Mlp::new(&[4, 8, 1], Activation::Relu, Activation::Identity, 42);
    let b = Mlp::new(&[4, 8, 1], Activation::Relu, Activation::Identity, 42);
    let c = Mlp::new(&[4, 8, 1], Activation::Relu, Activation::Identity, 43);
    assert_eq!(a, b);
    assert_ne!(a, c);
    let mut t = c.clone();
    t.soft_update(&a, 0.25);
    for ((tv, av), cv) in t.params.iter().zip(&a.params).zip(&c.params) {
        assert!((tv - (0.25 * av + 0.75 * cv)).abs() < 1e-6);
    }
    t.soft_update(&a, 1.0);
    assert!(t
        .params
        .iter()
        .zip(&a.params)
        .all(|(x, y)| (x - y).abs() < 1e-6));
    let json = serde_json::to_string(&a).unwrap();
    let back: Mlp = serde_json::from_str(&json).unwrap();
    assert_eq!(back, a);
    back.validate().unwrap();
    let mut broken = back.clone();
    broken.params.pop();
    assert!(broken.validate().unwrap_err().contains("parameters"));
}

#[test]
fn one_cache_serves_networks_of_different_shapes() {
    let a = Mlp::new(&[3, 8, 2], Activation::Relu, Activation::Tanh, 1);
    let b = Mlp::new(&[5, 8, 2], Activation::Relu, Activation::Tanh, 2);
    let mut shared = MlpCache::default();
    let mut own = MlpCache::default();
    let ya = a.forward(&[0.1, 0.2, 0.3], 1, &mut shared).to_vec();
    let yb = b
        .forward(&[0.1, 0.2, 0.3, 0.4, 0.5], 1, &mut shared)
        .to_vec();
    assert_eq!(
        yb,
        b.forward(&[0.1, 0.2, 0.3, 0.4, 0.5], 1, &mut own).to_vec()
    );
    assert_eq!(ya, a.forward(&[0.1, 0.2, 0.3], 1, &mut shared).to_vec());
}
