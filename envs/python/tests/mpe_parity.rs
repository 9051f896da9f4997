//! Live parity of the Rust MPE port (`eftb-mpe`) with mpe2 itself, in one process: the same
//! initial state (mpe2's own `reset(seed)`, and random states written into both worlds, with
//! velocities and close encounters the reset distribution rarely gives) and the same random
//! action sequences, for all three scenarios in both action modes. Every observation and every
//! agent's reward must agree at every step.
#![cfg(feature = "python")]

use std::path::Path;

use eftb_api::conformance::{self, CheckRng};
use eftb_api::{Env, Params};
use eftb_mpe::{Kind, WorldState};
use eftb_python::pyo3::prelude::*;
use eftb_python::pyo3::types::PyModule;

const TOL: f32 = 1e-5;

const CASES: [(Kind, &str); 3] = [
    (Kind::Spread, "pz/mpe2.simple_spread_v3"),
    (Kind::Adversary, "pz/mpe2.simple_adversary_v3"),
    (Kind::Tag, "pz/mpe2.simple_tag_v3"),
];

fn params(cont: bool) -> Params {
    let mut p = Params::new();
    p.insert("continuous_actions".into(), cont.to_string());
    p
}

fn helpers() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python");
    eftb_python::add_python_path(&dir).unwrap();
}

fn python_obs(py_env: &eftb_python::PyEnv) -> Vec<Vec<f32>> {
    py_env
        .with_python_env(|py, e| {
            PyModule::import(py, "eftb_mpe_parity")?
                .call_method1("observe_all", (e,))?
                .extract()
        })
        .unwrap()
}

/// A random world state: agents and landmarks in [-1.2, 1.2]^2, velocities up to 0.6 per
/// axis, and every third agent put right next to another one (to exercise the contact forces
/// and collision rewards).
fn random_state(rust: &eftb_mpe::MpeEnv, rng: &mut CheckRng) -> WorldState {
    let mut s = rust.world_state();
    let u = |rng: &mut CheckRng, a: f64| (rng.unit() as f64 * 2.0 - 1.0) * a;
    for lm in &mut s.landmarks {
        lm.pos = [u(rng, 1.2), u(rng, 1.2)];
    }
    let n = s.agents.len();
    for i in 0..n {
        let pos = if i > 0 && i % 3 == 0 {
            let j = (rng.next_u64() % i as u64) as usize;
            let p = s.agents[j].pos;
            [p[0] + u(rng, 0.06), p[1] + u(rng, 0.06)]
        } else {
            [u(rng, 1.2), u(rng, 1.2)]
        };
        s.agents[i].pos = pos;
        s.agents[i].vel = [u(rng, 0.6), u(rng, 0.6)];
    }
    if let Some(g) = s.goal.as_mut() {
        *g = (rng.next_u64() % s.landmarks.len() as u64) as usize;
    }
    s.step = 0;
    s
}

fn compare(
    what: &str,
    t: usize,
    rust: &dyn Env,
    py_obs: &[Vec<f32>],
    py_rewards: Option<&[f64]>,
    worst: &mut (f32, f32),
) {
    for (i, want) in py_obs.iter().enumerate() {
        let mut got = vec![0.0; want.len()];
        assert_eq!(
            rust.spec().agents[i].observation.dim(),
            want.len(),
            "{what}: obs dim"
        );
        rust.observe(i, &mut got);
        for (k, (a, b)) in got.iter().zip(want).enumerate() {
            worst.0 = worst.0.max((a - b).abs());
            assert!(
                (a - b).abs() <= TOL,
                "{what}: step {t}, agent {i}, o{k}: {a} vs mpe2 {b}"
            );
        }
        if let Some(r) = py_rewards {
            let mine = rust.default_reward(i);
            let diff = (mine - r[i] as f32).abs();
            worst.1 = worst.1.max(diff);
            assert!(
                diff <= TOL * (1.0 + r[i].abs() as f32),
                "{what}: step {t}, agent {i}: reward {mine} vs mpe2 {}",
                r[i]
            );
        }
    }
}

fn run_episode(
    what: &str,
    rust: &mut eftb_mpe::MpeEnv,
    py_env: &mut eftb_python::PyEnv,
    rng: &mut CheckRng,
    worst: &mut (f32, f32),
    contacts: &mut usize,
) {
    compare(what, 0, rust, &python_obs(py_env), None, worst);
    // The component that only contact gives: spread's collision, tag's tag.
    let contact = match rust.config().kind {
        Kind::Spread => Some(1),
        Kind::Tag => Some(0),
        Kind::Adversary => None,
    };
    while !py_env.is_finished() {
        assert!(!rust.is_finished(), "{what}: the port finished first");
        let a = conformance::random_actions(rust, rng);
        rust.step(&a).unwrap();
        py_env.step(&a).unwrap();
        let obs: Vec<Vec<f32>> = (0..py_env.n_agents())
            .map(|i| {
                let mut o = vec![0.0; py_env.spec().agents[i].observation.dim()];
                py_env.observe(i, &mut o);
                o
            })
            .collect();
        compare(
            what,
            rust.step_count(),
            rust,
            &obs,
            Some(py_env.native_rewards()),
            worst,
        );
        for i in 0..rust.n_agents() {
            assert_eq!(rust.status(i), py_env.status(i), "{what}: agent {i} status");
            if let Some(k) = contact {
                *contacts += (rust.reward_components(i)[k] != 0.0) as usize;
            }
        }
    }
    assert!(rust.is_finished(), "{what}: mpe2 finished first");
}

#[test]
fn rust_mpe_port_matches_live_mpe2() {
    helpers();
    let mut worst = (0.0f32, 0.0f32);
    let mut episodes = 0;
    let mut contacts = 0;
    for (kind, py_id) in CASES {
        for cont in [false, true] {
            let p = params(cont);
            let mut rust = eftb_mpe::make(kind, &p).unwrap();
            let mut py_env = eftb_python::make_py(py_id, &p).unwrap();
            assert_eq!(
                rust.spec()
                    .agents
                    .iter()
                    .map(|a| &a.name)
                    .collect::<Vec<_>>(),
                py_env
                    .spec()
                    .agents
                    .iter()
                    .map(|a| &a.name)
                    .collect::<Vec<_>>()
            );
            let mut rng = CheckRng::new(0xC0FFEE + cont as u64);
            for e in 0..6u64 {
                let seed = rng.next_u64() >> 16;
                let what = format!("{py_id} continuous={cont} seed={seed}");
                rust.reset(seed).unwrap();
                py_env.reset(seed).unwrap();
                if e % 2 == 1 {
                    // A random state written into both worlds.
                    let s = random_state(&rust, &mut rng);
                    rust.set_world_state(&s).unwrap();
                    let json = serde_json::to_string(&s).unwrap();
                    py_env
                        .with_python_env(|py, env| {
                            PyModule::import(py, "eftb_mpe_parity")?
                                .call_method1("write_state", (env, json))?;
                            Ok(())
                        })
                        .unwrap();
                    run_episode(
                        &format!("{what} (random state)"),
                        &mut rust,
                        &mut py_env,
                        &mut rng,
                        &mut worst,
                        &mut contacts,
                    );
                } else {
                    run_episode(
                        &what,
                        &mut rust,
                        &mut py_env,
                        &mut rng,
                        &mut worst,
                        &mut contacts,
                    );
                }
                episodes += 1;
            }
        }
    }
    eprintln!(
        "{episodes} episodes: max |obs - mpe2| = {:e}, max |reward - mpe2| = {:e}, {contacts} \
         agent-steps with contact rewards",
        worst.0, worst.1
    );
    assert!(
        contacts > 10,
        "too few contacts ({contacts}) to test the contact physics"
    );
}

/// The bridge's global state is mpe2's own `state()` (its `state_space` gives the size), and it
/// equals the Rust port's global state, the contract's default concatenation of observations:
/// so the port's default is mpe2's state, checked against mpe2 itself.
#[test]
fn global_state_is_mpe2_state_and_matches_the_port() {
    helpers();
    for (kind, py_id) in CASES {
        let p = params(false);
        let mut rust = eftb_mpe::make(kind, &p).unwrap();
        let mut py_env = eftb_python::make_py(py_id, &p).unwrap();
        let dim = rust.spec().state_dim();
        assert_eq!(rust.spec().global_state_dim, None);
        assert_eq!(py_env.spec().global_state_dim, Some(dim), "{py_id}");
        let mut rng = CheckRng::new(17);
        rust.reset(4).unwrap();
        py_env.reset(4).unwrap();
        for t in 0..5 {
            let (mut a, mut b) = (vec![0.0; dim], vec![0.0; dim]);
            rust.global_state(&mut a);
            py_env.global_state(&mut b);
            let direct: Vec<f32> = py_env
                .with_python_env(|_, env| env.call_method0("state")?.extract())
                .unwrap();
            assert_eq!(b, direct, "{py_id} step {t}: the bridge reads state()");
            for (k, (x, y)) in a.iter().zip(&b).enumerate() {
                assert!(
                    (x - y).abs() <= TOL,
                    "{py_id} step {t} value {k}: {x} vs {y}"
                );
            }
            let acts = conformance::random_actions(&rust, &mut rng);
            rust.step(&acts).unwrap();
            py_env.step(&acts).unwrap();
        }
    }
}
