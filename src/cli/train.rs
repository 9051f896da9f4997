//! `eftb train`: train the multi-character policy (`--algo eft`, Algorithm 1) or plain TD3
//! (`--algo td3`, the "without EFT" learner) and write `DIR/checkpoint.json` and `DIR/train.csv`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::parse_params;
use eftb_baselines::td3::{Td3, Td3Config};
use eftb_baselines::CharacterSpace;

use crate::eft::Checkpoint;
use crate::io::{write_atomic, write_csv_atomic};
use crate::{registry, seed};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Algo {
    /// Multi-character TD3: the character is a policy input (the EFT agent's policy).
    Eft,
    /// Plain TD3: no character input (the "without EFT" learner).
    Td3,
}

#[derive(clap::Args)]
pub struct Args {
    /// Environment id (see `eftb envs`).
    #[arg(long)]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE")]
    pub params: Vec<String>,
    #[arg(long, value_enum)]
    pub algo: Algo,
    /// Training episodes.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(1..))]
    pub episodes: u64,
    /// Steps per episode (at most; the environment's horizon also ends an episode).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub steps: Option<u64>,
    #[arg(long)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Character space as JSON (or @FILE): {"kind":"box","low":[..],"high":[..]},
    /// {"kind":"union","boxes":[..]} or {"kind":"finite","points":[..]}. Default: `[0,1]^K`.
    #[arg(long)]
    pub space: Option<String>,
    /// TD3 hyperparameters as JSON (or @FILE), any subset of the fields; the rest follow the
    /// paper's Appendix C.
    #[arg(long)]
    pub config: Option<String>,
    /// Probability of relabelling a sampled transition with a fresh character.
    #[arg(long)]
    pub relabel: Option<f32>,
    /// Write the checkpoint and train.csv every N episodes as well as at the end (0: only at
    /// the end).
    #[arg(long, default_value_t = 0)]
    pub checkpoint_every: u64,
}

/// Read `s` as JSON text, or the file it names after `@`.
pub fn json_arg(s: &str, what: &str) -> Result<String> {
    match s.strip_prefix('@') {
        Some(path) => {
            std::fs::read_to_string(path).with_context(|| format!("reading {what} file {path}"))
        }
        None => Ok(s.to_string()),
    }
}

pub fn run(args: Args) -> Result<()> {
    let params = parse_params(&args.params)?;
    let mut env = registry::make(&args.env, &params)?;
    let spec = env.spec().clone();
    let k = spec.n_components();
    let space = match &args.space {
        Some(s) => CharacterSpace::from_json(&json_arg(s, "--space")?, k)
            .with_context(|| format!("--space for {} (K = {k})", spec.id))?,
        None => CharacterSpace::new_box(vec![0.0; k], vec![1.0; k])?,
    };
    let mut config: Td3Config = match &args.config {
        Some(s) => serde_json::from_str(&json_arg(s, "--config")?)
            .context("--config: not a TD3 config (fields of Td3Config as JSON)")?,
        None => Td3Config::default(),
    };
    config.character_input = args.algo == Algo::Eft;
    if let Some(r) = args.relabel {
        if args.algo == Algo::Td3 && r > 0.0 {
            bail!("--relabel: plain TD3 has no character input, so it cannot relabel");
        }
        config.relabel = r;
    }
    let steps = args.steps.map_or(spec.max_steps, |s| s as usize);
    let mut td3 = Td3::new(&spec, space.clone(), config.clone(), args.seed)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let algo = match args.algo {
        Algo::Eft => "eft",
        Algo::Td3 => "td3",
    };
    let ck_path = args.out.join("checkpoint.json");
    let save = |td3: &Td3| -> Result<()> {
        let ck = Checkpoint::new(algo, &spec, space.clone(), config.clone(), args.seed, td3);
        let text = ck.to_json();
        write_atomic(&ck_path, |w| Ok(w.write_all(text.as_bytes())?))
    };
    let header: Vec<String> = [
        "episode",
        "env_steps",
        "mean_return",
        "critic_loss",
        "actor_loss",
        "updates",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let pb = super::progress(args.episodes, "training episodes");
    let mut rows = Vec::with_capacity(args.episodes as usize);
    for ep in 0..args.episodes {
        let st = td3
            .train_episode(env.as_mut(), seed::derive(args.seed, ep), steps)
            .with_context(|| format!("training episode {ep}"))?;
        pb.set_message(format!("training episodes (return {:.2})", st.mean_return));
        pb.inc(1);
        rows.push(vec![
            st.episode.to_string(),
            st.env_steps.to_string(),
            st.mean_return.to_string(),
            st.critic_loss.to_string(),
            st.actor_loss.to_string(),
            st.updates.to_string(),
        ]);
        if args.checkpoint_every > 0 && (ep + 1) % args.checkpoint_every == 0 {
            save(&td3)?;
            write_csv_atomic(&args.out.join("train.csv"), &header, rows.iter())?;
        }
    }
    pb.finish_and_clear();
    save(&td3)?;
    write_csv_atomic(&args.out.join("train.csv"), &header, rows.iter())?;
    let last: Vec<f32> = rows
        .iter()
        .rev()
        .take(10)
        .filter_map(|r| r[2].parse().ok())
        .collect();
    println!(
        "{} | algo {algo} | {} episodes x {} steps | {} updates | mean return of the last {} episodes {:.3} | wrote {}",
        spec.id,
        args.episodes,
        steps,
        td3.updates(),
        last.len(),
        last.iter().sum::<f32>() / last.len().max(1) as f32,
        ck_path.display()
    );
    Ok(())
}
