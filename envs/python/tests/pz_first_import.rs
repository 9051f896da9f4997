//! Several threads building PettingZoo envs at once, before any of their packages is imported.
//! pettingzoo 1.27 has circular imports (utils <-> env_registry); two threads importing it at once
//! used to get each other's half-initialised module ("cannot import name 'aec_to_parallel' from
//! partially initialized module") — the CI failure of stop 19. Its own test binary: the imports
//! must be the process's first.
#![cfg(feature = "python")]

mod common;
use common::params;
use eftb_api::Env;

use std::path::Path;
use std::sync::{Arc, Barrier};

#[test]
fn concurrent_first_builds_all_succeed() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python");
    eftb_python::add_python_path(&dir).unwrap();
    let ids = [
        "pz/eftb_test_envs:counter",
        "pz/mpe2.simple_tag_v3",
        "pz/mpe2.simple_spread_v3",
        "pz/eftb_test_envs:counter",
        "pz/mpe2.simple_adversary_v3",
        "pz/mpe2.simple_tag_v3",
    ];
    let barrier = Arc::new(Barrier::new(ids.len()));
    let handles: Vec<_> = ids
        .iter()
        .map(|&id| {
            let barrier = Arc::clone(&barrier);
            std::thread::spawn(move || {
                barrier.wait();
                let p = if id.contains("counter") {
                    params(&[("bridge.max_steps", "8")])
                } else {
                    params(&[])
                };
                eftb_python::make_py(id, &p)
                    .map(|env| env.spec().agents.len())
                    .map_err(|e| format!("{id}: {e}"))
            })
        })
        .collect();
    for h in handles {
        let agents = h.join().expect("no panic").unwrap();
        assert!(agents >= 2);
    }
}
