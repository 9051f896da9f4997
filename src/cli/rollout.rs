//! `eftb rollout`: mean episode return per agent of a fixed policy, with 95% intervals.

use std::path::PathBuf;

use anyhow::{Context, Result};
use eftb_api::parse_params;

use crate::io::write_csv_atomic;
use crate::rollout::{rollout, FixedPolicy, RolloutConfig};
use crate::{registry, stats};

/// `eftb rollout`: a fixed policy on one scenario, episodes in parallel.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id (see `eftb envs`).
    #[arg(long, default_value = "mpe/simple_spread")]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// random or zero (the backend's null action).
    #[arg(long, default_value = "random")]
    pub policy: FixedPolicy,
    /// Number of episodes (at least 1).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..=super::limits::EPISODES))]
    pub episodes: u64,
    /// Base seed: episode e runs from a seed derived from it and e, so any thread count gives the same returns.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Character c1,c2,... for every agent (default: each agent's default character, which
    /// reproduces the original environment's reward).
    #[arg(long, allow_hyphen_values = true)]
    pub character: Option<super::CharacterArg>,
    /// Write one row per episode and agent: episode,agent,return (plus agent_name,seed,steps).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Driving envs: write one row per step and vehicle (the same episodes, replayed in order):
    /// step,vehicle,kind,lane,position,speed,accel,lane_change,safety_intervention,collision.
    #[arg(long, value_name = "FILE.csv")]
    pub trace: Option<PathBuf>,
    /// Write the backend's state (its `state()` JSON, what `eftb replay --init` reads) of the
    /// first episode after STEP steps (0: right after the reset) to FILE. Repeatable.
    #[arg(long, value_name = "STEP:FILE", value_parser = parse_save_state)]
    pub save_state: Vec<(usize, PathBuf)>,
}

/// `STEP:FILE` of `--save-state`.
fn parse_save_state(s: &str) -> Result<(usize, PathBuf), String> {
    let (step, file) = s
        .split_once(':')
        .ok_or_else(|| format!("`{s}`: write STEP:FILE, e.g. 10:state.json"))?;
    let step = step
        .trim()
        .parse::<usize>()
        .map_err(|_| format!("`{s}`: STEP `{step}` is not a whole number >= 0"))?;
    if file.is_empty() {
        return Err(format!("`{s}`: FILE is empty"));
    }
    Ok((step, PathBuf::from(file)))
}

/// Write the states `--save-state` asks for: the first episode (seed `seed::derive(seed, 0)`,
/// as the rollout ran it) replayed, its state written at each asked step.
fn save_states(
    env_id: &str,
    params: &eftb_api::Params,
    cfg: &RolloutConfig,
    asked: &[(usize, PathBuf)],
) -> Result<()> {
    let mut env = registry::make(env_id, params)?;
    let mut states: Vec<Option<serde_json::Value>> = vec![None; asked.len()];
    let mut step = 0usize;
    let last = asked.iter().map(|a| a.0).max().unwrap_or(0);
    let (steps, _) = crate::rollout::run_episode_capped(
        env.as_mut(),
        cfg.policy,
        eftb_api::seed::derive(cfg.seed, 0),
        cfg.character.as_deref(),
        last.max(1),
        &mut |e| {
            for (k, (at, _)) in asked.iter().enumerate() {
                if *at == step {
                    states[k] = Some(e.state());
                }
            }
            step += 1;
            Ok(())
        },
    )?;
    for ((at, file), state) in asked.iter().zip(states) {
        let Some(state) = state else {
            anyhow::bail!(
                "--save-state {at}:{}: the first episode ended after {steps} steps; allowed 0..={steps}",
                file.display()
            );
        };
        let text = serde_json::to_string_pretty(&state)?;
        crate::io::write_atomic(file, |w| Ok(w.write_all(text.as_bytes())?))
            .with_context(|| format!("--save-state: writing {}", file.display()))?;
        println!(
            "state after step {at} of episode 0 written to {}",
            file.display()
        );
    }
    Ok(())
}

/// Roll out, print each agent's mean return with a 95% interval, optionally write the CSV.
pub fn run(args: Args) -> Result<()> {
    let params = parse_params(&args.params)?;
    let env = registry::make(&args.env, &params)?;
    let spec = env.spec().clone();
    drop(env);
    let returns = args.episodes.saturating_mul(spec.n_agents() as u64);
    if returns > super::limits::ROLLOUT_RETURNS {
        anyhow::bail!(
            "--episodes {}: allowed 1..={} for the {} agents of {} (a rollout keeps episodes x agents returns in memory, at most {})",
            args.episodes,
            super::limits::ROLLOUT_RETURNS / spec.n_agents() as u64,
            spec.n_agents(),
            spec.id,
            super::limits::ROLLOUT_RETURNS
        );
    }
    let cfg = RolloutConfig {
        policy: args.policy,
        episodes: args.episodes as usize,
        seed: args.seed,
        character: args.character.map(|c| c.0),
    };
    let pb = super::progress(args.episodes, "episodes");
    let results = rollout(&args.env, &params, &cfg, &|| pb.inc(1))
        .with_context(|| format!("rolling out {}", args.env))?;
    pb.finish_and_clear();

    if !args.save_state.is_empty() {
        save_states(&args.env, &params, &cfg, &args.save_state)?;
    }

    if let Some(path) = &args.trace {
        let seeds: Vec<u64> = results.iter().map(|r| r.seed).collect();
        super::trace::write_driving_trace(&args.env, &params, &cfg, &seeds, path)?;
        println!("trace written to {}", path.display());
    }

    if let Some(out) = &args.out {
        let header: Vec<String> = ["episode", "agent", "return", "agent_name", "seed", "steps"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let rows = results.iter().flat_map(|r| {
            r.returns.iter().enumerate().map(|(i, ret)| {
                vec![
                    r.episode.to_string(),
                    i.to_string(),
                    ret.to_string(),
                    spec.agents[i].name.clone(),
                    r.seed.to_string(),
                    r.steps.to_string(),
                ]
            })
        });
        write_csv_atomic(out, &header, rows)?;
    }

    let mean_steps = results.iter().map(|r| r.steps as f64).sum::<f64>() / results.len() as f64;
    println!(
        "{} | policy {} | {} episodes | seed {} | mean length {:.1} steps",
        spec.id,
        args.policy.name(),
        results.len(),
        args.seed,
        mean_steps
    );
    println!("mean episode return per agent (95% t-interval):");
    for (i, a) in spec.agents.iter().enumerate() {
        let xs: Vec<f64> = results.iter().map(|r| r.returns[i]).collect();
        println!("  {:>3} {:<16} {}", i, a.name, stats::ci95(&xs));
    }
    let all: Vec<f64> = results
        .iter()
        .map(|r| r.returns.iter().sum::<f64>() / r.returns.len() as f64)
        .collect();
    println!("  all agents (per-episode mean) {}", stats::ci95(&all));
    Ok(())
}
