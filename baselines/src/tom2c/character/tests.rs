//! The character variant's unit checks: the policy pass and the ToM loss through time against
//! central finite differences, the collected data's shapes, and the refusals.

use super::*;
use rand::Rng;

fn ring(agents: usize, horizon: usize) -> eftb_driving::DrivingEnv {
    let p: eftb_api::Params = [
        ("agents", agents.to_string()),
        ("horizon", horizon.to_string()),
        ("length", "120".to_string()),
        ("lanes", "3".to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    eftb_driving::build("driving/ring", &p).unwrap()
}

fn gauss(rng: &mut ChaCha8Rng, len: usize, scale: f32) -> Vec<f32> {
    (0..len).map(|_| rng.gen_range(-scale..scale)).collect()
}

/// `analytic` against the central difference of `loss` for a few entries of every vector
/// `params` selects; kinks allowed in one entry of twenty.
fn check<F, P>(net: &mut CharNet, analytic: &CharNet, params: P, loss: F, what: &str)
where
    F: Fn(&CharNet) -> f64,
    P: Fn(&mut CharNet) -> Vec<&mut Vec<f32>>,
{
    let mut an = analytic.clone();
    let grads: Vec<Vec<f32>> = params(&mut an).into_iter().map(|g| g.clone()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (mut checked, mut off) = (0, Vec::new());
    for (v, g) in grads.iter().enumerate() {
        assert!(
            g.iter().any(|x| *x != 0.0),
            "{what}: vector {v} has no gradient"
        );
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
            if (a - num).abs() > 0.05 * a.abs().max(num.abs()) + 2e-3 {
                off.push(format!(
                    "vector {v} entry {idx}: analytic {a} vs numeric {num}"
                ));
            }
            checked += 1;
        }
    }
    assert!(
        off.len() * 20 <= checked,
        "{what}: {} of {checked} off:\n{}",
        off.len(),
        off.join("\n")
    );
}

fn shape(agents: usize, pairs: usize) -> CharShape {
    CharShape {
        agents,
        obs: 5,
        cont: 1,
        choices: 3,
        character: 3,
        pairs,
        agent_id: false,
    }
}

/// Two instances of four agents with two slots each, some empty.
fn inputs(net: &CharNet, seed: u64) -> CharInputs {
    let s = &net.shape;
    let (n, p, h, k) = (s.agents, s.pairs, net.hidden(), s.character);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let rows = 2 * n;
    let mut sensed = vec![NONE; rows * p];
    for a in 0..rows {
        let i = a % n;
        let used = a % 3; // 0, 1 or 2 slots
        for q in 0..used.min(p) {
            sensed[a * p + q] = ((i + 1 + q) % n) as u32;
        }
    }
    let mut x = CharInputs {
        obs: gauss(&mut rng, rows * s.obs, 1.0),
        sensed,
        tom: gauss(&mut rng, rows * p * h, 1.0),
        chat: gauss(&mut rng, rows * p * k, 1.0),
        noise: gauss(&mut rng, rows * p * 2, 1.0),
        ids: Vec::new(),
    };
    for a in 0..rows {
        for q in x.used(a, p)..p {
            x.tom[(a * p + q) * h..(a * p + q + 1) * h].fill(0.0);
            x.chat[(a * p + q) * k..(a * p + q + 1) * k].fill(0.0);
        }
    }
    x
}

#[test]
fn pass_backward_matches_finite_differences() {
    for agent_id in [false, true] {
        pass_backward_matches_finite_differences_with(agent_id);
    }
}

fn pass_backward_matches_finite_differences_with(agent_id: bool) {
    let net0 = CharNet::new(
        CharShape {
            agent_id,
            ..shape(4, 2)
        },
        8,
        12,
        2,
        9,
    );
    net0.validate().unwrap();
    let x = inputs(&net0, 4);
    let rows = 8;
    let od = net0.shape.action();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let w = gauss(&mut rng, rows * od, 1.0);
    let u = gauss(&mut rng, 2, 1.0);
    let loss = |net: &CharNet| -> f64 {
        let mut pass = CharPass::default();
        pass.forward(net, &x, 0.5, true, true);
        let a: f64 = pass.out.iter().zip(&w).map(|(a, b)| (a * b) as f64).sum();
        a + pass
            .values
            .iter()
            .zip(&u)
            .map(|(a, b)| (a * b) as f64)
            .sum::<f64>()
    };
    let mut pass = CharPass::default();
    pass.forward(&net0, &x, 0.5, true, true);
    let live: Vec<f32> = pass
        .gates
        .iter()
        .zip(&x.sensed)
        .filter(|(_, j)| **j != NONE)
        .map(|(g, _)| *g)
        .collect();
    assert!(live.contains(&0.0) && live.contains(&1.0), "{live:?}");
    // Gates of empty slots stay closed.
    assert!(pass
        .gates
        .iter()
        .zip(&x.sensed)
        .all(|(g, j)| *j != NONE || *g == 0.0));
    let mut g = net0.zeros_like();
    pass.backward(&net0, &x, &w, &u, 0.5, &mut g);
    fn non_sender(t: &mut CharNet) -> Vec<&mut Vec<f32>> {
        vec![
            &mut t.encoder.params,
            &mut t.reduce.params,
            &mut t.actor.params,
            &mut t.critic_attention.q.params,
            &mut t.critic_attention.k.params,
            &mut t.critic_attention.v.params,
            &mut t.critic.params,
        ]
    }
    if agent_id {
        // Row a is agent a % n: its id column is set, the others' not.
        let (s, h) = (&net0.shape, net0.hidden());
        let (da, id0) = (s.actor_in(h), s.obs + h + 3 * s.character + 1);
        for a in 0..rows {
            for i in 0..s.agents {
                let want = if i == a % s.agents { 1.0 } else { 0.0 };
                assert_eq!(pass.actor_in[a * da + id0 + i], want);
            }
        }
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
    assert!(g
        .tom_params_mut()
        .iter()
        .all(|v| v.iter().all(|x| *x == 0.0)));
}

/// The messages: what a receiver gets is the sum of its open senders' estimates of it.
#[test]
fn a_receiver_sums_the_estimates_its_open_senders_hold_of_it() {
    let net = CharNet::new(shape(4, 2), 8, 12, 2, 9);
    let x = inputs(&net, 7);
    let mut pass = CharPass::default();
    pass.forward(&net, &x, 0.5, true, false);
    let s = &net.shape;
    let (n, p, k, h) = (s.agents, s.pairs, s.character, net.hidden());
    let da = s.actor_in(h);
    let (msg, cnt) = (s.obs + h + 2 * k, s.obs + h + 3 * k);
    for b in 0..2 * n {
        let (inst, j) = (b / n, b % n);
        let mut want = vec![0.0f32; k];
        let mut c = 0.0;
        for i in 0..n {
            let a = inst * n + i;
            for q in 0..x.used(a, p) {
                if x.sensed[a * p + q] as usize == j && pass.gates[a * p + q] == 1.0 {
                    for (d, w) in want.iter_mut().enumerate() {
                        *w += x.chat[(a * p + q) * k + d];
                    }
                    c += 1.0;
                }
            }
        }
        let row = &pass.actor_in[b * da..(b + 1) * da];
        assert_eq!(row[cnt], c, "row {b}");
        for d in 0..k {
            assert!((row[msg + d] - want[d]).abs() < 1e-6);
        }
    }
}

fn learner(env: &dyn Env, config: &Tom2cConfig) -> Tom2cChar {
    Tom2cChar::build(env.spec(), Characters::Default, config.clone(), 3).unwrap()
}

fn small() -> Tom2cConfig {
    Tom2cConfig {
        n_envs: 2,
        hidden: 8,
        prop_hidden: Some(12),
        a2c_steps: 5,
        tom_frozen: 2,
        ..Tom2cConfig::default()
    }
}

fn ctx(steps: usize) -> TrainContext {
    TrainContext {
        seed: 3,
        max_steps: steps,
        characters: Characters::Fixed {
            characters: (0..6)
                .map(|i| {
                    if i < 3 {
                        vec![1.5, 0.1, 0.1]
                    } else {
                        vec![2.0, 0.5, 0.5]
                    }
                })
                .collect(),
        },
    }
}

#[test]
fn tom_loss_gradient_matches_finite_differences_through_time() {
    let env = ring(6, 12);
    let config = small();
    let mut l = learner(&env, &config);
    let batch = l.collect(&env, &ctx(12)).unwrap();
    let data: Vec<EpisodeData> = batch.into_iter().map(|(_, d)| d).collect();
    for d in &data {
        assert_eq!(d.steps.len(), 12);
        assert_eq!(d.rewards.len(), 12);
        assert_eq!(d.snapshots.len(), 3); // segments of 5 from steps 0, 5, 10
        assert_eq!(d.characters.len(), 6);
    }
    let pairs: usize = data
        .iter()
        .flat_map(|d| &d.steps)
        .map(|s| s.inputs.sensed.iter().filter(|&&j| j != NONE).count())
        .sum();
    assert!(pairs > 0, "the agents sense each other");
    let eps: Vec<&EpisodeData> = data.iter().collect();
    // Segments 0..2 from the first snapshot (10 steps), and 1..3 from the second (the state
    // stored at step 5, the last segment short).
    for (s0, s1) in [(0, 2), (1, 3)] {
        let (_, g, stats) = tom_loss(&l.policy, &config, &eps, s0, s1).unwrap();
        assert!(stats.char_loss > 0.0 && stats.act_loss > 0.0, "{stats:?}");
        assert!(stats.char_l1_mean > 0.0);
        let loss = |net: &CharNet| {
            let mut p = l.policy.clone();
            p.net = net.clone();
            tom_loss(&p, &config, &eps, s0, s1).unwrap().0
        };
        let mut net = l.policy.net.clone();
        check(&mut net, &g, |t| t.tom_params_mut(), loss, "ToM loss");
        let mut g2 = g.clone();
        assert!(g2
            .policy_params_mut()
            .iter()
            .all(|v| v.iter().all(|x| *x == 0.0)));
    }
    assert!(tom_loss(&l.policy, &config, &eps, 3, 4).is_none());
}

/// The A2C step on a segment moves the policy group only, and a whole iteration's updates run
/// on every segment with a ToM update every `tom_frozen` of them.
#[test]
fn an_iteration_updates_every_segment() {
    let mut env = ring(6, 12);
    let config = small();
    let mut l = learner(&env, &config);
    let before = l.policy.net.clone();
    let recs = l.train_iteration(&mut env, &ctx(12)).unwrap();
    assert_eq!(recs.len(), 2);
    // 3 segments: 3 policy updates, ToM updates after segments 2 and 3.
    assert_eq!(recs[1].updates, 5);
    assert_eq!(l.counters().updates, 5);
    let extra: std::collections::HashMap<_, _> = recs[1].extra.iter().cloned().collect();
    for k in [
        "entropy",
        "send_rate",
        "tom_char_loss",
        "tom_char_l1",
        "tom_char_l1_mean",
    ] {
        assert!(extra[k].is_some_and(f32::is_finite), "{k}: {:?}", extra[k]);
    }
    assert_ne!(before.actor.params, l.policy.net.actor.params);
    assert_ne!(before.tom.params, l.policy.net.tom.params);
}

#[test]
fn an_environment_with_neither_targets_nor_characters_is_refused() {
    let env = ring(4, 10);
    let mut spec = env.spec().clone();
    for a in spec.agents.iter_mut() {
        a.default_character.clear();
    }
    let err = Tom2cChar::build(&spec, Characters::Default, Tom2cConfig::default(), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("no character"), "{err}");
    let mut spec2 = env.spec().clone();
    spec2.agents[1].observation = eftb_api::BoxSpace::uniform(3, -1.0, 1.0);
    let err = Tom2cChar::build(&spec2, Characters::Default, Tom2cConfig::default(), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("differ"), "{err}");
}

/// Where the environment masks choices, the draws keep to the allowed ones (the masked
/// `toy/line` refuses a masked boost in `step`) and the records keep the masks for the update.
#[test]
fn masked_choices_are_never_drawn() {
    let mut env = eftb_api::toy::LineWorld::with_boost_mask(2, 40);
    let mut l = learner(&env, &small());
    let ctx = TrainContext {
        seed: 1,
        max_steps: 40,
        characters: Characters::Default,
    };
    for _ in 0..3 {
        l.train_iteration(&mut env, &ctx).unwrap();
    }
    let batch = l.collect(&env, &ctx).unwrap();
    let masked: usize = batch
        .iter()
        .flat_map(|(_, d)| &d.steps)
        .map(|s| s.masks.iter().filter(|m| !**m).count())
        .sum();
    assert!(masked > 0, "some boosts were masked");
}
