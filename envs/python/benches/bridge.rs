//! Bridge speed, in one process:
//!
//! 1. the bridge's overhead per step: the same episodes (same seeds, same actions) stepped through
//!    `PyEnv` from Rust, and by a pure-Python loop on the same env object (`env.reset(seed=s)`,
//!    `env.step(actions)` with the actions already built as Python dicts of numpy arrays/ints, so
//!    the Python side pays no conversion at all: the strictest comparison);
//! 2. the Rust MPE port (`eftb-mpe`) on the same episodes, against that mpe2 loop;
//! 3. `fork` (deepcopy) cost, and highway-env's step through the bridge vs pure Python.
//!
//! Times are this thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`, which Python's `time.thread_time`
//! reads too), so other processes on a busy machine do not inflate them. Within a round the two
//! loops alternate episode by episode (the order flips every episode), so drift hits both alike;
//! figures are medians over rounds.
//!
//!     scripts/setup-python.sh
//!     cargo bench -p eftb-python --features python --bench bridge
//!
//! `EFTB_BENCH_ROUNDS` (default 7) and `EFTB_BENCH_EPISODES` (default 40) scale it.

use std::ffi::CString;

use eftb_api::conformance::{random_actions, CheckRng};
use eftb_api::{Action, Env, Params};
use eftb_python::pyo3::prelude::*;
use eftb_python::pyo3::types::{PyDict, PyList, PyModule, PyTuple};
use eftb_python::PyEnv;

const PURE: &str = r#"
import copy
import time

import eftb_bridge


def pure_episode(env, seed, steps):
    """One episode, timed on this thread's CPU clock (the clock the Rust side uses)."""
    t0 = time.thread_time()
    env.reset(seed=seed)
    for actions in steps:
        env.step(actions)
    return time.thread_time() - t0


def time_deepcopy(env, reps):
    t0 = time.thread_time()
    for _ in range(reps):
        copy.deepcopy(env, eftb_bridge._render_memo(env))
    return (time.thread_time() - t0) / reps
"#;

/// This thread's CPU time in seconds.
fn cpu_now() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the pointer it is given.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID) failed");
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// One agent's action as the Python env takes it: a float32 numpy array (built before timing) or
/// an int; a joint action is a dict by agent name (PettingZoo) or a tuple (highway-env).
fn to_python_actions<'py>(
    py: Python<'py>,
    names: &[String],
    actions: &[Action],
    as_dict: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let np = PyModule::import(py, "numpy")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("dtype", np.getattr("float32")?)?;
    let values = PyList::empty(py);
    for a in actions {
        if a.continuous.is_empty() {
            values.append(a.discrete.unwrap_or(0))?;
        } else {
            values.append(np.call_method("array", (a.continuous.clone(),), Some(&kwargs))?)?;
        }
    }
    if as_dict {
        let d = PyDict::new(py);
        for (name, v) in names.iter().zip(values.iter()) {
            d.set_item(name, v)?;
        }
        Ok(d.into_any())
    } else {
        Ok(PyTuple::new(py, values.iter())?.into_any())
    }
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(|a, b| a.total_cmp(b));
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

struct Episodes {
    seeds: Vec<u64>,
    actions: Vec<Vec<Vec<Action>>>,
    steps: usize,
}

fn draw_episodes(env: &mut dyn Env, episodes: usize, seed: u64) -> Episodes {
    let mut rng = CheckRng::new(seed);
    let (mut seeds, mut actions, mut steps) = (Vec::new(), Vec::new(), 0);
    for _ in 0..episodes {
        let s = rng.next_u64() >> 20;
        env.reset(s).unwrap();
        let mut ep = Vec::new();
        while !env.is_finished() {
            let a = random_actions(env, &mut rng);
            env.step(&a).unwrap();
            ep.push(a);
        }
        steps += ep.len();
        seeds.push(s);
        actions.push(ep);
    }
    Episodes {
        seeds,
        actions,
        steps,
    }
}

/// One episode through a Rust `Env` (the bridge or the port), reading every observation after
/// every step as a learner would; CPU seconds.
fn rust_episode(env: &mut dyn Env, seed: u64, ep: &[Vec<Action>], obs: &mut [Vec<f32>]) -> f64 {
    let t0 = cpu_now();
    env.reset(seed).unwrap();
    for a in ep {
        env.step(a).unwrap();
        for (i, o) in obs.iter_mut().enumerate() {
            env.observe(i, o);
        }
    }
    cpu_now() - t0
}

/// The pure-Python side: the episodes' joint actions as Python objects, and the timing module.
struct Pure {
    module: Py<PyModule>,
    episodes: Vec<Py<PyList>>,
}

fn pure_setup(env: &PyEnv, eps: &Episodes, as_dict: bool) -> Pure {
    let names: Vec<String> = env.spec().agents.iter().map(|a| a.name.clone()).collect();
    Python::attach(|py| -> PyResult<Pure> {
        let code = CString::new(PURE).expect("no NUL");
        let module = PyModule::from_code(py, &code, c"eftb_bench_pure.py", c"eftb_bench_pure")?;
        let mut episodes = Vec::new();
        for ep in &eps.actions {
            let steps = PyList::empty(py);
            for a in ep {
                steps.append(to_python_actions(py, &names, a, as_dict)?)?;
            }
            episodes.push(steps.unbind());
        }
        Ok(Pure {
            module: module.unbind(),
            episodes,
        })
    })
    .unwrap()
}

fn pure_episode(env: &PyEnv, pure: &Pure, seed: u64, e: usize) -> f64 {
    env.with_python_env(|py, py_env| {
        pure.module
            .bind(py)
            .getattr("pure_episode")?
            .call1((py_env, seed, pure.episodes[e].bind(py)))?
            .extract()
    })
    .unwrap()
}

/// Per-step CPU seconds (pure Python, bridge) over `rounds`, medians.
fn compare(env: &mut PyEnv, eps: &Episodes, as_dict: bool, rounds: usize) -> (f64, f64, f64) {
    let pure = pure_setup(env, eps, as_dict);
    let mut obs: Vec<Vec<f32>> = env
        .spec()
        .agents
        .iter()
        .map(|a| vec![0.0; a.observation.dim()])
        .collect();
    let (mut py_t, mut br_t, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    for r in 0..=rounds {
        let (mut py_s, mut br_s) = (0.0, 0.0);
        for (e, (&seed, ep)) in eps.seeds.iter().zip(&eps.actions).enumerate() {
            if (e + r) % 2 == 0 {
                py_s += pure_episode(env, &pure, seed, e);
                br_s += rust_episode(env, seed, ep, &mut obs);
            } else {
                br_s += rust_episode(env, seed, ep, &mut obs);
                py_s += pure_episode(env, &pure, seed, e);
            }
        }
        if r == 0 {
            continue; // warm-up round
        }
        py_t.push(py_s / eps.steps as f64);
        br_t.push(br_s / eps.steps as f64);
        ratio.push(br_s / py_s);
    }
    (median(py_t), median(br_t), median(ratio))
}

fn fork_cost(env: &PyEnv, reps: usize) -> (f64, f64) {
    let t0 = cpu_now();
    for _ in 0..reps {
        std::hint::black_box(env.fork());
    }
    let bridge = (cpu_now() - t0) / reps as f64;
    let pure = env
        .with_python_env(|py, e| {
            let code = CString::new(PURE).expect("no NUL");
            let m = PyModule::from_code(py, &code, c"eftb_bench_pure.py", c"eftb_bench_pure")?;
            m.getattr("time_deepcopy")?.call1((e, reps))?.extract()
        })
        .unwrap();
    (bridge, pure)
}

fn params(pairs: &[(&str, &str)]) -> Params {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

fn main() {
    let rounds = env_usize("EFTB_BENCH_ROUNDS", 7);
    let episodes = env_usize("EFTB_BENCH_EPISODES", 40);
    println!(
        "eftb-python bridge bench: {rounds} rounds (+1 warm-up) of {episodes} episodes per loop; \
         CPU time per step, medians"
    );
    println!(
        "{:<44} {:>10} {:>10} {:>9} {:>10} {:>8}",
        "env", "python us", "bridge us", "overhead", "port us", "port x"
    );
    let cases = [
        ("pz/mpe2.simple_spread_v3", eftb_mpe::Kind::Spread),
        ("pz/mpe2.simple_adversary_v3", eftb_mpe::Kind::Adversary),
        ("pz/mpe2.simple_tag_v3", eftb_mpe::Kind::Tag),
    ];
    for (id, kind) in cases {
        for cont in ["false", "true"] {
            let p = params(&[("continuous_actions", cont)]);
            let mut env = eftb_python::make_py(id, &p).unwrap();
            let mut port = eftb_mpe::make(kind, &p).unwrap();
            let eps = draw_episodes(&mut env, episodes, 17);
            let (py_m, br_m, ratio) = compare(&mut env, &eps, true, rounds);
            let mut obs: Vec<Vec<f32>> = port
                .spec()
                .agents
                .iter()
                .map(|a| vec![0.0; a.observation.dim()])
                .collect();
            let mut port_t = Vec::new();
            for _ in 0..rounds {
                let mut s = 0.0;
                for (&seed, ep) in eps.seeds.iter().zip(&eps.actions) {
                    s += rust_episode(&mut port, seed, ep, &mut obs);
                }
                port_t.push(s / eps.steps as f64);
            }
            let port_m = median(port_t);
            println!(
                "{:<44} {:>10.2} {:>10.2} {:>8.1}% {:>10.3} {:>7.0}x",
                format!("{id} continuous={cont}"),
                py_m * 1e6,
                br_m * 1e6,
                (ratio - 1.0) * 100.0,
                port_m * 1e6,
                py_m / port_m
            );
        }
    }

    // highway-env: Python dominates; fewer, longer steps.
    let hp = params(&[("controlled_vehicles", "3"), ("duration", "10")]);
    let mut hw = eftb_python::make_py("highway/highway-fast-v0", &hp).unwrap();
    let eps = draw_episodes(&mut hw, 4, 5);
    let (py_m, br_m, ratio) = compare(&mut hw, &eps, false, 3);
    println!(
        "{:<44} {:>10.0} {:>10.0} {:>8.1}%   (the bridge also scores each vehicle)",
        "highway/highway-fast-v0 controlled_vehicles=3",
        py_m * 1e6,
        br_m * 1e6,
        (ratio - 1.0) * 100.0
    );

    println!();
    println!(
        "{:<44} {:>10} {:>12}",
        "fork (CPU us per fork)", "bridge", "deepcopy only"
    );
    let mut spread = eftb_python::make_py("pz/mpe2.simple_spread_v3", &Params::new()).unwrap();
    spread.reset(1).unwrap();
    let (b, p) = fork_cost(&spread, 200);
    println!(
        "{:<44} {:>10.1} {:>12.1}",
        "pz/mpe2.simple_spread_v3",
        b * 1e6,
        p * 1e6
    );
    hw.reset(1).unwrap();
    let (b, p) = fork_cost(&hw, 50);
    println!(
        "{:<44} {:>10.1} {:>12.1}",
        "highway/highway-fast-v0 controlled_vehicles=3",
        b * 1e6,
        p * 1e6
    );
}
