//! Appendix H's behaviour trends of a trained driving policy: sweep one character component
//! at a time (the others at the middle of the training space), every agent of `driving/ring`
//! sharing the swept character, and measure each agent's mean speed, mean gap to the follower
//! in its lane, and lane changes per 1000 steps.
//!
//! `cargo run --release --example appendix_h -- CHECKPOINT STEPS SEEDS > results/driving/appendix_h.csv`

use anyhow::{Context, Result};
use eftb::eft::Checkpoint;
use eftb_api::Env;
use eftb_baselines::Scratch;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let ck = Checkpoint::load(std::path::Path::new(args.get(1).context("CHECKPOINT")?))?;
    let steps: usize = args.get(2).map_or(Ok(1000), |s| s.parse())?;
    let seeds: u64 = args.get(3).map_or(Ok(3), |s| s.parse())?;
    let params = eftb_api::Params::new();
    let mut env = eftb_driving::build(&ck.env.id, &params)?;
    ck.check_env(env.spec(), &[])?;
    let road = env.road();
    let policy = ck.load_policy()?;
    let (lo, hi) = ck
        .character_space
        .as_ref()
        .context("the checkpoint records no character space (train with --algo eft)")?
        .bounds();
    let mid: Vec<f32> = lo.iter().zip(&hi).map(|(l, h)| 0.5 * (l + h)).collect();
    let n = env.n_agents();
    let v_star = env.target_speed(0);
    println!("component,value,c_1,c_2,c_3,seed,mean_speed,mean_abs_speed_error,follower_gap_m,lane_changes_per_1000");
    let mut scratch = Scratch::default();
    let mut o = vec![0.0; 14];
    for k in 0..3 {
        for s in 0..5 {
            let mut c = mid.clone();
            c[k] = lo[k] + (hi[k] - lo[k]) * s as f32 / 4.0;
            for seed in 0..seeds {
                env.reset(1000 + seed)?;
                let (mut speed, mut err, mut gap, mut lcs) = (0.0f64, 0.0f64, 0.0f64, 0usize);
                let mut lanes: Vec<usize> = env.vehicles().iter().take(n).map(|v| v.lane).collect();
                for _ in 0..steps {
                    let acts: Vec<_> = (0..n)
                        .map(|i| {
                            env.observe(i, &mut o);
                            policy.act(i, &o, &c, None, &mut scratch)
                        })
                        .collect();
                    env.step(&acts)?;
                    for (i, lane) in lanes.iter_mut().enumerate() {
                        let v = &env.vehicles()[i];
                        speed += v.speed;
                        err += (v.speed - v_star).abs();
                        env.observe(i, &mut o);
                        gap += o[11] as f64 * road.length;
                        if v.lane != *lane {
                            lcs += 1;
                            *lane = v.lane;
                        }
                    }
                }
                let m = (steps * n) as f64;
                println!(
                    "{},{},{},{},{},{},{:.4},{:.4},{:.3},{:.3}",
                    k + 1,
                    c[k],
                    c[0],
                    c[1],
                    c[2],
                    seed,
                    speed / m,
                    err / m,
                    gap / m,
                    lcs as f64 / n as f64 * 1000.0 / steps as f64
                );
            }
        }
    }
    Ok(())
}
