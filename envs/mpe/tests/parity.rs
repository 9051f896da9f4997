//! Parity with the real mpe2 1.1.1: every recorded episode in `tests/fixtures/` (recorded by
//! `scripts/record_mpe2_fixtures.py`) is replayed from its initial state, and every observation
//! and default-character reward must match mpe2's to 1e-5 at every step.

use std::path::{Path, PathBuf};

use eftb_api::Env;
use eftb_mpe::fixtures::{self, Fixture};

const TOL: f32 = 1e-5;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

fn build(f: &Fixture) -> Box<dyn Env> {
    let kind = eftb_mpe::kind_of(&f.meta.scenario)
        .unwrap_or_else(|| panic!("{}: unknown scenario {}", f.name, f.meta.scenario));
    Box::new(eftb_mpe::make(kind, &f.meta.params()).unwrap_or_else(|e| panic!("{}: {e}", f.name)))
}

#[test]
fn every_fixture_matches_mpe2() {
    let names = fixtures::list(&dir()).unwrap();
    assert!(
        names.len() >= 24,
        "expected the recorded fixtures, found {names:?}"
    );
    let mut scenarios_modes = std::collections::BTreeSet::new();
    let (mut max_obs, mut max_rew) = (0.0f32, 0.0f32);
    for name in &names {
        let f = Fixture::load(&dir(), name).unwrap();
        let mut env = build(&f);
        let spec = env.spec().clone();
        scenarios_modes.insert((spec.id.clone(), spec.agents[0].action.continuous.is_some()));
        let actions = f.actions(&spec).unwrap();
        let expected = f.expected(&spec).unwrap();
        assert_eq!(expected.len(), actions.len() + 1, "{name}: steps");
        assert!(actions.len() >= 25, "{name}: short episode");
        env.set_state(&f.state).unwrap();
        let got = fixtures::replay(env.as_mut(), &actions).unwrap();
        for (t, (g, e)) in got.iter().zip(&expected).enumerate() {
            for i in 0..spec.n_agents() {
                let who = &spec.agents[i].name;
                max_rew = max_rew.max((g.rewards[i] - e.rewards[i]).abs());
                assert!(
                    (g.rewards[i] - e.rewards[i]).abs() <= TOL,
                    "{name}: step {t}, {who}: reward {} vs mpe2 {}",
                    g.rewards[i],
                    e.rewards[i]
                );
                assert_eq!(
                    g.observations[i].len(),
                    e.observations[i].len(),
                    "{name}: obs dim"
                );
                for (k, (a, b)) in g.observations[i].iter().zip(&e.observations[i]).enumerate() {
                    max_obs = max_obs.max((a - b).abs());
                    assert!(
                        (a - b).abs() <= TOL,
                        "{name}: step {t}, {who}: o{k} = {a} vs mpe2 {b}"
                    );
                }
            }
        }
        assert!(
            env.is_finished(),
            "{name}: truncated after max_cycles like mpe2"
        );
    }
    eprintln!(
        "{} fixtures: max |obs - mpe2| = {max_obs:e}, max |reward - mpe2| = {max_rew:e}",
        names.len()
    );
    // All three scenarios in both action modes.
    assert_eq!(scenarios_modes.len(), 6, "{scenarios_modes:?}");
}

/// `reset(seed)` draws exactly mpe2's initial state for `env.reset(seed=seed)`.
#[test]
fn reset_seed_gives_mpe2_initial_state() {
    let mut checked = 0;
    for name in fixtures::list(&dir()).unwrap() {
        let f = Fixture::load(&dir(), &name).unwrap();
        let from_seed = f.meta.extra.get("state_from_seed") == Some(&serde_json::Value::Bool(true));
        if !from_seed {
            continue;
        }
        let mut env = build(&f);
        env.reset(f.meta.seed.expect("seeded fixture")).unwrap();
        assert_eq!(env.state(), f.state, "{name}: initial state from seed");
        checked += 1;
    }
    assert!(checked >= 18, "only {checked} seeded fixtures");
}

/// The fixtures exercise what they are meant to: contacts, collision and tag rewards, boundary.
#[test]
fn fixtures_cover_collisions_and_boundary() {
    let mut spread_collision = false;
    let mut tag_hit = false;
    let mut tag_boundary_exp = false;
    for name in fixtures::list(&dir()).unwrap() {
        let f = Fixture::load(&dir(), &name).unwrap();
        let mut env = build(&f);
        let spec = env.spec().clone();
        env.set_state(&f.state).unwrap();
        for joint in f.actions(&spec).unwrap() {
            env.step(&joint).unwrap();
            for i in 0..spec.n_agents() {
                let c = env.reward_components(i);
                match spec.id.as_str() {
                    "mpe/simple_spread" => spread_collision |= c[1] < 0.0,
                    "mpe/simple_tag" => {
                        tag_hit |= c[0] != 0.0;
                        tag_boundary_exp |= c[1] < -1.0;
                    }
                    _ => {}
                }
            }
        }
    }
    assert!(spread_collision && tag_hit && tag_boundary_exp);
}
