//! `eftb train`: train any registered learner (`eftb algos`) and write `DIR/checkpoint.json` and
//! `DIR/train.csv`. `--algo eft` is the multi-character policy (Algorithm 1), `--algo td3` plain
//! TD3 (the "without EFT" learner).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::{parse_params, EnvSpec};
use eftb_baselines::learner::{self, Budget, Progress, TrainContext};
use eftb_baselines::registry::{self, AlgoEntry};
use eftb_baselines::runner::{Characters, Society};
use eftb_baselines::{CharacterSpace, EpisodeRecord, Learner, LearnerSetup};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::Checkpoint;
use crate::io::{write_atomic, write_csv_atomic};
use crate::{registry as envs, seed};

#[derive(clap::Args)]
pub struct Args {
    /// Environment id (see `eftb envs`).
    #[arg(long)]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// The learner (see `eftb algos`): eft, td3, ...
    #[arg(long)]
    pub algo: String,
    /// Training episodes (default 100 unless --frames is given).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::EPISODES))]
    pub episodes: Option<u64>,
    /// Training frames: environment steps of all agents together. Training stops at the end of
    /// the episode (or batch of episodes) that reaches it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::FRAMES))]
    pub frames: Option<u64>,
    /// Steps per episode (at most; the environment's horizon also ends an episode).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::STEPS))]
    pub steps: Option<u64>,
    #[arg(long)]
    pub seed: u64,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Character space as JSON (or @FILE): {"kind":"box","low":[..],"high":[..]},
    /// {"kind":"union","boxes":[..]} or {"kind":"finite","points":[..]}. With it every agent
    /// draws its own character from the space each episode. Default: `[0,1]^K` for
    /// character-conditioned learners (eft); for the others each agent's default character.
    #[arg(long)]
    pub space: Option<String>,
    /// Train in the n-group society of the diversity study: n group characters drawn from the
    /// space (default `[0,1]^K`) with the run's seed, fixed for the whole run and recorded in
    /// the checkpoint (`eval --method policy` evaluates in it).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::GROUPS))]
    pub groups: Option<u64>,
    /// Hyperparameters: KEY=VALUE (repeatable), a JSON object, or @FILE with one. See
    /// `eftb algos` for each learner's keys, defaults and ranges.
    #[arg(long, value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub config: Vec<String>,
    /// Probability of relabelling a sampled transition with a fresh character (eft).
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

/// The society seed of training seed `s`: the society `eftb eval --seed 0` draws for its seed
/// index `s`, so a baseline trained with `--seed s --groups n` lives in the society the EFT
/// agent is evaluated in at evaluation seed `s`.
pub fn society_seed(s: u64) -> u64 {
    seed::derive(seed::derive(0, s), 0)
}

/// Everything `train` resolved before running (also what a suite needs).
pub struct Plan {
    pub entry: AlgoEntry,
    pub config: serde_json::Value,
    pub characters: Characters,
    pub space: Option<CharacterSpace>,
    pub society: Option<Society>,
}

/// Resolve the learner, its configuration and the characters for `spec`, refusing what does
/// not fit before anything runs.
pub fn plan(args: &Args, spec: &EnvSpec) -> Result<Plan> {
    let entry = registry::find(&args.algo)?;
    entry.check_env(spec)?;
    let k = spec.n_components();
    let mut overrides = args.config.clone();
    if let Some(r) = args.relabel {
        overrides.push(format!("relabel={r}"));
    }
    let read = |p: &str| std::fs::read_to_string(p).map_err(|e| format!("reading {p}: {e}"));
    let config = eftb_baselines::config::apply_overrides(
        entry.name,
        &(entry.default_config)(),
        &overrides,
        &read,
    )?;
    let config = (entry.check_config)(&config)?;
    let given = match &args.space {
        Some(s) => Some(
            CharacterSpace::from_json(&json_arg(s, "--space")?, k)
                .with_context(|| format!("--space for {} (K = {k})", spec.id))?,
        ),
        None => None,
    };
    let unit = || CharacterSpace::new_box(vec![0.0; k], vec![1.0; k]);
    let (characters, space, society) = match args.groups {
        Some(g) => {
            let n = spec.n_agents();
            if g as usize > n {
                bail!("--groups {g}: allowed 1..={n} (each group needs at least one agent)");
            }
            let space = match given {
                Some(s) => s,
                None => unit()?,
            };
            let mut rng = ChaCha8Rng::seed_from_u64(society_seed(args.seed));
            let soc = Society::draw(n, g as usize, &space, &mut rng);
            (
                Characters::Fixed {
                    characters: soc.characters(),
                },
                Some(space),
                Some(soc),
            )
        }
        None => match given {
            Some(s) => (Characters::Space { space: s.clone() }, Some(s), None),
            None if entry.character_conditioned => {
                let s = unit()?;
                (Characters::Space { space: s.clone() }, Some(s), None)
            }
            None => (Characters::Default, None, None),
        },
    };
    Ok(Plan {
        entry,
        config,
        characters,
        space,
        society,
    })
}

/// The columns of `train.csv`: TD3's six, then the default-character and focal returns, the
/// learner's own columns and the backend's episode metrics (`m_<name>`).
fn header(learner: &dyn Learner, first: &EpisodeRecord) -> Vec<String> {
    let mut h: Vec<String> = [
        "episode",
        "env_steps",
        "mean_return",
        "critic_loss",
        "actor_loss",
        "updates",
        "default_return",
        "focal_return",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    h.extend(learner.extra_columns());
    h.extend(first.metrics.iter().map(|(k, _)| format!("m_{k}")));
    h
}

fn row(r: &EpisodeRecord) -> Vec<String> {
    // An episode without an update has no loss: an empty cell.
    let opt = |v: Option<f32>| v.map_or(String::new(), |x| x.to_string());
    let mut v = vec![
        r.episode.to_string(),
        r.env_steps.to_string(),
        r.mean_return.to_string(),
        opt(r.critic_loss),
        opt(r.actor_loss),
        r.updates.to_string(),
        r.default_return.to_string(),
        r.focal_return.to_string(),
    ];
    v.extend(r.extra.iter().map(|(_, x)| opt(*x)));
    v.extend(r.metrics.iter().map(|(_, x)| x.to_string()));
    v
}

pub fn run(args: Args) -> Result<()> {
    let params = parse_params(&args.params)?;
    let mut env = envs::make(&args.env, &params)?;
    let spec = env.spec().clone();
    let plan = plan(&args, &spec)?;
    if args.episodes.is_some() && args.frames.is_some() {
        bail!("--episodes and --frames: give one budget, not both");
    }
    let budget = Budget {
        episodes: match (args.episodes, args.frames) {
            (None, None) => Some(100),
            (e, _) => e.map(|e| e as usize),
        },
        frames: args.frames.map(|f| f as usize),
    };
    let steps = args.steps.map_or(spec.max_steps, |s| s as usize);
    let setup = LearnerSetup {
        config: plan.config.clone(),
        seed: args.seed,
        characters: plan.characters.clone(),
        space: plan.space.clone(),
    };
    let mut learner = (plan.entry.new)(&spec, &setup)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let ck_path = args.out.join("checkpoint.json");
    let csv_path = args.out.join("train.csv");
    let save = |l: &dyn Learner| -> Result<()> {
        let ck = Checkpoint::of_learner(
            l,
            &spec,
            plan.config.clone(),
            args.seed,
            plan.characters.clone(),
            plan.space.clone(),
            plan.society.clone(),
        );
        // Non-finite weights (with finite losses) must not overwrite the last good checkpoint:
        // a checkpoint is written only if its policy loads back (finite, right shapes).
        ck.load_policy().map_err(|e| {
            anyhow::anyhow!(
                "after episode {} the policy cannot be saved: {e}; nothing written",
                l.episodes()
            )
        })?;
        let text = ck.to_json();
        write_atomic(&ck_path, |w| Ok(w.write_all(text.as_bytes())?))
    };
    let ctx = TrainContext {
        seed: args.seed,
        max_steps: steps,
        characters: plan.characters.clone(),
    };
    let total = budget
        .episodes
        .map_or(budget.frames.unwrap_or(0) as u64, |e| e as u64);
    let pb = super::progress(
        total,
        if budget.episodes.is_some() {
            "training episodes"
        } else {
            "training frames"
        },
    );
    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut head: Option<Vec<String>> = None;
    let mut lengths: Vec<usize> = Vec::new();
    let mut last_steps = 0;
    let result = learner::train(learner.as_mut(), env.as_mut(), &ctx, budget, &mut |l, r| {
        let h = head.get_or_insert_with(|| header(l, r));
        rows.push(row(r));
        lengths.push(r.env_steps - last_steps);
        last_steps = r.env_steps;
        pb.set_message(format!("training (return {:.2})", r.mean_return));
        if budget.episodes.is_some() {
            pb.inc(1);
        } else {
            pb.set_position(r.env_steps as u64);
        }
        if args.checkpoint_every > 0 && (r.episode + 1) % args.checkpoint_every as usize == 0 {
            save(l).map_err(|e| eftb_baselines::LearnerError::Checkpoint(e.to_string()))?;
            write_csv_atomic(&csv_path, h, rows.iter())
                .map_err(|e| eftb_baselines::LearnerError::Checkpoint(e.to_string()))?;
        }
        Ok(Progress::Continue)
    });
    pb.finish_and_clear();
    if let Err(e) = result {
        let kept = if ck_path.exists() {
            format!("; the last good checkpoint is {}", ck_path.display())
        } else {
            String::new()
        };
        bail!("training {} on {}: {e}{kept}", plan.entry.name, spec.id);
    }
    save(learner.as_ref())?;
    if let Some(h) = &head {
        write_csv_atomic(&csv_path, h, rows.iter())?;
    }
    let last: Vec<f32> = rows
        .iter()
        .rev()
        .take(10)
        .filter_map(|r| r[2].parse().ok())
        .collect();
    let (lo, hi) = (
        lengths.iter().min().copied().unwrap_or(0),
        lengths.iter().max().copied().unwrap_or(0),
    );
    let ran = if lo == hi {
        format!("{lo} steps")
    } else {
        format!("{lo}-{hi} steps")
    };
    println!(
        "{} | algo {} | {} episodes x {ran} ({} frames) | {} updates | mean return of the last {} episodes {:.3} | wrote {}",
        spec.id,
        plan.entry.name,
        learner.episodes(),
        learner.env_steps(),
        learner.updates(),
        last.len(),
        last.iter().sum::<f32>() / last.len().max(1) as f32,
        ck_path.display()
    );
    Ok(())
}
