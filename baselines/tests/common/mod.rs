//! What the learning tests measure a trained policy against on `toy/line`: a scripted policy
//! that knows the task (each agent drives toward its goal at the speed that is best for its
//! character in one step, `c_1 / (2 c_2)` capped at 1, stops on the goal, never boosts), over
//! the same episodes and characters as the evaluation.
#![allow(dead_code)]

pub mod memory;
pub mod spread;

use eftb_api::toy::LineWorld;
use eftb_api::{Action, Env};
use eftb_baselines::runner::{run_episode, PolicyAgent};
use eftb_baselines::Policy;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The scripted policy's velocity for an agent `d = goal - x` from its goal with character
/// `c` (`[progress weight, effort weight]`): a step at speed `s` earns `c_1 s - c_2 s^2`
/// (progress `10 * 0.1 s` against effort `s^2`), best at `s = c_1 / (2 c_2)`; capped at 1, and
/// at `10 |d|` so that it stops on the goal (`0.1 v` per step).
pub fn scripted_velocity(d: f32, c: &[f32]) -> f32 {
    let best = if c[1] > 0.0 { c[0] / (2.0 * c[1]) } else { 1.0 };
    let s = best.min(1.0).min(10.0 * d.abs()).max(0.0);
    s * d.signum()
}

/// The scripted policy's mean return per agent over episodes reset from `10_000 + k` for
/// each `k`-th entry of `chars` (that episode's characters, one per agent), `steps` long,
/// rewards weighted as `reward_with` does.
pub fn scripted_return(env: &mut LineWorld, chars: &[Vec<Vec<f32>>], steps: usize) -> f32 {
    let n = env.n_agents();
    let mut obs = vec![0f32; env.spec().agents[0].observation.dim()];
    let mut total = 0.0;
    for (k, ch) in chars.iter().enumerate() {
        env.reset(10_000 + k as u64).unwrap();
        for _ in 0..steps {
            if env.is_finished() {
                break;
            }
            let acts: Vec<Action> = (0..n)
                .map(|i| {
                    env.observe(i, &mut obs);
                    Action::new(vec![scripted_velocity(obs[0], &ch[i])], Some(0))
                })
                .collect();
            env.step(&acts).unwrap();
            for (i, c) in ch.iter().enumerate() {
                total += env.reward_with(i, c) / n as f32;
            }
        }
    }
    total / chars.len() as f32
}

/// Whether `trained` closes at least `fraction` of the gap from `random` to `scripted`.
pub fn closes_gap(trained: f32, random: f32, scripted: f32, fraction: f32) -> bool {
    trained - random >= fraction * (scripted - random)
}

/// Mean per-agent return of `policy` (deterministic) over 20 fixed episodes of `toy/line` (two
/// agents, 25 steps, the default character `[1, 0.1]`).
pub fn line_return(policy: &dyn Policy, env: &mut LineWorld) -> f32 {
    let chars = vec![vec![1.0, 0.1]; 2];
    let mut agent = PolicyAgent::new(policy);
    (0..20)
        .map(|k| {
            let out = run_episode(env, 10_000 + k, 25, &chars, &mut agent).unwrap();
            out.mean_return()
        })
        .sum::<f32>()
        / 20.0
}

/// Mean per-agent return of uniformly random hybrid actions on the same 20 episodes.
pub fn line_random_return(env: &mut LineWorld) -> f32 {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut total = 0.0;
    for k in 0..20u64 {
        env.reset(10_000 + k).unwrap();
        while !env.is_finished() {
            let acts: Vec<Action> = (0..2)
                .map(|_| Action::new(vec![rng.gen_range(-1.0..1.0)], Some(rng.gen_range(0..2))))
                .collect();
            env.step(&acts).unwrap();
            for i in 0..2 {
                total += env.reward_with(i, &[1.0, 0.1]) / 2.0;
            }
        }
    }
    total / 20.0
}
