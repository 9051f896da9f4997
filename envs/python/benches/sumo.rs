//! `sumo/ring` env-steps per second through the bridge, next to `driving/ring`, in one sitting.
//!
//!     scripts/setup-python.sh
//!     cargo bench -p eftb-python --features python --bench sumo
//!
//! Each round builds both environments, resets them with the same seed and steps both through
//! the same random actions (every agent: acceleration in [-3, 3], lane change in {-1, 0, 1}) for
//! `EFTB_BENCH_STEPS` steps (default 1000), then drops them. Three clocks per environment:
//! wall time of the steps; this thread's CPU time (Rust, and for SUMO the Python/TraCI client);
//! and for SUMO the CPU time of the SUMO process itself (`getrusage(RUSAGE_CHILDREN)` after the
//! process has exited, so it includes SUMO's start, about 0.05 s, spread over the steps). On a
//! busy machine the CPU figures are the ones to compare. Medians over `EFTB_BENCH_ROUNDS`
//! rounds (default 5); the order of the two flips every round.

use std::time::Instant;

use eftb_api::conformance::{random_actions, CheckRng};
use eftb_api::{Action, Env, Params};

fn thread_cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec into the pointer it is given.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime failed");
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn children_cpu() -> f64 {
    // SAFETY: getrusage fills the struct it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut ru) };
    assert_eq!(rc, 0, "getrusage failed");
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(ru.ru_utime) + t(ru.ru_stime)
}

fn env_var(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// (wall s, thread CPU s, SUMO process CPU s) for `actions` from `reset(seed)`.
fn run(id: &str, seed: u64, actions: &[Vec<Action>]) -> (f64, f64, f64) {
    let horizon = (actions.len() + 1).to_string();
    let params: Params = [("horizon".to_string(), horizon)].into_iter().collect();
    let child0 = children_cpu();
    let (wall, cpu) = {
        let mut env = eftb_python::make(id, &params)
            .or_else(|_| eftb_driving::build(id, &params).map(|e| Box::new(e) as Box<dyn Env>))
            .unwrap_or_else(|e| panic!("{id}: {e}"));
        env.reset(seed).unwrap();
        let (w0, c0) = (Instant::now(), thread_cpu());
        for a in actions {
            env.step(a).unwrap();
        }
        (w0.elapsed().as_secs_f64(), thread_cpu() - c0)
    };
    (wall, cpu, children_cpu() - child0)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let steps = env_var("EFTB_BENCH_STEPS", 1000);
    let rounds = env_var("EFTB_BENCH_ROUNDS", 5);
    let ids = ["driving/ring", "sumo/ring"];
    let probe = eftb_driving::build("ring", &Params::new()).unwrap();
    let mut per: Vec<Vec<(f64, f64, f64)>> = vec![Vec::new(); 2];
    for r in 0..rounds {
        let mut rng = CheckRng::new(r as u64);
        let actions: Vec<Vec<Action>> = (0..steps)
            .map(|_| random_actions(&probe, &mut rng))
            .collect();
        let order = if r % 2 == 0 { [0, 1] } else { [1, 0] };
        for k in order {
            per[k].push(run(ids[k], r as u64, &actions));
        }
    }
    println!("{steps} steps x {rounds} rounds, 21 agents, random actions (medians)");
    println!(
        "env          | steps/s (wall) | us/step thread CPU | us/step SUMO CPU | steps/s (all CPU)"
    );
    for (k, id) in ids.iter().enumerate() {
        let wall = median(per[k].iter().map(|x| x.0).collect());
        let cpu = median(per[k].iter().map(|x| x.1).collect());
        let child = median(per[k].iter().map(|x| x.2).collect());
        let n = steps as f64;
        println!(
            "{id:12} | {:14.0} | {:18.1} | {:16.1} | {:17.0}",
            n / wall,
            1e6 * cpu / n,
            1e6 * child / n,
            n / (cpu + child)
        );
    }
}
