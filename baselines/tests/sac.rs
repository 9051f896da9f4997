//! SAC, ISAC and MASAC: finite-difference checks of every loss piece (the squashed Gaussian's
//! log-probability with its log-det correction, the exact categorical expectation, the
//! temperature loss, the critic and actor losses), learning on `toy/line` (hybrid actions) and
//! `mpe/simple_spread` (discrete), determinism, the save/load round trip and the refusals.

mod common;

use common::{line_random_return, line_return};

use eftb_api::toy::LineWorld;
use eftb_api::Env;
use eftb_baselines::nn::{Activation, Mlp, MlpCache};
use eftb_baselines::runner::Characters;
use eftb_baselines::sac::{
    actor_loss, alpha_loss, critic_loss, expectation_backward, log1m_tanh2, masked_softmax,
    squashed_backward, squashed_sample, ActorBatch, ActorScratch, Sac, SacActor, SacConfig,
    Variant,
};
use eftb_baselines::team::{ActionLayout, InputLayout};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn close(analytic: f64, fd: f64, what: &str) {
    assert!(
        (analytic - fd).abs() < 2e-3 + 2e-2 * fd.abs(),
        "{what}: analytic {analytic} vs finite difference {fd}"
    );
}

#[test]
fn squashed_log_prob_matches_the_naive_formula_and_stays_finite() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..50 {
        let (m, raw, e) = (
            rng.gen_range(-2.0f32..2.0),
            rng.gen_range(-2.0f32..2.0),
            rng.gen_range(-2.0f32..2.0),
        );
        let mut a = [0.0];
        let lp = squashed_sample(&[m], &[raw], &[e], -5.0, 2.0, &mut a);
        // Independently: the Gaussian density of u, minus ln |da/du| = ln(1 - tanh(u)^2).
        let ls = -5.0 + 3.5 * (raw.tanh() as f64 + 1.0);
        let u = m as f64 + ls.exp() * e as f64;
        let gauss = -0.5 * ((u - m as f64) / ls.exp()).powi(2)
            - ls
            - 0.5 * (2.0 * std::f64::consts::PI).ln();
        let naive = gauss - (1.0 - u.tanh().powi(2)).ln();
        assert!((lp as f64 - naive).abs() < 1e-3, "{lp} vs {naive}");
        assert!((a[0] as f64 - u.tanh()).abs() < 1e-6);
    }
    // Where 1 - tanh(u)^2 rounds to 0 in f32 the stable form stays finite: ln(4) - 2|u| asymptotically.
    for u in [12.0f32, -30.0, 80.0] {
        let v = log1m_tanh2(u);
        assert!(
            v.is_finite() && (v - (4.0f32.ln() - 2.0 * u.abs())).abs() < 1e-3,
            "{u}: {v}"
        );
    }
}

#[test]
fn squashed_gaussian_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let d = 3;
    for case in 0..30 {
        let mean: Vec<f32> = (0..d).map(|_| rng.gen_range(-1.5..1.5)).collect();
        let raw: Vec<f32> = (0..d).map(|_| rng.gen_range(-1.5..1.5)).collect();
        let noise: Vec<f32> = (0..d).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let c: Vec<f32> = (0..d).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let dl = rng.gen_range(-1.0f32..1.0);
        // f = c . a + dl * ln pi(a)
        let f = |mean: &[f32], raw: &[f32]| -> f64 {
            let mut a = vec![0.0; d];
            let lp = squashed_sample(mean, raw, &noise, -5.0, 2.0, &mut a);
            a.iter().zip(&c).map(|(a, c)| (a * c) as f64).sum::<f64>() + (dl * lp) as f64
        };
        let mut a = vec![0.0; d];
        squashed_sample(&mean, &raw, &noise, -5.0, 2.0, &mut a);
        let (mut dm, mut dr) = (vec![0.0; d], vec![0.0; d]);
        squashed_backward(&raw, &noise, -5.0, 2.0, &a, &c, dl, &mut dm, &mut dr);
        let eps = 1e-3f32;
        for j in 0..d {
            let (mut up, mut dn) = (mean.clone(), mean.clone());
            up[j] += eps;
            dn[j] -= eps;
            let fd = (f(&up, &raw) - f(&dn, &raw)) / (2.0 * eps as f64);
            close(dm[j] as f64, fd, &format!("case {case} d mean {j}"));
            let (mut up, mut dn) = (raw.clone(), raw.clone());
            up[j] += eps;
            dn[j] -= eps;
            let fd = (f(&mean, &up) - f(&mean, &dn)) / (2.0 * eps as f64);
            close(dr[j] as f64, fd, &format!("case {case} d raw log-std {j}"));
        }
    }
}

#[test]
fn categorical_expectation_gradient_matches_finite_differences_and_respects_masks() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for case in 0..30 {
        let n = 2 + case % 4;
        let logits: Vec<f32> = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let q: Vec<f32> = (0..n).map(|_| rng.gen_range(-3.0..3.0)).collect();
        let alpha = rng.gen_range(0.05f32..1.0);
        let mask: Vec<bool> = (0..n).map(|k| case % 3 != 0 || k != 1).collect();
        // f = sum_k p_k (alpha ln p_k - q_k), the discrete actor loss of one row
        let f = |l: &[f32]| -> f64 {
            let (mut p, mut lp) = (vec![0.0; n], vec![0.0; n]);
            masked_softmax(l, &mask, &mut p, &mut lp);
            (0..n)
                .filter(|&k| p[k] > 0.0)
                .map(|k| (p[k] * (alpha * lp[k] - q[k])) as f64)
                .sum()
        };
        let (mut p, mut lp) = (vec![0.0; n], vec![0.0; n]);
        masked_softmax(&logits, &mask, &mut p, &mut lp);
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let g: Vec<f32> = (0..n).map(|k| alpha * lp[k] - q[k]).collect();
        let mut d = vec![0.0; n];
        expectation_backward(&p, &g, &mut d);
        let eps = 1e-3f32;
        for j in 0..n {
            let (mut up, mut dn) = (logits.clone(), logits.clone());
            up[j] += eps;
            dn[j] -= eps;
            let fd = (f(&up) - f(&dn)) / (2.0 * eps as f64);
            close(d[j] as f64, fd, &format!("case {case} logit {j}"));
            if !mask[j] {
                assert_eq!((p[j], d[j]), (0.0, 0.0), "a masked choice has no mass");
            }
        }
    }
}

#[test]
fn temperature_loss_gradient_and_direction() {
    for (la, x, target) in [
        (0.3f32, -1.2f32, 0.5f32),
        (-2.0, 0.7, -1.0),
        (1.0, -0.1, 0.32),
    ] {
        let (_, g) = alpha_loss(la, x, target);
        let eps = 1e-3;
        let fd = (alpha_loss(la + eps, x, target).0 - alpha_loss(la - eps, x, target).0) as f64
            / (2.0 * eps as f64);
        close(g as f64, fd, "d log alpha");
    }
    // An entropy above its target (-x > target) pushes the temperature down (a descent step on
    // log alpha goes against a positive gradient), and one below pushes it up.
    assert!(alpha_loss(0.0, -2.0, 1.0).1 > 0.0);
    assert!(alpha_loss(0.0, -0.5, 1.0).1 < 0.0);
}

/// `(loss, relu pattern)` of a closure over networks, so differences across kinks are skipped.
fn relu_pattern(nets: &[&Mlp], xs: &[&[f32]], rows: usize) -> Vec<bool> {
    let mut out = Vec::new();
    for (net, x) in nets.iter().zip(xs) {
        let mut c = MlpCache::default();
        net.forward(x, rows, &mut c);
        for l in 1..net.n_layers() {
            out.extend(c.activations(l).iter().map(|v| *v > 0.0));
        }
    }
    out
}

#[test]
fn critic_loss_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (rows, din, nq) = (6, 5, 3);
    let net = Mlp::new(&[din, 8, 8, nq], Activation::Relu, Activation::Identity, 9);
    let x: Vec<f32> = (0..rows * din).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let choice: Vec<usize> = (0..rows).map(|r| r % nq).collect();
    let y: Vec<f32> = (0..rows).map(|_| rng.gen_range(-2.0..2.0)).collect();
    let w: Vec<f32> = (0..rows).map(|r| if r == 2 { 0.0 } else { 1.0 }).collect();
    let mut grad = vec![0.0; net.n_params()];
    let mut cache = MlpCache::default();
    critic_loss(&net, &x, rows, &choice, &y, &w, &mut cache, &mut grad);
    let eps = 1e-3f32;
    let (mut checked, mut nonzero) = (0, 0);
    for (p, &gp) in grad.iter().enumerate() {
        let (mut up, mut dn) = (net.clone(), net.clone());
        up.params[p] += eps;
        dn.params[p] -= eps;
        if relu_pattern(&[&up], &[&x], rows) != relu_pattern(&[&dn], &[&x], rows) {
            continue;
        }
        let mut g = vec![0.0; net.n_params()];
        let lu = critic_loss(&up, &x, rows, &choice, &y, &w, &mut cache, &mut g).0;
        let ld = critic_loss(&dn, &x, rows, &choice, &y, &w, &mut cache, &mut g).0;
        let fd = (lu - ld) as f64 / (2.0 * eps as f64);
        close(gp as f64, fd, &format!("critic param {p}"));
        checked += 1;
        nonzero += usize::from(gp != 0.0);
    }
    assert!(
        checked > net.n_params() / 2 && nonzero > 10,
        "{checked} {nonzero}"
    );
}

/// A hybrid actor (2 continuous dims, 3 choices) and twin critics over `[x, a^c]`.
fn actor_fixture(cd: usize, nc: usize) -> (SacActor, [Mlp; 2]) {
    use eftb_api::{BoxSpace, DiscreteSpace};
    let od = 4;
    let actor = SacActor {
        actor: Mlp::new(
            &[od, 8, 2 * cd + nc],
            Activation::Relu,
            Activation::Identity,
            5,
        ),
        input: InputLayout {
            obs_dim: od,
            id_dim: 0,
        },
        action: ActionLayout {
            continuous: (cd > 0).then(|| BoxSpace::uniform(cd, -1.0, 1.0)),
            discrete: (nc > 0).then(|| DiscreteSpace::new(nc as u32)),
        },
        log_std_min: -5.0,
        log_std_max: 2.0,
    };
    let q = |s| {
        Mlp::new(
            &[3 + cd, 8, nc.max(1)],
            Activation::Tanh,
            Activation::Identity,
            s,
        )
    };
    (actor, [q(6), q(7)])
}

fn check_actor_gradient(cd: usize, nc: usize) {
    let (actor, critics) = actor_fixture(cd, nc);
    let mut rng = ChaCha8Rng::seed_from_u64(8 + cd as u64 * 10 + nc as u64);
    let rows = 5;
    let x: Vec<f32> = (0..rows * 4).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let q_in: Vec<f32> = (0..rows * (3 + cd))
        .map(|_| rng.gen_range(-1.0..1.0))
        .collect();
    let slot = vec![3; rows];
    let noise: Vec<f32> = (0..rows * cd).map(|_| rng.gen_range(-1.5..1.5)).collect();
    let masks: Vec<bool> = (0..rows * nc).map(|k| k % nc != 1 || k < nc).collect();
    let w: Vec<f32> = (0..rows).map(|r| if r == 3 { 0.0 } else { 1.0 }).collect();
    let batch = ActorBatch {
        x: &x,
        rows,
        q_in: &q_in,
        slot: &slot,
        noise: &noise,
        masks: &masks,
        w: &w,
        alpha_c: 0.3,
        alpha_d: 0.2,
    };
    let mut ws = ActorScratch::default();
    let mut grad = vec![0.0; actor.actor.n_params()];
    let st = actor_loss(&actor, &critics, &batch, &mut ws, &mut grad);
    assert!(st.loss.is_finite());
    let eps = 1e-3f32;
    let (mut checked, mut nonzero) = (0, 0);
    let mut g = vec![0.0; grad.len()];
    for (p, &gp) in grad.iter().enumerate() {
        let (mut up, mut dn) = (actor.clone(), actor.clone());
        up.actor.params[p] += eps;
        dn.actor.params[p] -= eps;
        if relu_pattern(&[&up.actor], &[&x], rows) != relu_pattern(&[&dn.actor], &[&x], rows) {
            continue;
        }
        let lu = actor_loss(&up, &critics, &batch, &mut ws, &mut g).loss;
        let ld = actor_loss(&dn, &critics, &batch, &mut ws, &mut g).loss;
        let fd = (lu - ld) as f64 / (2.0 * eps as f64);
        close(gp as f64, fd, &format!("cd {cd} nc {nc} actor param {p}"));
        checked += 1;
        nonzero += usize::from(gp.abs() > 1e-4);
    }
    assert!(
        checked > grad.len() / 2 && nonzero > 10,
        "{checked} {nonzero}"
    );
}

#[test]
fn actor_loss_gradient_matches_finite_differences_for_every_action_kind() {
    check_actor_gradient(2, 3); // hybrid
    check_actor_gradient(2, 0); // continuous
    check_actor_gradient(0, 4); // discrete
}

fn small() -> SacConfig {
    SacConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        learning_starts: 256,
        update_every: 1,
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        ..SacConfig::default()
    }
}

/// The share of the gap from random actions to the scripted policy a trained policy must close.
const GAP: f32 = 0.6;

fn learns_toy(variant: Variant, episodes: u64) {
    for seed in 0..2 {
        let mut env = LineWorld::new(2, 25);
        let mut l = Sac::new(env.spec(), Characters::Default, small(), seed, variant).unwrap();
        let untrained = line_return(&l.policy, &mut env);
        let random = line_random_return(&mut env);
        for ep in 0..episodes {
            let r = l.train_episode(&mut env, ep, 25).unwrap();
            assert!(r.extra.iter().all(|(_, v)| v.is_none_or(f32::is_finite)));
        }
        let trained = line_return(&l.policy, &mut env);
        let scripted = common::scripted_return(&mut env, &vec![vec![vec![1.0, 0.1]; 2]; 20], 25);
        assert!(
            common::closes_gap(trained, random, scripted, GAP) && trained > untrained + 1.0,
            "{variant:?} seed {seed}: trained {trained}, untrained {untrained}, random {random}, scripted {scripted}"
        );
    }
}

#[test]
fn sac_beats_untrained_and_random_on_toy_line() {
    learns_toy(Variant::Sac, 60);
}

#[test]
fn isac_beats_untrained_and_random_on_toy_line() {
    learns_toy(Variant::Isac, 60);
}

#[test]
fn masac_beats_untrained_and_random_on_toy_line() {
    learns_toy(Variant::Masac, 60);
}

/// 800 episodes (20,000 frames, 4,751 updates) of simple_spread at the defaults but for the
/// initial temperature, 0.05 instead of 1 (from 1, the temperature's Adam steps of 3e-4 per
/// update leave the policy close to uniform for the first ~20,000 frames: seed 0 then scores the
/// null action's return): the deterministic policy beats the null action and its untrained self
/// by a real margin. (Through `eftb train` / `eftb eval` over 100 episodes, masac seed 0 with
/// `alpha_init=0.05` at 20,000 frames: -20.7 +- 1.1; at the defaults and 300,000 frames: -15.8 +-
/// 0.9, against the null action's -24.2; results/sac/README.md.)
fn learns_spread(algo: &str) {
    let overrides = [("alpha_init", serde_json::json!(0.05))];
    let (trained, untrained, null, _) = common::spread::learns(algo, &overrides, 0, 800);
    eprintln!("{algo}: trained {trained:.2}, untrained {untrained:.2}, null {null:.2}");
    assert!(
        trained > untrained.max(null) + 1.0,
        "{algo}: trained {trained}, untrained {untrained}, null {null}"
    );
}

#[test]
fn masac_learns_simple_spread() {
    learns_spread("masac");
}

#[test]
fn sac_learns_simple_spread() {
    learns_spread("sac");
}

#[test]
fn a_run_is_the_same_on_one_and_two_threads_and_resumes_from_its_state() {
    use eftb_baselines::state::{verify, StateReader, StateWriter};
    use eftb_baselines::Learner;
    let run = |threads: usize, episodes: u64, from: Option<&[u8]>| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut env = common::spread::spread();
            let cfg = SacConfig {
                learning_starts: 50,
                batch_size: 32,
                hidden: vec![32, 32],
                ..SacConfig::default()
            };
            let mut l = Sac::new(env.spec(), Characters::Default, cfg, 3, Variant::Masac).unwrap();
            if let Some(bytes) = from {
                let mut r = bytes;
                let len = verify(&mut r).unwrap();
                let mut r = bytes;
                l.load_state(&mut StateReader::new(&mut r, len)).unwrap();
            }
            for ep in l.episodes() as u64..episodes {
                l.train_episode(&mut env, ep, 25).unwrap();
            }
            let mut bytes = Vec::new();
            let mut w = StateWriter::new(&mut bytes);
            l.save_state(&mut w).unwrap();
            w.finish().unwrap();
            (serde_json::to_string(&l.policy).unwrap(), bytes)
        })
    };
    let (one, state_one) = run(1, 8, None);
    let (two, state_two) = run(2, 8, None);
    assert!(
        one == two && state_one == state_two,
        "1 and 2 threads differ"
    );
    let (_, half) = run(1, 4, None);
    let (resumed, state_resumed) = run(1, 8, Some(&half));
    assert!(
        resumed == one && state_resumed == state_one,
        "a run resumed from its state at episode 4 differs from the whole run"
    );
}
