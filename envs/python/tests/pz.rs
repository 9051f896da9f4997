//! The generic PettingZoo backend, live against mpe2 and a small test env of our own.
#![cfg(feature = "python")]

mod common;
use common::{make_err, params};

use std::path::Path;

use eftb_api::conformance::{self, CheckRng};
use eftb_api::{Action, Env, EnvError, Params};
use eftb_python::pyo3::prelude::*;
use eftb_python::pyo3::types::PyDict;

fn test_envs() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python");
    eftb_python::add_python_path(&dir).unwrap();
}

const MPE: [&str; 3] = [
    "pz/mpe2.simple_spread_v3",
    "pz/mpe2.simple_adversary_v3",
    "pz/mpe2.simple_tag_v3",
];

#[test]
fn mpe2_spaces_map_onto_the_contract() {
    for id in MPE {
        for cont in ["false", "true"] {
            let env = eftb_python::make(id, &params(&[("continuous_actions", cont)])).unwrap();
            let spec = env.spec();
            assert_eq!(spec.reward_components, ["reward"]);
            assert_eq!(spec.max_steps, 25);
            for a in &spec.agents {
                assert_eq!(a.default_character, [1.0]);
                if cont == "true" {
                    let b = a.action.continuous.as_ref().unwrap();
                    assert_eq!(
                        (b.low.as_slice(), b.high.as_slice()),
                        (&[0.0; 5][..], &[1.0; 5][..])
                    );
                    assert!(a.action.discrete.is_none());
                    assert_eq!(env.null_action(0), Action::continuous(vec![0.0; 5]));
                } else {
                    assert_eq!(a.action.discrete.unwrap().n, 5);
                    assert!(a.action.continuous.is_none());
                    assert_eq!(env.null_action(0), Action::discrete(0));
                }
            }
        }
    }
    let tag = eftb_python::make(MPE[2], &Params::new()).unwrap();
    let teams: Vec<&str> = tag.spec().agents.iter().map(|a| a.team.as_str()).collect();
    assert_eq!(teams, ["adversary", "adversary", "adversary", "agent"]);
    let dims: Vec<usize> = tag
        .spec()
        .agents
        .iter()
        .map(|a| a.observation.dim())
        .collect();
    assert_eq!(dims, [16, 16, 16, 14]);
}

#[test]
fn mpe2_conforms_except_json_state() {
    for id in MPE {
        for cont in ["false", "true"] {
            let mut env = eftb_python::make(id, &params(&[("continuous_actions", cont)])).unwrap();
            let env = env.as_mut();
            conformance::check_all_with(env, 5, conformance::Checks { restorable: false });
            let state = env.state();
            let err = env.set_state(&state).unwrap_err();
            assert!(err.to_string().contains("cannot restore a state"), "{err}");
        }
    }
}

/// The bridge's default reward against an independent run of the same PettingZoo env, built and
/// stepped directly in Python with the same seed and actions (not the bridge's own copy of the
/// native reward, which equals the default one by construction).
#[test]
fn rewards_are_the_envs_own() {
    for id in MPE {
        let module = id.trim_start_matches("pz/");
        let mut env = eftb_python::make_py(id, &params(&[("continuous_actions", "true")])).unwrap();
        env.reset(11).unwrap();
        let names: Vec<String> = env.spec().agents.iter().map(|a| a.name.clone()).collect();
        let direct: Py<PyAny> = Python::attach(|py| -> PyResult<Py<PyAny>> {
            let kwargs = PyDict::new(py);
            kwargs.set_item("continuous_actions", true)?;
            let pe = py
                .import(module)?
                .getattr("parallel_env")?
                .call((), Some(&kwargs))?;
            let kw = PyDict::new(py);
            kw.set_item("seed", 11)?;
            pe.call_method("reset", (), Some(&kw))?;
            Ok(pe.unbind())
        })
        .unwrap();
        let mut rng = CheckRng::new(11);
        let mut nonzero = false;
        while !env.is_finished() {
            let a = conformance::random_actions(&env, &mut rng);
            env.step(&a).unwrap();
            let theirs: Vec<f64> = Python::attach(|py| -> PyResult<Vec<f64>> {
                let np = py.import("numpy")?;
                let acts = PyDict::new(py);
                for (name, act) in names.iter().zip(&a) {
                    let arr = np.call_method1("array", (act.continuous.clone(), "float32"))?;
                    acts.set_item(name, arr)?;
                }
                let out = direct.bind(py).call_method1("step", (acts,))?;
                let rewards = out.get_item(1)?;
                names
                    .iter()
                    .map(|n| rewards.get_item(n)?.extract::<f64>())
                    .collect()
            })
            .unwrap();
            for (i, r) in theirs.iter().enumerate() {
                assert_eq!(env.default_reward(i), *r as f32, "{id} agent {i}");
                nonzero |= *r != 0.0;
            }
        }
        assert!(nonzero, "{id}: every reward was zero");
        assert_eq!(env.step_count(), 25);
        assert!((0..env.n_agents()).all(|i| env.status(i).truncated && !env.status(i).terminated));
    }
}

#[test]
fn observations_are_the_envs_own() {
    // Reset the same way in Python directly and compare agent 0's observation bit for bit.
    let mut env = eftb_python::make_py(MPE[0], &Params::new()).unwrap();
    env.reset(42).unwrap();
    let direct: Vec<f32> = env
        .with_python_env(|py, e| {
            let kwargs = PyDict::new(py);
            kwargs.set_item("seed", 42)?;
            let (obs, _info): (Bound<'_, PyDict>, Bound<'_, PyAny>) =
                e.call_method("reset", (), Some(&kwargs))?.extract()?;
            obs.get_item("agent_0")?
                .expect("agent_0")
                .call_method0("tolist")?
                .extract()
        })
        .unwrap();
    // The env was just reset to the same seed by hand; our cached observation is from ours.
    let mut mine = vec![0.0; 18];
    env.observe(0, &mut mine);
    assert_eq!(mine, direct);
}

#[test]
fn unknown_and_bad_parameters_are_named() {
    let err = make_err(MPE[0], &params(&[("M", "3")]));
    match &err {
        EnvError::UnknownParameter { name, allowed } => {
            assert_eq!(name, "M");
            assert!(allowed.contains("local_ratio") && allowed.contains("bridge.max_steps"));
        }
        other => panic!("{other}"),
    }
    let err = make_err(MPE[0], &params(&[("bridge.gamma", "2")]));
    assert!(matches!(err, EnvError::InvalidParameter { ref name, .. } if name == "bridge.gamma"));
    let err = make_err(MPE[0], &params(&[("bridge.turbo", "1")]));
    assert!(matches!(err, EnvError::UnknownParameter { .. }), "{err}");
    // A documented range is checked in Rust (mpe2 itself would fail an assert with a
    // traceback), also when the constructor is named explicitly.
    for id in [MPE[0], "pz/mpe2.simple_spread_v3:parallel_env"] {
        let err = make_err(id, &params(&[("local_ratio", "2.0")]));
        assert_eq!(
            err.to_string(),
            "parameter 'local_ratio' = '2.0' is invalid: a real in [0, 1]"
        );
    }
    // A module that does not exist.
    let err = make_err("pz/no_such_module_here", &Params::new());
    assert!(err.to_string().contains("ModuleNotFoundError"), "{err}");
}

#[test]
fn generic_spaces_reshape_and_convert() {
    test_envs();
    let err = make_err("pz/eftb_test_envs:counter", &Params::new());
    assert!(err.to_string().contains("bridge.max_steps"), "{err}");
    let mut env = eftb_python::make_py(
        "pz/eftb_test_envs:counter",
        &params(&[("bridge.max_steps", "8")]),
    )
    .unwrap();
    let spec = env.spec().clone();
    assert_eq!(spec.agents[0].action.continuous_dim(), 4);
    let d = spec.agents[1].action.discrete.unwrap();
    assert_eq!((d.min(), d.max()), (-1, 1));
    assert_eq!(spec.agents[1].observation.low, [-10.0, -10.0]);
    assert_eq!(env.null_action(1), Action::discrete(-1));
    assert_eq!(spec.agents[0].team, "mover");
    env.reset(3).unwrap();
    let acts = [
        Action::continuous(vec![0.5, -0.25, 0.125, 0.0]),
        Action::discrete(1),
    ];
    env.step(&acts).unwrap();
    assert_eq!(env.reward_components(0), [0.375]);
    assert_eq!(env.reward_components(1), [1.0]);
    let mut o = vec![0.0; 3];
    env.observe(0, &mut o);
    assert_eq!(&o[..2], &[1.0, 0.375]);
    // No state_space: the global state is the observations concatenated.
    assert_eq!(spec.global_state_dim, None);
    conformance::check_all_with(&mut env, 9, conformance::Checks { restorable: false });
}

/// Parameters `eftb envs` documents as positive integers are checked in Rust: a clear error
/// naming the parameter, no Python traceback.
#[test]
fn documented_ranges_are_checked_before_python() {
    for (id, key) in [
        ("pz/mpe2.simple_spread_v3", "N"),
        ("pz/mpe2.simple_adversary_v3", "N"),
        ("pz/mpe2.simple_tag_v3", "num_good"),
        ("pz/mpe2.simple_tag_v3", "max_cycles"),
    ] {
        let err = match eftb_python::make(id, &params(&[(key, "0")])) {
            Ok(_) => panic!("{id}: {key}=0 accepted"),
            Err(e) => e.to_string(),
        };
        assert_eq!(
            err,
            format!("parameter '{key}' = '0' is invalid: a positive integer"),
            "{id}"
        );
    }
}

#[test]
fn agents_leaving_and_terminating_are_tracked() {
    test_envs();
    let p = params(&[
        ("bridge.max_steps", "8"),
        ("stop_at", "2"),
        ("leave_at", "5"),
    ]);
    let mut env = eftb_python::make_py("pz/eftb_test_envs:counter", &p).unwrap();
    env.reset(0).unwrap();
    let acts = [Action::continuous(vec![1.0; 4]), Action::discrete(1)];
    env.step(&acts).unwrap();
    env.step(&acts).unwrap();
    assert!(env.status(0).terminated);
    assert!(!env.status(1).done());
    // A done agent's action is ignored (its null action goes nowhere) and it earns nothing.
    env.step(&acts).unwrap();
    assert_eq!(env.reward_components(0), [0.0]);
    assert_eq!(env.reward_components(1), [1.0]);
    env.step(&acts).unwrap();
    env.step(&acts).unwrap();
    // picker was removed at step 5 without a flag: counted as terminated, episode over.
    assert!(env.status(1).terminated);
    assert!(env.is_finished());
    assert_eq!(env.step(&acts), Err(EnvError::EpisodeFinished));
}

#[test]
fn python_exceptions_stay_contained() {
    test_envs();
    let p = params(&[("bridge.max_steps", "8"), ("fail_at", "2")]);
    let mut env = eftb_python::make("pz/eftb_test_envs:counter", &p).unwrap();
    let mut healthy = eftb_python::make(MPE[0], &Params::new()).unwrap();
    healthy.reset(1).unwrap();
    env.reset(0).unwrap();
    let acts = [Action::continuous(vec![0.0; 4]), Action::discrete(0)];
    env.step(&acts).unwrap();
    env.step(&acts).unwrap();
    let err = env.step(&acts).unwrap_err();
    let text = err.to_string();
    eprintln!("{text}");
    assert!(matches!(err, EnvError::Backend(_)));
    assert!(text.contains("RuntimeError: boom at step 2"), "{text}");
    assert!(
        text.contains("Traceback") && text.contains("eftb_test_envs.py"),
        "{text}"
    );
    assert!(text.contains("step 2"), "{text}");
    // The broken env keeps refusing, with the same error, and so does a fork of it.
    assert_eq!(env.step(&acts).unwrap_err(), err);
    let mut twin = env.fork();
    assert!(twin.step(&acts).unwrap_err().to_string().contains("boom"));
    // Other environments in the process are unaffected.
    healthy
        .step(&[
            Action::discrete(1),
            Action::discrete(2),
            Action::discrete(3),
        ])
        .unwrap();
    // A successful reset recovers.
    env.reset(0).unwrap();
    env.step(&acts).unwrap();
}

#[test]
fn fork_of_mpe2_is_independent_and_identical() {
    let mut env = eftb_python::make(MPE[2], &params(&[("continuous_actions", "true")])).unwrap();
    env.reset(8).unwrap();
    let mut rng = CheckRng::new(1);
    for _ in 0..5 {
        let a = conformance::random_actions(env.as_ref(), &mut rng);
        env.step(&a).unwrap();
    }
    let mut fork = env.fork();
    let mut fork2 = fork.fork();
    for _ in 0..10 {
        let a = conformance::random_actions(env.as_ref(), &mut rng);
        env.step(&a).unwrap();
        fork.step(&a).unwrap();
        assert_eq!(
            conformance::snapshot(env.as_ref()),
            conformance::snapshot(fork.as_ref())
        );
    }
    // The second-generation fork was not moved by either.
    assert_eq!(fork2.step_count(), 5);
    let a = conformance::random_actions(fork2.as_ref(), &mut rng);
    fork2.step(&a).unwrap();
    assert_eq!(env.step_count(), 15);
}
