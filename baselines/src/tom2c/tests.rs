//! ToM2C's unit checks: every backward pass against central finite differences (the sender's
//! graph network, the policy side through perception, actor and critic, the ToM loss through
//! time), the straight-through gate's derivative, and a collected batch's shapes.

use super::*;
use rand::Rng;

fn spread_with(params: &[(&str, &str)]) -> eftb_mpe::MpeEnv {
    let p: eftb_api::Params = params
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    eftb_mpe::make(eftb_mpe::Kind::Spread, &p).unwrap()
}

fn spread(n: usize) -> eftb_mpe::MpeEnv {
    spread_with(&[("N", &n.to_string())])
}

/// `analytic` against the central difference of `loss` for a few entries of every parameter
/// vector `params(net)` selects.
fn check<F, P>(net: &mut Tom2cNet, analytic: &Tom2cNet, params: P, loss: F, what: &str)
where
    F: Fn(&Tom2cNet) -> f64,
    P: Fn(&mut Tom2cNet) -> Vec<&mut Vec<f32>>,
{
    let mut an = analytic.clone();
    let grads: Vec<Vec<f32>> = params(&mut an).into_iter().map(|g| g.clone()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut checked, mut off) = (0, Vec::new());
    for (v, g) in grads.iter().enumerate() {
        for _ in 0..8 {
            let idx = rng.gen_range(0..g.len());
            let eps = 1e-3f32;
            let orig = params(net)[v][idx];
            params(net)[v][idx] = orig + eps;
            let up = loss(net);
            params(net)[v][idx] = orig - eps;
            let down = loss(net);
            params(net)[v][idx] = orig;
            let num = (up - down) / (2.0 * eps as f64);
            let a = g[idx] as f64;
            // f32 differences: a relative and an absolute tolerance (the loss is O(1)).
            if (a - num).abs() > 0.05 * a.abs().max(num.abs()) + 2e-3 {
                off.push(format!(
                    "vector {v} entry {idx}: analytic {a} vs numeric {num}"
                ));
            }
            checked += 1;
        }
    }
    // A ReLU kink inside the +-eps step makes an entry's difference meaningless; more than
    // one in twenty is a wrong gradient.
    assert!(
        off.len() * 20 <= checked,
        "{what}: {} of {checked} off:\n{}",
        off.len(),
        off.join("\n")
    );
    let worst = off.len();
    eprintln!("{what}: {checked} entries, {worst} off (kinks)");
}

fn gauss(rng: &mut ChaCha8Rng, len: usize, scale: f32) -> Vec<f32> {
    (0..len).map(|_| rng.gen_range(-scale..scale)).collect()
}

#[test]
fn propnet_backward_matches_finite_differences() {
    for steps in [1, 2, 3] {
        let net = PropNet::new(6, 8, steps, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let (graphs, n) = (2, 3);
        let nodes = gauss(&mut rng, graphs * n * 6, 1.0);
        let w = gauss(&mut rng, graphs * n * 2, 1.0);
        let focus = [1, 2];
        let loss = |p: &PropNet| -> f64 {
            let mut c = PropCache::default();
            p.forward(&nodes, graphs, n, &focus, &mut c);
            c.logits().iter().zip(&w).map(|(a, b)| (a * b) as f64).sum()
        };
        let mut c = PropCache::default();
        net.forward(&nodes, graphs, n, &focus, &mut c);
        let mut g = net.zeros_like();
        net.backward(&mut c, &w, &mut g);
        let mut probe = net.clone();
        let grads: Vec<Vec<f32>> = g.params_mut().into_iter().map(|v| v.clone()).collect();
        let (mut checked, mut off) = (0, Vec::new());
        for (v, gv) in grads.iter().enumerate() {
            // With one step the shared NodeProp's output reaches no logit.
            let node_prop = v == 2 + steps;
            assert_eq!(
                gv.iter().any(|x| *x != 0.0),
                !(node_prop && steps == 1),
                "{steps} steps, vector {v}"
            );
            for _ in 0..8 {
                let i = rng.gen_range(0..gv.len());
                let orig = probe.params_mut()[v][i];
                probe.params_mut()[v][i] = orig + 1e-3;
                let up = loss(&probe);
                probe.params_mut()[v][i] = orig - 1e-3;
                let down = loss(&probe);
                probe.params_mut()[v][i] = orig;
                let num = (up - down) / 2e-3;
                let a = gv[i] as f64;
                if (a - num).abs() > 0.05 * a.abs().max(num.abs()) + 2e-3 {
                    off.push(format!("vector {v} entry {i}: {a} vs {num}"));
                }
                checked += 1;
            }
        }
        assert!(off.len() * 20 <= checked, "{steps} steps: {off:?}");
    }
}

/// A batch of two instances of simple_spread with 3 agents: inputs, beliefs and noise.
fn batch(net: &Tom2cNet, seed: u64) -> (StepInputs, Vec<f32>, Vec<f32>, Vec<f32>) {
    let (n, m, h) = (net.agents, net.targets, net.hidden());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rows = 2 * n;
    let mut x = StepInputs {
        rel: gauss(&mut rng, rows * m * 2, 1.0),
        others: gauss(&mut rng, rows * 2 * (n - 1), 1.0),
        visible: (0..rows * n).map(|r| r % n != (r / n) % n).collect(),
        cover: (0..rows).map(|_| rng.gen_range(0..m)).collect(),
    };
    x.visible[1] = false; // one pair out of range
    let tom = gauss(&mut rng, rows * n * h, 1.0);
    let mut p = Vec::new();
    for _ in 0..rows * n {
        let l = gauss(&mut rng, m, 2.0);
        let mut q = vec![0.0; m];
        crate::mappo::softmax(&l, &[], &mut q);
        p.extend(q);
    }
    let noise = gauss(&mut rng, rows * n * 2, 1.0);
    (x, tom, p, noise)
}

#[test]
fn policy_pass_backward_matches_finite_differences() {
    let net0 = Tom2cNet::new(3, 3, 8, 12, 2, 9);
    let (x, tom, p, noise) = batch(&net0, 4);
    let (n, m) = (3, 3);
    let rows = 2 * n;
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let w = gauss(&mut rng, rows * m, 1.0);
    let u = gauss(&mut rng, 2, 1.0);
    let loss = |net: &Tom2cNet| -> f64 {
        let mut pass = PolicyPass::default();
        pass.forward(net, &x, &tom, &p, &noise, 0.5, true, true);
        let a: f64 = pass.pi.iter().zip(&w).map(|(a, b)| (a * b) as f64).sum();
        a + pass
            .values
            .iter()
            .zip(&u)
            .map(|(a, b)| (a * b) as f64)
            .sum::<f64>()
    };
    let mut pass = PolicyPass::default();
    pass.forward(&net0, &x, &tom, &p, &noise, 0.5, true, true);
    // Some gates open and some closed on this batch: both branches run.
    let live: Vec<f32> = pass
        .gates
        .iter()
        .zip(&x.visible)
        .filter(|(_, v)| **v)
        .map(|(g, _)| *g)
        .collect();
    assert!(live.contains(&0.0) && live.contains(&1.0), "{live:?}");
    let mut d_scores = vec![0.0; rows * m];
    for r in 0..rows {
        let pi = &pass.pi[r * m..(r + 1) * m];
        let mean: f32 = (0..m).map(|k| pi[k] * w[r * m + k]).sum();
        for k in 0..m {
            d_scores[r * m + k] = pi[k] * (w[r * m + k] - mean);
        }
    }
    let mut g = net0.zeros_like();
    pass.backward(&net0, &x, &d_scores, &u, 0.5, &mut g);
    // The sender's gates are hard: its gradient is the straight-through one (checked below),
    // so the finite differences cover every other part of the policy side.
    fn non_sender(t: &mut Tom2cNet) -> Vec<&mut Vec<f32>> {
        vec![
            &mut t.encoder.params,
            &mut t.attention.q.params,
            &mut t.attention.k.params,
            &mut t.attention.v.params,
            &mut t.reduce.params,
            &mut t.actor.params,
            &mut t.critic_attention.q.params,
            &mut t.critic_attention.k.params,
            &mut t.critic_attention.v.params,
            &mut t.critic.params,
        ]
    }
    let mut net = net0.clone();
    check(&mut net, &g, non_sender, loss, "policy side");
    assert!(
        g.sender
            .params_mut()
            .iter()
            .any(|v| v.iter().any(|x| *x != 0.0)),
        "the messages' gradient reaches the sender"
    );
    // The ToM group gets nothing from the RL loss.
    assert!(g
        .tom_params_mut()
        .iter()
        .all(|v| v.iter().all(|x| *x == 0.0)));
}

/// The gate's straight-through derivative is that of the soft sample's "send" channel.
#[test]
fn straight_through_gradient_is_the_soft_samples() {
    let tau = 0.5f32;
    let soft = |l0: f64, l1: f64, g0: f64, g1: f64| {
        let (z0, z1) = ((l0 + g0) / tau as f64, (l1 + g1) / tau as f64);
        let mx = z0.max(z1);
        let (e0, e1) = ((z0 - mx).exp(), (z1 - mx).exp());
        (e0 / (e0 + e1), e1 / (e0 + e1))
    };
    for (l0, l1, g0, g1, dg) in [(0.3, -0.2, 0.5, -1.0, 1.7), (-1.0, 2.0, 0.0, 0.3, -0.4)] {
        let (y0, y1) = soft(l0, l1, g0, g1);
        let d = straight_through(y0 as f32, y1 as f32, tau, dg as f32);
        let h = 1e-5;
        let n0 = (soft(l0 + h, l1, g0, g1).1 - soft(l0 - h, l1, g0, g1).1) / (2.0 * h) * dg;
        let n1 = (soft(l0, l1 + h, g0, g1).1 - soft(l0, l1 - h, g0, g1).1) / (2.0 * h) * dg;
        assert!(
            (d[0] as f64 - n0).abs() < 1e-4 && (d[1] as f64 - n1).abs() < 1e-4,
            "{d:?} {n0} {n1}"
        );
    }
}

#[test]
fn tom_loss_gradient_matches_finite_differences_through_time() {
    let env = spread(3);
    let spec = env.spec().clone();
    let config = Tom2cConfig {
        n_envs: 2,
        hidden: 8,
        prop_hidden: Some(12),
        ..Tom2cConfig::default()
    };
    let mut l = Tom2c::build(&spec, Characters::Default, config.clone(), 3).unwrap();
    let ctx = TrainContext {
        seed: 3,
        max_steps: 25,
        characters: Characters::Default,
    };
    let batch = l.collect(&env, &ctx).unwrap();
    let data: Vec<EpisodeData> = batch.into_iter().map(|(_, d)| d).collect();
    assert!(data
        .iter()
        .all(|d| d.decisions.len() == 5 && d.rewards.len() == 5));
    let eps: Vec<&EpisodeData> = data.iter().collect();
    let (_, g, stats) = tom_loss(&l.policy.net, &config, &eps);
    assert!(stats.goal_loss > 0.0 && stats.obs_loss > 0.0, "{stats:?}");
    let loss = |net: &Tom2cNet| tom_loss(net, &config, &eps).0;
    let mut net = l.policy.net.clone();
    check(&mut net, &g, |t| t.tom_params_mut(), loss, "ToM loss");
    // Perception is read as a constant by the ToM loss.
    let mut g2 = g.clone();
    assert!(g2
        .policy_params_mut()
        .iter()
        .all(|v| v.iter().all(|x| *x == 0.0)));
}

#[test]
fn an_unmapped_environment_is_refused_naming_the_mapped_ones() {
    let env = eftb_mpe::make(eftb_mpe::Kind::Adversary, &Default::default()).unwrap();
    let err = Tom2c::build(env.spec(), Characters::Default, Tom2cConfig::default(), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("mpe/simple_spread"), "{err}");
    let cont = spread_with(&[("continuous_actions", "true")]);
    let err = Tom2c::build(cont.spec(), Characters::Default, Tom2cConfig::default(), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("continuous_actions"), "{err}");
}

#[test]
fn bad_config_values_are_refused_by_name() {
    for (key, v) in [
        ("keep", "0"),
        ("gumbel_tau", "0"),
        ("gamma", "1.5"),
        ("n_envs", "0"),
    ] {
        let mut c = serde_json::to_value(Tom2cConfig::default()).unwrap();
        c[key] = serde_json::from_str(v).unwrap();
        let err = check_config(&c).unwrap_err().to_string();
        assert!(err.contains(key), "{key}: {err}");
    }
}

/// The authors' perception at initialisation: their attention (no residual, no scaling)
/// mixes an agent's landmarks into nearly the same vector for every landmark, so the ToM heads,
/// which read it as a constant (`model.py:858, 868`), can tell the landmarks apart only once
/// the RL loss has shaped it (after 300k frames on simple_spread, seed 0, the share below was
/// 0.27). The learning test's ToM check therefore runs on a trained perception.
#[test]
fn untrained_attention_gives_every_landmark_nearly_the_same_features() {
    let net = Tom2cNet::new(3, 3, 32, 192, 2, crate::seed_for(3, 0));
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (rows, m, h) = (200, 3, 32);
    let rel = gauss(&mut rng, rows * m * 2, 1.5);
    // Share of the variance of a feature that lies between an agent's landmarks.
    let within_share = |z: &[f32]| {
        let all = rows * m;
        let (mut within, mut total) = (0.0f64, 0.0f64);
        for d in 0..h {
            let mean = (0..all).map(|r| z[r * h + d] as f64).sum::<f64>() / all as f64;
            for a in 0..rows {
                let ms = (0..m).map(|k| z[(a * m + k) * h + d] as f64).sum::<f64>() / m as f64;
                for k in 0..m {
                    let v = z[(a * m + k) * h + d] as f64;
                    within += (v - ms).powi(2);
                    total += (v - mean).powi(2);
                }
            }
        }
        within / total
    };
    let mut c = Perception::default();
    net.perceive(&rel, rows, &mut c);
    let e = net
        .encoder
        .forward(&rel, rows * m, &mut crate::nn::MlpCache::default())
        .to_vec();
    let (att, enc) = (within_share(&c.attention.z), within_share(&e));
    eprintln!("within-set share of the variance: encoder {enc:.3}, attention {att:.4}");
    assert!(enc > 0.3 && att < 0.05, "{enc} {att}");
}
