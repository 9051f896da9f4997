//! `eftb diversity`: how much the character shapes behaviour and return ([`crate::diversity`]):
//! per character in mixed societies, eta^2, the swap-regret matrix, headroom and oracle − fce.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::parse_params;
use eftb_baselines::CharacterSpace;

use crate::diversity::{self, Config, Selection, DEFAULT_PLACEMENTS, FCE_GROUPS};
use crate::eft::checkpoint::FREE_PARAMS;
use crate::eft::Checkpoint;
use crate::registry;

/// `eftb diversity`: how much the character shapes behaviour and return, for one checkpoint.
#[derive(clap::Args)]
pub struct Args {
    /// A character-conditioned checkpoint (e.g. `eftb train --algo eft`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Environment id (the checkpoint's).
    #[arg(long)]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// corners+centre (the corners of the character space's box, then its centre; of a union
    /// of boxes, box by box), grid:N (N values per component, bounds included; box by box), @FILE (a JSON list [[c1, c2, ...], ...]) or
    /// such a list inline.
    #[arg(long, default_value = "corners+centre")]
    pub characters: String,
    /// Mixed societies (evaluation seeds) per character.
    #[arg(long, default_value_t = DEFAULT_PLACEMENTS as u64, value_parser = clap::value_parser!(u64).range(1..=super::limits::SEEDS))]
    pub placements: u64,
    /// Steps per episode (default: the environment's horizon; at most the horizon).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::STEPS))]
    pub steps: Option<u64>,
    /// Base seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output folder (CSV tables and summary.md).
    #[arg(long)]
    pub out: PathBuf,
}

/// Run and write the results into `--out` as a whole: the files are written into a fresh
/// sibling folder that replaces `--out` only once everything is written, so a failed run leaves
/// an existing `--out` (and its earlier results) as it was and writes nothing.
pub fn run(args: Args) -> Result<()> {
    let out = args.out.clone();
    let name = out
        .file_name()
        .with_context(|| format!("--out {}: needs a folder name", out.display()))?
        .to_string_lossy()
        .into_owned();
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if out.exists() && !out.is_dir() {
        bail!("--out {}: exists and is not a folder", out.display());
    }
    let pid = std::process::id();
    let stage = parent.join(format!(".{name}.partial-{pid}"));
    let old = parent.join(format!(".{name}.old-{pid}"));
    let _ = std::fs::remove_dir_all(&stage);
    let result = std::fs::create_dir_all(&stage)
        .with_context(|| format!("--out {}: creating {}", out.display(), stage.display()))
        .and_then(|()| {
            run_in(Args {
                out: stage.clone(),
                ..args
            })
        });
    if let Err(e) = result {
        let _ = std::fs::remove_dir_all(&stage);
        return Err(e);
    }
    if out.exists() {
        std::fs::rename(&out, &old).with_context(|| {
            format!("--out {}: moving the earlier results aside", out.display())
        })?;
    }
    std::fs::rename(&stage, &out)
        .with_context(|| format!("--out {}: moving the results into place", out.display()))?;
    let _ = std::fs::remove_dir_all(&old);
    println!("  written to {}", super::final_path(&out).display());
    Ok(())
}

/// Run and write the results straight into `args.out` (an existing folder; the suite's runner
/// stages its runs itself).
pub fn run_in(args: Args) -> Result<()> {
    let ck = Checkpoint::load(&args.checkpoint)?;
    let params = parse_params(&args.params)?;
    let env = registry::make(&args.env, &params)?;
    // A policy trained with fewer learning vehicles (driving/ring-eftm: one) acts for every
    // agent of a larger society, as in `eftb eval`.
    let policy = ck
        .policy_for(env.spec(), FREE_PARAMS)
        .with_context(|| format!("--checkpoint {}", args.checkpoint.display()))?;
    if policy.character_model().is_none() {
        bail!(
            "--checkpoint {}: its policy (field `algo` = `{}`) takes no character; diversity needs a character-conditioned policy (trained with --algo eft)",
            args.checkpoint.display(),
            ck.algo
        );
    }
    // The checkpoint's character space, else the scenario's.
    let space = match (ck.character_space.clone(), env.character_space()) {
        (Some(s), _) => s,
        (None, Some(v)) => CharacterSpace::from_json(&v.to_string(), env.spec().n_components())
            .map_err(|e| anyhow::anyhow!("{}: its character space: {e}", args.env))?,
        (None, None) => bail!(
            "--checkpoint {}: records no `character_space` and {} defines none to study (train with --space)",
            args.checkpoint.display(),
            args.env
        ),
    };
    let horizon = env.spec().max_steps;
    let steps = args.steps.map_or(horizon, |s| s as usize);
    if steps > horizon {
        bail!(
            "--steps {steps}: allowed 1..={horizon} (the horizon of {}; set --param max_steps or horizon for longer episodes)",
            args.env
        );
    }
    let selection = Selection::parse(&args.characters)?;
    let characters = selection.characters(&space, &env.spec().reward_components)?;
    let cfg = Config {
        characters,
        placements: args.placements as usize,
        steps,
        seed: args.seed,
        fce_groups: FCE_GROUPS.to_vec(),
    };
    let pb = super::progress(
        diversity::episodes(&cfg, env.n_agents()),
        &format!("diversity {}", args.env),
    );
    let out = diversity::run(policy.as_ref(), env.as_ref(), &space, &cfg, || pb.inc(1))?;
    pb.finish_and_clear();
    out.write(&args.out)?;
    let hl = out.headline();
    println!(
        "{} | {} characters x {} placements x {steps} steps | seed {}",
        out.env,
        out.characters.len(),
        out.placements,
        out.seed
    );
    match hl.eta2_speed {
        Some(e) => println!("  eta2 of mean speed:          {e:.3}"),
        None => println!(
            "  behaviour measures unavailable ({} offers no `behaviour` capability)",
            out.env
        ),
    }
    println!("  eta2 of return:              {:.3}", hl.eta2_return);
    if let Some(s) = hl.own_best_share {
        println!(
            "  own character best (swap regret): {:.1} % of rows",
            100.0 * s
        );
    }
    if let Some(h) = hl.headroom_share {
        println!(
            "  headroom:                    {:.2} % of the ceiling",
            100.0 * h
        );
    }
    Ok(())
}
