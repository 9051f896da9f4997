//! The MPE step's own speed: env-steps/s of simple_spread with no Python and no harness, one
//! thread, the same work per env-step as `eftb.VecEnv.step` (the action forces and physics, every
//! reward and status, every observation, auto-reset), through `Box<dyn Env>` as VecEnv holds
//! its copies. Actions are uniformly random, drawn ahead of time.
//!
//! `cargo run --release -p eftb-mpe --example raw_step -- [--copies 1024] [--steps 400] [--continuous]`
//!
//! Under callgrind (instruction counts are steadier than wall time on a loaded machine):
//! `valgrind --tool=callgrind target/release/examples/raw_step --steps 20`.
use eftb_api::conformance::{random_actions, CheckRng};
use eftb_api::{Action, Env};
use eftb_mpe::{Kind, MpeConfig, MpeEnv};
use std::time::Instant;

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    match args.iter().position(|a| a == name) {
        Some(i) => args
            .get(i + 1)
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{name} needs a positive integer")),
        None => default,
    }
}

fn main() {
    let continuous = std::env::args().any(|a| a == "--continuous");
    let copies = arg("--copies", 1024);
    let steps = arg("--steps", 400);
    let cfg = MpeConfig::default_for(Kind::Spread).continuous(continuous);
    const TABLE: usize = 64;
    let mut rng = CheckRng::new(7);
    let mut envs: Vec<Box<dyn Env>> = (0..copies)
        .map(|e| {
            let mut env: Box<dyn Env> = Box::new(MpeEnv::new(cfg.clone()));
            env.reset(e as u64).expect("resets");
            env
        })
        .collect();
    let table: Vec<Vec<Action>> = (0..TABLE)
        .map(|_| random_actions(envs[0].as_ref(), &mut rng))
        .collect();
    let n = envs[0].n_agents();
    let d = envs[0].spec().agents[0].observation.dim();
    let mut obs = vec![0.0f32; n * d];
    let mut episodes = vec![0u64; copies];
    let mut sink = 0.0f32;
    let t0 = Instant::now();
    for t in 0..steps {
        for (e, env) in envs.iter_mut().enumerate() {
            env.step(&table[(t + e) % TABLE]).expect("steps");
            for i in 0..n {
                sink += env.default_reward(i);
                sink += f32::from(u8::from(env.status(i).done()));
            }
            if env.is_finished() {
                episodes[e] += 1;
                env.reset(e as u64 + 1000 * episodes[e]).expect("resets");
            }
            for i in 0..n {
                env.observe(i, &mut obs[i * d..(i + 1) * d]);
            }
            sink += obs[1];
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{:.3e} env-steps/s (simple_spread N=3, {}, one thread, {copies} copies x {steps} steps; checksum {sink})",
        (steps * copies) as f64 / dt,
        if continuous { "continuous" } else { "discrete" },
    );
}
