//! How sensitive a trained driving policy's actions are to its observation and to its
//! character: what decides whether observation noise can be told apart from a change of
//! character (issue 13, item 5: inference under noise).
//!
//! Rolls `driving/ring` out with the policy (every agent a character drawn from the checkpoint's
//! space, one per episode), and at every 10th step, for every agent, measures by central finite
//! differences the derivative of the acceleration (m/s^2) with respect to each of the 14
//! observation values and each character component; and how often Gaussian noise of std `s` on
//! the observation changes the lane-change decision. Prints one CSV block per quantity.
//!
//! `cargo run --release --example sensitivity -- CHECKPOINT STEPS SEED`

use anyhow::{Context, Result};
use eftb::eft::Checkpoint;
use eftb_api::Env;
use eftb_baselines::Scratch;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const NOISE: [f32; 4] = [0.01, 0.05, 0.1, 0.3];

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let path = args.get(1).context("CHECKPOINT")?;
    let ck = Checkpoint::load(std::path::Path::new(path))?;
    let steps: usize = args.get(2).map_or(Ok(3000), |s| s.parse())?;
    let seed: u64 = args.get(3).map_or(Ok(0), |s| s.parse())?;
    let mut env = eftb_driving::build(&ck.env.id, &eftb_api::Params::new())?;
    ck.check_env(env.spec(), &[])?;
    let policy = ck.load_policy()?;
    let space = ck
        .character_space
        .clone()
        .context("the checkpoint records no character space (train with --algo eft)")?;
    let n = env.n_agents();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let chars: Vec<Vec<f32>> = (0..n).map(|_| space.sample_vec(&mut rng)).collect();
    let k = chars[0].len();
    let mut scratch = Scratch::default();
    let mut o = vec![0.0f32; 14];
    let (h_o, h_c) = (1e-3f32, 1e-3f32);
    let mut d_obs = [0.0f64; 14];
    let mut d_obs_sq = [0.0f64; 14];
    let mut d_char = vec![0.0f64; k];
    let mut flips = [0usize; NOISE.len()];
    let mut accel_shift = [0.0f64; NOISE.len()];
    let mut samples = 0usize;
    let accel = |o: &[f32], c: &[f32], i: usize, s: &mut Scratch| -> (f32, Option<i32>) {
        let a = policy.act(i, o, c, None, s);
        (a.continuous[0], a.discrete)
    };
    env.reset(seed)?;
    for t in 0..steps {
        let acts: Vec<_> = (0..n)
            .map(|i| {
                env.observe(i, &mut o);
                policy.act(i, &o, &chars[i], None, &mut scratch)
            })
            .collect();
        if t % 10 == 0 {
            for (i, ci) in chars.iter().enumerate() {
                env.observe(i, &mut o);
                let (a0, d0) = accel(&o, ci, i, &mut scratch);
                for f in 0..14 {
                    let mut p = o.clone();
                    p[f] += h_o;
                    let (ap, _) = accel(&p, ci, i, &mut scratch);
                    p[f] -= 2.0 * h_o;
                    let (am, _) = accel(&p, ci, i, &mut scratch);
                    let g = ((ap - am) / (2.0 * h_o)) as f64;
                    d_obs[f] += g.abs();
                    d_obs_sq[f] += g * g;
                }
                for j in 0..k {
                    let mut c = ci.clone();
                    c[j] += h_c;
                    let (ap, _) = accel(&o, &c, i, &mut scratch);
                    c[j] -= 2.0 * h_c;
                    let (am, _) = accel(&o, &c, i, &mut scratch);
                    d_char[j] += (((ap - am) / (2.0 * h_c)) as f64).abs();
                }
                for (m, &s) in NOISE.iter().enumerate() {
                    let normal = Normal::new(0.0f32, s).expect("s > 0");
                    let p: Vec<f32> = o.iter().map(|v| v + normal.sample(&mut rng)).collect();
                    let (a, d) = accel(&p, ci, i, &mut scratch);
                    flips[m] += usize::from(d != d0);
                    accel_shift[m] += ((a - a0) as f64).abs();
                }
                samples += 1;
            }
        }
        env.step(&acts)?;
        if env.status(0).done() {
            env.reset(seed + 1 + t as u64)?;
        }
    }
    let m = samples as f64;
    println!("# {path}: {samples} (agent, step) samples, {steps} steps, seed {seed}");
    println!("quantity,index,mean_abs_derivative,rms_derivative");
    for f in 0..14 {
        println!(
            "d_accel/d_obs,{f},{:.4},{:.4}",
            d_obs[f] / m,
            (d_obs_sq[f] / m).sqrt()
        );
    }
    for (j, d) in d_char.iter().enumerate() {
        println!("d_accel/d_c,{},{:.4},", j + 1, d / m);
    }
    let grad_norm = d_obs_sq.iter().sum::<f64>() / m;
    println!();
    println!(
        "noise,mean_abs_accel_change,lane_decision_flips,equivalent_character_change_c1,c2,c3"
    );
    for (mi, &s) in NOISE.iter().enumerate() {
        let shift = accel_shift[mi] / m;
        let eq: Vec<String> = d_char
            .iter()
            .map(|d| format!("{:.4}", shift / (d / m)))
            .collect();
        println!(
            "{s},{shift:.4},{:.4},{}",
            flips[mi] as f64 / m,
            eq.join(",")
        );
    }
    println!();
    println!(
        "# rms |d_accel/d_obs| over the 14 values: {:.4}; noise s moves the acceleration by about s times it",
        grad_norm.sqrt()
    );
    Ok(())
}
