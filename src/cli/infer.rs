//! `eftb infer`: collect a trajectory of an agent with a given true character, infer its
//! character with Algorithm 2, and write the per-iteration trace
//! (`iteration,c_1..c_K,l1,loglik`).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::{parse_params, Env};
use eftb_baselines::character::parse_character;
use eftb_baselines::nn::MlpCache;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::eft::checkpoint::FREE_PARAMS;
use crate::eft::infer::{infer_character, l1, InferConfig, Trajectory};
use crate::eft::Checkpoint;
use crate::io::write_csv_atomic;
use crate::{registry, seed};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub checkpoint: PathBuf,
    #[arg(long)]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// The observed agent's true character c1,c2,...
    #[arg(long)]
    pub character: String,
    /// Trajectory length T (steps observed; episodes restart as needed).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: u64,
    /// Gradient iterations L.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub iterations: u64,
    /// Std of Gaussian noise added to every observed observation value.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f32,
    #[arg(long)]
    pub seed: u64,
    #[arg(long)]
    pub out: PathBuf,
    /// Which agent is observed (the others draw characters from the checkpoint's space).
    #[arg(long, default_value_t = 1)]
    pub agent: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-2)]
    pub lr: f32,
    /// Std of the Gaussian likelihood (actor space).
    #[arg(long, default_value_t = 0.4)]
    pub sigma: f32,
    /// Starts of the optimisation (the best final fit wins).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub restarts: u64,
}

/// Roll the society out for `steps` steps (all agents on the policy: `target` with `character`,
/// the others with characters from the space) and record the target's `(o, a)`, with noise.
pub fn collect_trajectory(
    ck: &Checkpoint,
    env: &mut dyn Env,
    target: usize,
    character: &[f32],
    steps: usize,
    noise: f32,
    base_seed: u64,
) -> Result<Trajectory> {
    let p = &ck.policy;
    let n = env.n_agents();
    let mut rng = ChaCha8Rng::seed_from_u64(seed::derive(base_seed, 1));
    let normal = (noise > 0.0)
        .then(|| Normal::new(0.0f32, noise))
        .transpose()?;
    let mut traj = Trajectory::new(p.obs_dim);
    let mut cache = MlpCache::default();
    let mut o = vec![0.0; p.obs_dim];
    let mut noisy = vec![0.0; p.obs_dim];
    let mut episode = 0u64;
    while traj.len() < steps {
        env.reset(seed::derive(base_seed, 100 + episode))?;
        let chars: Vec<Vec<f32>> = (0..n)
            .map(|i| {
                if i == target {
                    character.to_vec()
                } else {
                    ck.character_space.sample_vec(&mut rng)
                }
            })
            .collect();
        episode += 1;
        let before = traj.len();
        while !env.is_finished() && traj.len() < steps {
            let actions: Vec<_> = (0..n)
                .map(|i| {
                    if env.status(i).done() {
                        env.null_action(i)
                    } else {
                        env.observe(i, &mut o);
                        p.act(&o, &chars[i], &mut cache)
                    }
                })
                .collect();
            if !env.status(target).done() {
                env.observe(target, &mut noisy);
                if let Some(nm) = &normal {
                    for v in noisy.iter_mut() {
                        *v += nm.sample(&mut rng);
                    }
                }
                traj.push(p, &noisy, &actions[target]);
            }
            env.step(&actions)?;
        }
        if traj.len() == before {
            bail!(
                "agent {target} never acts in {}: nothing to observe",
                env.spec().id
            );
        }
    }
    Ok(traj)
}

pub fn run(args: Args) -> Result<()> {
    let ck = Checkpoint::load(&args.checkpoint)?;
    let params = parse_params(&args.params)?;
    let mut env = registry::make(&args.env, &params)?;
    ck.check_env(env.spec(), FREE_PARAMS)?;
    let k = ck.env.reward_components.len();
    let truth = parse_character(&args.character, k, "--character")?;
    if args.agent >= env.n_agents() {
        bail!(
            "--agent {}: allowed 0..{} (the environment has {} agents)",
            args.agent,
            env.n_agents() - 1,
            env.n_agents()
        );
    }
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise {}: must be a finite value >= 0", args.noise);
    }
    let cfg = InferConfig {
        iterations: args.iterations as usize,
        lr: args.lr,
        sigma: args.sigma,
        restarts: args.restarts as usize,
        seed: seed::derive(args.seed, 2),
        ..InferConfig::default()
    };
    cfg.validate().map_err(anyhow::Error::msg)?;
    let traj = collect_trajectory(
        &ck,
        env.as_mut(),
        args.agent,
        &truth,
        args.steps as usize,
        args.noise,
        args.seed,
    )
    .context("collecting the trajectory")?;
    let pb = super::progress(args.iterations * args.restarts, "inference iterations");
    let r = infer_character(&ck.policy, &traj, &ck.character_space, &cfg, || pb.inc(1))
        .map_err(anyhow::Error::msg)?;
    pb.finish_and_clear();
    let mut header = vec!["iteration".to_string()];
    header.extend((1..=k).map(|i| format!("c_{i}")));
    header.push("l1".into());
    header.push("loglik".into());
    let rows = r.trace.iter().map(|s| {
        let mut row = vec![s.iteration.to_string()];
        row.extend(s.character.iter().map(|v| v.to_string()));
        row.push(l1(&s.character, &truth).to_string());
        row.push(s.loglik.to_string());
        row
    });
    write_csv_atomic(&args.out, &header, rows)?;
    let first_below = r
        .trace
        .iter()
        .find(|s| l1(&s.character, &truth) < 0.05)
        .map(|s| s.iteration);
    println!(
        "{} | true c {:?} | inferred {:?} | L1 {:.4} | loglik {:.4} | T = {} | noise {} | first iteration with L1 < 0.05: {}",
        ck.env.id,
        truth,
        r.character,
        l1(&r.character, &truth),
        r.loglik,
        traj.len(),
        args.noise,
        first_below.map_or("never".to_string(), |i| i.to_string())
    );
    Ok(())
}
