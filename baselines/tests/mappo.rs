//! MAPPO / IPPO: GAE by hand (truncation vs termination), the product distribution against
//! closed forms and finite differences, learning on `toy/line` (hybrid actions) against random
//! and the untrained policy, bit-identical runs on 1 and 2 threads, and bad input.

mod common;

use eftb_api::toy::LineWorld;
use eftb_api::{Action, Env};
use eftb_baselines::mappo::{backprop, entropy, gae, log_prob, Mappo, MappoConfig, PpoActor};
use eftb_baselines::runner::{run_episode, ActWith, PolicyAgent};
use eftb_baselines::{
    registry, Activation, Characters, Learner, LearnerError, Mlp, Policy, TrainContext,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

#[test]
fn gae_matches_a_hand_computed_case() {
    // r = [1, 2], V = [0.5, 1.0], V(last obs) = 3, gamma 0.9, lambda 0.8.
    let (adv, ret) = gae(&[1.0, 2.0], &[0.5, 1.0], 3.0, false, 0.9, 0.8);
    // Truncated: delta_1 = 2 + 0.9 * 3 - 1 = 3.7; delta_0 = 1 + 0.9 * 1 - 0.5 = 1.4;
    // A_0 = 1.4 + 0.72 * 3.7 = 4.064.
    assert!(
        close(adv[1], 3.7, 1e-6) && close(adv[0], 4.064, 1e-6),
        "{adv:?}"
    );
    assert!(
        close(ret[0], 4.564, 1e-6) && close(ret[1], 4.7, 1e-6),
        "{ret:?}"
    );
    // Terminated: no bootstrap. delta_1 = 2 - 1 = 1; A_0 = 1.4 + 0.72 = 2.12.
    let (adv, ret) = gae(&[1.0, 2.0], &[0.5, 1.0], 3.0, true, 0.9, 0.8);
    assert!(
        close(adv[1], 1.0, 1e-6) && close(adv[0], 2.12, 1e-6),
        "{adv:?}"
    );
    assert!(
        close(ret[0], 2.62, 1e-6) && close(ret[1], 2.0, 1e-6),
        "{ret:?}"
    );
    // lambda = 1, gamma = 1, terminated: the advantage is the return minus the value.
    let (adv, _) = gae(&[1.0, 1.0, 1.0], &[0.0, 0.0, 0.0], 9.0, true, 1.0, 1.0);
    assert_eq!(adv, vec![3.0, 2.0, 1.0]);
}

/// Closed forms in f64, independent of the implementation.
fn closed_forms(out: &[f32], log_std: &[f32], mask: &[bool], u: &[f32], k: usize) -> (f64, f64) {
    let cd = log_std.len();
    let mut lp = 0.0f64;
    let mut h = 0.0f64;
    for j in 0..cd {
        let s = (log_std[j] as f64).exp();
        let z = (u[j] as f64 - out[j] as f64) / s;
        lp += -0.5 * z * z - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        h += 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * s * s).ln();
    }
    let logits: Vec<f64> = out[cd..].iter().map(|&v| v as f64).collect();
    let z: f64 = logits
        .iter()
        .zip(mask)
        .filter(|(_, &m)| m)
        .map(|(l, _)| l.exp())
        .sum();
    let p: Vec<f64> = logits
        .iter()
        .zip(mask)
        .map(|(l, &m)| if m { l.exp() / z } else { 0.0 })
        .collect();
    lp += p[k].ln();
    h -= p
        .iter()
        .filter(|&&v| v > 0.0)
        .map(|v| v * v.ln())
        .sum::<f64>();
    (lp, h)
}

#[test]
fn product_distribution_log_prob_and_entropy_match_closed_forms() {
    // Two Gaussian dims and four choices, the third masked out.
    let out = [0.3f32, -0.7, 0.5, -1.0, 2.0, 0.1];
    let log_std = [-0.4f32, 0.2];
    let mask = [true, true, false, true];
    let u = [0.1f32, 0.4];
    for k in [0usize, 1, 3] {
        let (lp, h) = closed_forms(&out, &log_std, &mask, &u, k);
        let got = log_prob(&out, &log_std, &mask, &u, Some(k));
        assert!(close(got, lp as f32, 1e-5), "k {k}: {got} vs {lp}");
        assert!(close(entropy(&out, &log_std, &mask), h as f32, 1e-5));
    }
    // The masked choice has probability 0.
    assert_eq!(
        log_prob(&out, &log_std, &mask, &u, Some(2)),
        f32::NEG_INFINITY
    );

    // Gradients of a * logp + b * H against central differences.
    let (a, b) = (0.7f32, -0.3f32);
    let f = |o: &[f32], s: &[f32]| {
        a as f64 * log_prob(o, s, &mask, &u, Some(1)) as f64
            + b as f64 * entropy(o, s, &mask) as f64
    };
    let mut d_out = vec![0.0; out.len()];
    let mut d_ls = vec![0.0; 2];
    backprop(
        &out,
        &log_std,
        &mask,
        &u,
        Some(1),
        a,
        b,
        &mut d_out,
        &mut d_ls,
        &mut Vec::new(),
    );
    let eps = 1e-3f32;
    for i in 0..out.len() {
        let (mut p, mut m) = (out, out);
        p[i] += eps;
        m[i] -= eps;
        let fd = (f(&p, &log_std) - f(&m, &log_std)) / (2.0 * eps as f64);
        assert!(
            (d_out[i] as f64 - fd).abs() < 2e-3,
            "d out[{i}] {} vs {fd}",
            d_out[i]
        );
    }
    for j in 0..2 {
        let (mut p, mut m) = (log_std, log_std);
        p[j] += eps;
        m[j] -= eps;
        let fd = (f(&out, &p) - f(&out, &m)) / (2.0 * eps as f64);
        assert!(
            (d_ls[j] as f64 - fd).abs() < 2e-3,
            "d log_std[{j}] {} vs {fd}",
            d_ls[j]
        );
    }
}

#[test]
fn samples_follow_the_product_distribution() {
    // Monte Carlo: E[-log pi] over draws is the entropy; draws respect the mask; the Gaussian
    // part has the right mean and std.
    let actor = PpoActor {
        actor: Mlp::new(&[1, 6], Activation::Relu, Activation::Identity, 1),
        rnn: None,
        log_std: vec![-0.5],
        input: eftb_baselines::team::InputLayout {
            obs_dim: 1,
            id_dim: 0,
        },
        action: eftb_baselines::team::ActionLayout {
            continuous: Some(eftb_api::BoxSpace::uniform(1, -1.0, 1.0)),
            discrete: Some(eftb_api::DiscreteSpace::new(5)),
        },
    };
    let out = [0.2f32, 1.0, 0.0, -0.5, 2.0, 0.3];
    let mask = [true, true, false, true, true];
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (n, mut nlp, mut sum, mut sq) = (20_000, 0.0f64, 0.0f64, 0.0f64);
    let mut u = Vec::new();
    for _ in 0..n {
        let k = actor.choose(&out, &mask, Some(&mut rng), &mut u).unwrap();
        assert!(mask[k], "drew masked choice {k}");
        nlp -= log_prob(&out, &actor.log_std, &mask, &u, Some(k)) as f64;
        sum += u[0] as f64;
        sq += (u[0] as f64 - 0.2).powi(2);
    }
    let h = entropy(&out, &actor.log_std, &mask) as f64;
    assert!(
        (nlp / n as f64 - h).abs() < 0.03,
        "{} vs {h}",
        nlp / n as f64
    );
    assert!((sum / n as f64 - 0.2).abs() < 0.01);
    assert!(((sq / n as f64).sqrt() - (-0.5f64).exp()).abs() < 0.01);
    // Deterministic: the mean and the arg-max among the allowed choices.
    let k = actor.choose(&out, &mask, None, &mut u);
    assert_eq!((k, u[0]), (Some(3), 0.2));
    let k = actor.choose(&out, &[true, true, true, false, true], None, &mut u);
    assert_eq!(k, Some(0));
}

fn small(n_envs: usize) -> MappoConfig {
    MappoConfig {
        n_envs,
        hidden: vec![32, 32],
        epochs: 5,
        minibatches: 2,
        ..MappoConfig::default()
    }
}

fn ctx(seed: u64, steps: usize) -> TrainContext {
    TrainContext {
        seed,
        max_steps: steps,
        characters: Characters::Default,
    }
}

/// Mean per-agent return of deterministic `policy` over `k` evaluation episodes.
fn eval(policy: &dyn Policy, env: &mut dyn Env, k: u64) -> f32 {
    let chars: Vec<Vec<f32>> = env
        .spec()
        .agents
        .iter()
        .map(|a| a.default_character.clone())
        .collect();
    let mut total = 0.0;
    for s in 0..k {
        let mut agent = PolicyAgent::new(policy);
        total += run_episode(env, 10_000 + s, 40, &chars, &mut agent)
            .unwrap()
            .mean_return();
    }
    total / k as f32
}

/// The share of the gap from random actions to the scripted policy a trained policy must close.
const GAP: f32 = 0.8;

/// MAPPO and IPPO, three training seeds each: the trained policy closes [`GAP`] of the gap from
/// random actions to the scripted policy (`common::scripted_return`, the same 20 episodes and
/// characters) and beats the untrained one.
#[test]
fn learns_toy_line_beyond_random_and_untrained() {
    for (centralised, seed) in [true, false]
        .into_iter()
        .flat_map(|c| [3u64, 4, 5].map(|s| (c, s)))
    {
        let mut env = LineWorld::new(2, 40);
        let spec = env.spec().clone();
        let mut l = Mappo::build(&spec, Characters::Default, small(8), centralised, seed).unwrap();
        let untrained = eval(&l.policy, &mut env, 20);
        let chars: Vec<Vec<f32>> = spec
            .agents
            .iter()
            .map(|a| a.default_character.clone())
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut random = 0.0;
        for s in 0..20u64 {
            let mut agent = ActWith(
                |v: &eftb_baselines::runner::StepView, acts: &mut [Action]| {
                    for (i, a) in acts.iter_mut().enumerate() {
                        if v.active[i] {
                            *a = Action::new(
                                vec![rng.gen_range(-1.0..=1.0)],
                                Some(rng.gen_range(0..2)),
                            );
                        }
                    }
                    Ok(())
                },
            );
            random += run_episode(&mut env, 10_000 + s, 40, &chars, &mut agent)
                .unwrap()
                .mean_return();
        }
        random /= 20.0;
        for _ in 0..40 {
            l.train_iteration(&mut env, &ctx(seed, 40)).unwrap();
        }
        let trained = eval(&l.policy, &mut env, 20);
        let scripted = common::scripted_return(&mut env, &vec![chars.clone(); 20], 40);
        assert!(
            common::closes_gap(trained, random, scripted, GAP) && trained > untrained + 2.0,
            "centralised {centralised} seed {seed}: trained {trained}, random {random}, \
             untrained {untrained}, scripted {scripted}"
        );
    }
}

fn run(threads: usize) -> (Vec<String>, serde_json::Value) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut env = LineWorld::new(3, 20);
        let spec = env.spec().clone();
        let mut l = Mappo::build(&spec, Characters::Default, small(6), true, 11).unwrap();
        let mut rows = Vec::new();
        for _ in 0..3 {
            for r in l.train_iteration(&mut env, &ctx(11, 20)).unwrap() {
                rows.push(format!("{r:?}"));
            }
        }
        (rows, l.policy().to_json())
    })
}

#[test]
fn one_and_two_threads_train_bit_identically() {
    let (a, pa) = run(1);
    let (b, pb) = run(2);
    assert_eq!(a.len(), 18);
    assert_eq!(a, b);
    assert_eq!(pa, pb);
}

fn config_error(algo: &str, key: &str, value: serde_json::Value) -> String {
    let e = registry::find(algo).unwrap();
    let mut v = (e.default_config)();
    v[key] = value;
    match (e.check_config)(&v) {
        Err(LearnerError::Config { field, allowed, .. }) => {
            assert_eq!(field, key);
            allowed
        }
        other => panic!("{key}: expected a config error, got {other:?}"),
    }
}

#[test]
fn bad_configs_are_refused_naming_the_field() {
    for algo in ["mappo", "ippo"] {
        assert!(config_error(algo, "clip", 0.0.into()).contains("> 0"));
        assert!(config_error(algo, "clip", (-0.2).into()).contains("> 0"));
        assert!(config_error(algo, "epochs", 0.into()).contains(">= 1"));
        assert!(config_error(algo, "minibatches", 0.into()).contains(">= 1"));
        assert!(config_error(algo, "minibatch_size", 0.into()).contains(">= 1"));
        assert!(config_error(algo, "n_envs", 0.into()).contains(">= 1"));
        assert!(config_error(algo, "gae_lambda", 1.5.into()).contains("[0, 1]"));
        assert!(config_error(algo, "value_clip", (-1.0).into()).contains("> 0"));
        // A negative count does not even deserialise: still an error naming the config.
        let e = registry::find(algo).unwrap();
        let mut v = (e.default_config)();
        v["epochs"] = (-3).into();
        assert!(matches!(
            (e.check_config)(&v),
            Err(LearnerError::Config { .. })
        ));
    }
}

#[test]
fn a_minibatch_larger_than_the_rollout_is_refused() {
    let mut env = LineWorld::new(2, 10);
    let spec = env.spec().clone();
    let cfg = MappoConfig {
        n_envs: 2,
        minibatch_size: Some(41),
        ..MappoConfig::default()
    };
    let mut l = Mappo::build(&spec, Characters::Default, cfg.clone(), true, 0).unwrap();
    // 2 episodes x 10 steps x 2 agents = 40 agent steps.
    match l.train_iteration(&mut env, &ctx(0, 10)) {
        Err(LearnerError::Config { field, allowed, .. }) => {
            assert_eq!(field, "minibatch_size");
            assert!(allowed.contains("40 agent steps"), "{allowed}");
        }
        other => panic!("expected a config error, got {other:?}"),
    }
    let cfg = MappoConfig {
        minibatch_size: None,
        minibatches: 41,
        ..cfg
    };
    let mut l = Mappo::build(&spec, Characters::Default, cfg, true, 0).unwrap();
    assert!(matches!(
        l.train_iteration(&mut env, &ctx(0, 10)),
        Err(LearnerError::Config { field, .. }) if field == "minibatches"
    ));
}

#[test]
fn non_finite_losses_and_log_std_stop_with_the_update_named() {
    let mut env = LineWorld::new(2, 10);
    let spec = env.spec().clone();
    // Injected: update 6's actor loss is NaN (iteration 1 runs updates 1-5 with 5 epochs x 1
    // minibatch; update 6 is the first of iteration 2).
    let cfg = MappoConfig {
        n_envs: 2,
        epochs: 5,
        fault_nan_at_update: Some(6),
        ..MappoConfig::default()
    };
    let mut l = Mappo::build(&spec, Characters::Default, cfg, true, 0).unwrap();
    l.train_iteration(&mut env, &ctx(0, 10)).unwrap();
    let good = l.policy().to_json();
    match l.train_iteration(&mut env, &ctx(0, 10)) {
        Err(LearnerError::NonFinite { what, value, .. }) => {
            assert!(
                what.starts_with("actor_loss in update 6 (epoch 0, minibatch 0)"),
                "{what}"
            );
            assert!(value.is_nan());
        }
        other => panic!("expected a NaN error, got {other:?}"),
    }
    // The failing step is not applied: the policy is the one before it, finite and loadable.
    let after = l.policy().to_json();
    assert_eq!(after, good, "the policy of the last good update");
    assert!((registry::find("mappo").unwrap().load_policy)(&after).is_ok());
    // An exploding learning rate drives the log-std (or the parameters) to infinity: an error,
    // not a panic, and it names what broke.
    let cfg = MappoConfig {
        n_envs: 2,
        actor_lr: 1e38,
        entropy_coef: 1e30,
        ..MappoConfig::default()
    };
    let mut l = Mappo::build(&spec, Characters::Default, cfg, true, 0).unwrap();
    let mut err = None;
    for _ in 0..5 {
        if let Err(e) = l.train_iteration(&mut env, &ctx(0, 10)) {
            err = Some(e);
            break;
        }
    }
    match err {
        Some(LearnerError::NonFinite { what, .. }) => {
            assert!(what.contains("in update"), "{what}")
        }
        other => panic!("expected a non-finite error, got {other:?}"),
    }
}

/// An optional key with a numeric default takes `none` (`huber_delta`: the squared error, as
/// `eftb algos` documents; it was refused), and a key that must be a number refuses it by name.
#[test]
fn none_is_taken_by_optional_numbers_and_refused_by_name_elsewhere() {
    use serde_json::Value;
    let overrides = |o: &[&str]| {
        let entry = eftb_baselines::registry::find("mappo").unwrap();
        let o: Vec<String> = o.iter().map(|s| s.to_string()).collect();
        let v = eftb_baselines::config::apply_overrides(
            "mappo",
            &(entry.default_config)(),
            &o,
            &|_| Err("no".into()),
        )?;
        (entry.check_config)(&v)
    };
    let v: Value = overrides(&["huber_delta=none"]).unwrap();
    assert!(v["huber_delta"].is_null());
    let v = overrides(&["{\"huber_delta\": null}"]).unwrap();
    assert!(v["huber_delta"].is_null());
    let e = overrides(&["epochs=none"]).unwrap_err().to_string();
    assert!(e.contains("`epochs`") && e.contains("no `none`"), "{e}");
    let e = overrides(&["actor_lr=null"]).unwrap_err().to_string();
    assert!(e.contains("`actor_lr`"), "{e}");
}
