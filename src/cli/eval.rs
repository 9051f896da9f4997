//! `eftb eval`: a society of multi-character policy agents in `n` character groups, with one
//! agent (or all) thinking ahead by the chosen method; one row per seed and agent
//! (`seed,agent,group,method,return`) and a summary with 95% intervals.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::parse_params;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::eft::checkpoint::FREE_PARAMS;
use crate::eft::infer::InferConfig;
use crate::eft::kinematic::KinematicImagination;
use crate::eft::think::{
    group_characters, ExactImagination, Imagination, Method, Society, Thinkers,
};
use crate::eft::Checkpoint;
use crate::io::write_csv_atomic;
use crate::{registry, seed, stats};

#[derive(clap::Args)]
pub struct Args {
    #[arg(long)]
    pub checkpoint: PathBuf,
    #[arg(long)]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    /// proposed (inferred characters), fce (others share my character), without (no
    /// thinking ahead), oracle (true characters).
    #[arg(long, value_parser = Method::parse)]
    pub method: Method,
    /// Number of character groups n (agents split evenly; each group's character is drawn
    /// from the checkpoint's character space per seed).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub groups: u64,
    /// Number of seeds (independent societies).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub seeds: u64,
    #[arg(long)]
    pub out: PathBuf,
    /// Base seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps per evaluated episode (default: the environment's horizon).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: Option<u64>,
    /// one: agent 0 thinks ahead among policy agents (the paper's setting); all: every agent.
    #[arg(long, default_value = "one", value_parser = parse_thinkers)]
    pub thinkers: Thinkers,
    /// Steps of the observation episode that feeds inference (proposed).
    #[arg(long, default_value_t = 1000)]
    pub observe_steps: u64,
    /// Inference iterations (proposed).
    #[arg(long, default_value_t = 500)]
    pub iterations: u64,
    /// Inference starts (proposed).
    #[arg(long, default_value_t = 1)]
    pub restarts: u64,
    /// Observation noise std during the observation episode (proposed).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f32,
    /// The mental simulator D: exact (fork the world and step it) or kinematic (the authors'
    /// one-step approximation; driving scenarios only).
    #[arg(long, default_value = "exact")]
    pub imagination: String,
    /// With --method without: the thinking agent(s) act with this checkpoint's policy (e.g. a
    /// plain TD3 one from `eftb train --algo td3`) instead of the shared multi-character policy.
    #[arg(long)]
    pub without_checkpoint: Option<PathBuf>,
}

fn parse_thinkers(s: &str) -> Result<Thinkers, String> {
    match s {
        "one" => Ok(Thinkers::One),
        "all" => Ok(Thinkers::All),
        _ => Err(format!("thinkers `{s}`: allowed one, all")),
    }
}

/// One seed's rows: `(agent, group, thinking, return)`.
pub type SeedRows = Vec<(usize, usize, bool, f32)>;

pub fn run(args: Args) -> Result<()> {
    let ck = Checkpoint::load(&args.checkpoint)?;
    let params = parse_params(&args.params)?;
    let env = registry::make(&args.env, &params)?;
    ck.check_env(env.spec(), FREE_PARAMS)?;
    let n_agents = env.n_agents();
    let horizon = env.spec().max_steps;
    drop(env);
    if args.groups as usize > n_agents {
        bail!(
            "--groups {}: allowed 1..={n_agents} (one agent per group at most)",
            args.groups
        );
    }
    if args.method == Method::Proposed && ck.policy.char_dim == 0 {
        bail!("--method proposed needs a multi-character checkpoint (trained with --algo eft)");
    }
    if matches!(args.method, Method::Fce | Method::Oracle) && ck.policy.char_dim == 0 {
        bail!(
            "--method {} needs a multi-character checkpoint (trained with --algo eft)",
            args.method.name()
        );
    }
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise {}: must be a finite value >= 0", args.noise);
    }
    let steps = args.steps.map_or(horizon, |s| s as usize);
    let without_ck = match &args.without_checkpoint {
        Some(p) if args.method == Method::Without => {
            let w = Checkpoint::load(p)?;
            let env = registry::make(&args.env, &params)?;
            w.check_env(env.spec(), FREE_PARAMS)
                .with_context(|| format!("--without-checkpoint {}", p.display()))?;
            Some(w)
        }
        Some(_) => bail!("--without-checkpoint is only used with --method without"),
        None => None,
    };
    let kinematic;
    let imagination: &dyn Imagination = match args.imagination.as_str() {
        "exact" => &ExactImagination,
        "kinematic" => {
            kinematic =
                KinematicImagination::for_driving(&args.env, &params).with_context(|| {
                    format!(
                        "--imagination kinematic needs a driving scenario, not {}",
                        args.env
                    )
                })?;
            &kinematic
        }
        other => bail!("--imagination {other}: allowed exact, kinematic"),
    };
    let infer = InferConfig {
        iterations: args.iterations as usize,
        restarts: args.restarts.max(1) as usize,
        ..InferConfig::default()
    };
    infer.validate().map_err(anyhow::Error::msg)?;
    let pb = super::progress(
        args.seeds,
        &format!("eval {} n={}", args.method.name(), args.groups),
    );
    let results: Vec<Result<SeedRows>> = (0..args.seeds)
        .into_par_iter()
        .map(|s| {
            let mut env = registry::make(&args.env, &params)?;
            let base = seed::derive(args.seed, s);
            let mut rng = ChaCha8Rng::seed_from_u64(seed::derive(base, 0));
            let (characters, group) = group_characters(
                n_agents,
                args.groups as usize,
                &ck.character_space,
                &mut rng,
            );
            let soc = Society {
                policy: &ck.policy,
                characters,
                thinkers: args.thinkers,
                method: args.method,
                imagination,
                space: &ck.character_space,
                infer: InferConfig {
                    seed: seed::derive(base, 2),
                    ..infer.clone()
                },
                observe_steps: args.observe_steps as usize,
                noise: args.noise,
                without_policy: without_ck.as_ref().map(|w| &w.policy),
            };
            let inferred = if args.method == Method::Proposed {
                Some(soc.infer_characters(env.as_mut(), seed::derive(base, 3), || {})?)
            } else {
                None
            };
            let r = soc
                .run_episode(
                    env.as_mut(),
                    seed::derive(base, 4),
                    steps,
                    inferred.as_ref(),
                )
                .with_context(|| format!("seed {s}"))?;
            pb.inc(1);
            Ok((0..n_agents)
                .map(|i| (i, group[i], r.thinking[i], r.returns[i]))
                .collect())
        })
        .collect();
    pb.finish_and_clear();
    let results: Vec<SeedRows> = results.into_iter().collect::<Result<_>>()?;
    let header: Vec<String> = ["seed", "agent", "group", "method", "return"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let method = args.method.name();
    let rows = results.iter().enumerate().flat_map(|(s, rows)| {
        rows.iter().map(move |&(i, g, thinking, ret)| {
            let m = if thinking || (method == "without" && is_thinker(args.thinkers, i)) {
                method
            } else {
                "policy"
            };
            vec![
                s.to_string(),
                i.to_string(),
                g.to_string(),
                m.to_string(),
                ret.to_string(),
            ]
        })
    });
    write_csv_atomic(&args.out, &header, rows)?;
    let focal: Vec<f64> = results
        .iter()
        .map(|rows| {
            let xs: Vec<f64> = rows
                .iter()
                .filter(|r| is_thinker(args.thinkers, r.0))
                .map(|r| r.3 as f64)
                .collect();
            stats::mean(&xs)
        })
        .collect();
    let all: Vec<f64> = results
        .iter()
        .map(|rows| stats::mean(&rows.iter().map(|r| r.3 as f64).collect::<Vec<_>>()))
        .collect();
    println!(
        "{} | method {method} | groups {} | {} seeds x {steps} steps | thinkers {:?} | D {}",
        ck.env.id,
        args.groups,
        args.seeds,
        args.thinkers,
        imagination.name()
    );
    println!("  return of the {method} agent(s): {}", stats::ci95(&focal));
    println!("  return of all agents:        {}", stats::ci95(&all));
    Ok(())
}

fn is_thinker(t: Thinkers, i: usize) -> bool {
    t == Thinkers::All || i == 0
}
