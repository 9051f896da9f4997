//! The Rust ceiling for `VecEnv`: env-steps/s of simple_spread stepped directly (no Python),
//! one thread, the same work per env-step as `VecEnv.step` (step, every reward and status,
//! every observation). `cargo run --release --example raw_step` in bindings/python.
use eftb_api::{Action, Env, Params};
use std::time::Instant;

fn main() {
    let mut p = Params::new();
    if std::env::args().any(|a| a == "--continuous") {
        p.insert("continuous_actions".into(), "true".into());
    }
    let copies = 1024;
    let mut envs: Vec<Box<dyn Env>> = (0..copies)
        .map(|e| {
            let mut env = _eftb::build("mpe/simple_spread", &p).expect("builds");
            env.reset(e as u64).expect("resets");
            env
        })
        .collect();
    let n = envs[0].n_agents();
    let acts: Vec<Action> = (0..n).map(|i| envs[0].null_action(i)).collect();
    let mut obs = vec![0.0f32; 18];
    let steps = 400;
    let mut sink = 0.0f32;
    let t0 = Instant::now();
    for _ in 0..steps {
        for (e, env) in envs.iter_mut().enumerate() {
            if env.is_finished() {
                env.reset(e as u64).expect("resets");
            }
            env.step(&acts).expect("steps");
            for i in 0..n {
                sink += env.default_reward(i);
                env.observe(i, &mut obs);
                sink += obs[0];
            }
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{:.3e} env-steps/s (one thread, {} copies; checksum {sink})",
        (steps * copies) as f64 / dt,
        copies
    );
}
