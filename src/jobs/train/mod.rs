//! `eftb train`: train any registered learner (`eftb algos`) and write `DIR/checkpoint.json` and
//! `DIR/train.csv`. `--algo eft` is the multi-character policy (Algorithm 1), `--algo td3` plain
//! TD3 (the "without EFT" learner). `--checkpoint-every N` also writes `DIR/train_state.bin`
//! (the whole training state, [`crate::train_state`]) and `--resume DIR` continues from it.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::{parse_params, EnvSpec};
use eftb_baselines::learner::{self, Budget, Progress, TrainContext};
use eftb_baselines::registry::{self, AlgoEntry};
use eftb_baselines::runner::{Characters, Society};
use eftb_baselines::{CharacterSpace, EpisodeRecord, Learner, LearnerSetup};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::{Checkpoint, EnvFingerprint};
use crate::io::{write_atomic, write_csv_atomic};
use crate::train_state::{self, RunRecord};
use crate::{registry as envs, seed};

pub mod evaluate;
mod resume;
use evaluate::Evaluator;
use resume::{check_resolved, merge_recorded};

/// `eftb train`: a learner trained on one environment, written to `--out` as `checkpoint.json` and `train.csv`.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id (see `eftb envs`). Required unless --resume gives it.
    #[arg(long, required_unless_present = "resume")]
    pub env: Option<String>,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// The learner (see `eftb algos`): eft, td3, ... Required unless --resume gives it.
    #[arg(long, required_unless_present = "resume")]
    pub algo: Option<String>,
    /// Training episodes (default 100 unless --frames is given).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::EPISODES))]
    pub episodes: Option<u64>,
    /// Training frames: joint environment steps (one step of the whole society counts once, whatever the number of agents). Training stops at the end of
    /// the episode (or batch of episodes) that reaches it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::FRAMES))]
    pub frames: Option<u64>,
    /// Steps per episode (at most; the environment's horizon also ends an episode).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::STEPS))]
    pub steps: Option<u64>,
    /// The run's seed. Required unless --resume gives it.
    #[arg(long, required_unless_present = "resume")]
    pub seed: Option<u64>,
    /// Output folder. Required unless --resume gives it (the resumed run's folder).
    #[arg(long, required_unless_present = "resume")]
    pub out: Option<PathBuf>,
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
    /// Hyperparameters: KEY=VALUE (repeatable), a JSON object, @FILE with one (JSON, or TOML
    /// when the name ends in .toml), or preset=NAME (a named configuration, listed by
    /// `eftb algos`). Later ones override earlier ones. See `eftb algos` for each learner's
    /// keys, defaults and ranges.
    #[arg(long, value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub config: Vec<String>,
    /// Probability of relabelling a sampled transition with a fresh character (eft).
    #[arg(long)]
    pub relabel: Option<f32>,
    /// Write the checkpoint and train.csv every N episodes as well as at the end (default 0:
    /// only at the end). With N > 0, learners that can resume (eft, td3, sac, isac, masac) also
    /// write DIR/train_state.bin (weights, optimiser state, random streams, counters, the replay
    /// buffer and the rows of train.csv) for --resume.
    #[arg(long)]
    pub checkpoint_every: Option<u64>,
    /// Continue the run in DIR from its last checkpoint (DIR/train_state.bin, written by
    /// --checkpoint-every): the result equals an uninterrupted run bit for bit. Flags not given
    /// are taken from the run; flags given must agree with it (the budget --episodes / --frames
    /// and --checkpoint-every may change, e.g. to extend a finished run).
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Evaluate the policy every N training episodes and after the last: --eval-episodes
    /// deterministic episodes on an environment of their own, in the society `eftb eval
    /// --method policy` uses, one row per evaluation in DIR/train_eval.csv
    /// (episode,frames,eval_episodes,mean_return,std_return). Training is unchanged by it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::EPISODES))]
    pub eval_every: Option<u64>,
    /// Episodes of each evaluation of --eval-every (default 10).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::SEEDS))]
    pub eval_episodes: Option<u64>,
}

/// Read `s` as JSON text, or the file it names after `@`.
pub fn json_arg(s: &str, what: &str) -> Result<String> {
    match s.strip_prefix('@') {
        Some(path) => {
            std::fs::read_to_string(path).with_context(|| format!("reading {what} file {path}"))
        }
        None if !s.trim_start().starts_with(['{', '[']) && std::path::Path::new(s).exists() => {
            bail!("{what} {s}: that is a file, not JSON text; to read it write {what} @{s}")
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
    /// The learner's registry entry (`--algo`).
    pub entry: AlgoEntry,
    /// Its resolved configuration: defaults, then presets, `@FILE`s and `--config` keys in order, checked.
    pub config: serde_json::Value,
    /// Where the agents' characters come from: the `--groups` society, the space, or the defaults.
    pub characters: Characters,
    /// The character space: `--space`, else the environment's own, else `[0, 1]^K`; `None` for a learner without a character input given neither `--space` nor `--groups`.
    pub space: Option<CharacterSpace>,
    /// The n-group society drawn for `--groups n` (from `society_seed(seed)`); `None` without it.
    pub society: Option<Society>,
}

/// Resolve the learner, its configuration and the characters for `spec`, refusing what does
/// not fit before anything runs. `declared` is the environment's own training space
/// ([`eftb_api::Env::character_space`]), used where `--space` is not given; without either a
/// character-conditioned learner draws from `[0, 1]^K`.
pub fn plan(args: &Args, spec: &EnvSpec, declared: Option<serde_json::Value>) -> Result<Plan> {
    let entry = registry::find(need(&args.algo, "--algo")?)?;
    entry.check_env(spec)?;
    let k = spec.n_components();
    let mut overrides = args.config.clone();
    if let Some(r) = args.relabel {
        overrides.push(format!("relabel={r}"));
    }
    // `preset=NAME` stands for the preset's keys; `@FILE.toml` is read as TOML.
    for o in overrides.iter_mut() {
        if let Some(name) = o.trim().strip_prefix("preset=") {
            *o = crate::presets::expand(name.trim(), entry.name)?;
        }
    }
    let read = |p: &str| {
        let text = std::fs::read_to_string(p).map_err(|e| e.to_string())?;
        if p.ends_with(".toml") {
            crate::presets::toml_to_json(&text, p).map_err(|e| e.to_string())
        } else {
            Ok(text)
        }
    };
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
    let declared = match declared {
        Some(v) => Some(
            CharacterSpace::from_json(&v.to_string(), k)
                .with_context(|| format!("the character space {} declares", spec.id))?,
        ),
        None => None,
    };
    let unit = || -> Result<CharacterSpace> {
        match &declared {
            Some(s) => Ok(s.clone()),
            None => Ok(CharacterSpace::new_box(vec![0.0; k], vec![1.0; k])?),
        }
    };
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
            let mut rng = ChaCha8Rng::seed_from_u64(society_seed(*need(&args.seed, "--seed")?));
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

/// A flag that is required unless `--resume` fills it in.
fn need<'a, T>(v: &'a Option<T>, flag: &str) -> Result<&'a T> {
    v.as_ref()
        .with_context(|| format!("{flag} is required (or --resume DIR)"))
}

/// Run `eftb train` (or continue one with `--resume DIR`) and write the checkpoint, `train.csv` and, with `--checkpoint-every`, the training state.
pub fn run(mut args: Args) -> Result<()> {
    let resumed = match args.resume.clone() {
        Some(dir) => {
            let opened = train_state::open(&dir)?;
            merge_recorded(&mut args, &dir, &opened.header.run)?;
            Some((dir, opened))
        }
        None => None,
    };
    let env_id = need(&args.env, "--env")?.clone();
    let seed = *need(&args.seed, "--seed")?;
    let out = need(&args.out, "--out")?.clone();
    let checkpoint_every = args.checkpoint_every.unwrap_or(0);
    let params = parse_params(&args.params)?;
    let mut env = envs::make(&env_id, &params)?;
    let spec = env.spec().clone();
    let plan = plan(&args, &spec, env.character_space())?;
    let steps = args.steps.map_or(spec.max_steps, |s| s as usize);
    let (budget, record) = budget_and_record(&args, &plan, &env_id, seed, steps)?;
    if let Some((dir, opened)) = &resumed {
        check_resolved(dir, &opened.header, &spec, &record)?;
    }
    let setup = LearnerSetup {
        config: plan.config.clone(),
        seed,
        characters: plan.characters.clone(),
        space: plan.space.clone(),
    };
    let mut learner = (plan.entry.new)(&spec, &setup)?;
    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut head: Option<Vec<String>> = None;
    if let Some((_, opened)) = resumed {
        let h = opened.load_into(learner.as_mut())?;
        rows = h.rows;
        head = (!h.csv_header.is_empty()).then_some(h.csv_header);
    }
    let mut evaluator = match args.eval_every {
        Some(every) => Some(Evaluator::new(
            envs::make(&env_id, &params)?,
            every,
            args.eval_episodes.unwrap_or(10),
            seed,
            steps,
            eval_characters(&plan, &spec),
            &out,
            learner.episodes(),
        )?),
        None => None,
    };
    if checkpoint_every > 0 && !learner.resumable() {
        eprintln!(
            "note: {} cannot save its training state; this run writes checkpoints but cannot be resumed",
            plan.entry.name
        );
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let saver = Saver {
        ck_path: out.join("checkpoint.json"),
        csv_path: out.join("train.csv"),
        out,
        fingerprint: EnvFingerprint::of(&spec),
        record,
        spec: &spec,
        plan: &plan,
        seed,
        checkpoint_every,
    };
    let ctx = TrainContext {
        seed,
        max_steps: steps,
        characters: plan.characters.clone(),
    };
    let lengths = train_loop(
        learner.as_mut(),
        env.as_mut(),
        &ctx,
        budget,
        &saver,
        (&mut head, &mut rows),
        evaluator.as_mut(),
    )?;
    if let Some(ev) = evaluator.as_mut() {
        ev.finish(learner.as_ref())?;
    }
    saver.save(learner.as_ref(), head.as_ref(), &rows)?;
    print_done(
        learner.as_ref(),
        &spec,
        plan.entry.name,
        &rows,
        &lengths,
        &saver.ck_path,
    );
    Ok(())
}

/// The run's budget (`--episodes`, `--frames`, 100 episodes by default) and the record of what
/// it was asked to do (the checkpoint's and `--resume`'s), refusing budgets and evaluation flags
/// that do not go together.
fn budget_and_record(
    args: &Args,
    plan: &Plan,
    env_id: &str,
    seed: u64,
    steps: usize,
) -> Result<(Budget, RunRecord)> {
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
    let record = RunRecord {
        env: env_id.to_string(),
        params: args.params.clone(),
        algo: plan.entry.name.to_string(),
        seed,
        episodes: budget.episodes.map(|e| e as u64),
        frames: args.frames,
        steps: steps as u64,
        space: args
            .space
            .as_deref()
            .map(|s| json_arg(s, "--space"))
            .transpose()?,
        groups: args.groups,
        config: plan.config.clone(),
        checkpoint_every: args.checkpoint_every.unwrap_or(0),
        eval_every: args.eval_every.unwrap_or(0),
        eval_episodes: args.eval_episodes.unwrap_or(0),
    };
    if args.eval_episodes.is_some() && args.eval_every.is_none() {
        bail!("--eval-episodes: used only with --eval-every N (evaluate every N episodes)");
    }
    Ok((budget, record))
}

/// Where and how a training run writes its files: `train.csv`, `checkpoint.json` and, with
/// `--checkpoint-every`, the resumable training state.
struct Saver<'a> {
    out: std::path::PathBuf,
    ck_path: std::path::PathBuf,
    csv_path: std::path::PathBuf,
    fingerprint: EnvFingerprint,
    record: RunRecord,
    spec: &'a EnvSpec,
    plan: &'a Plan,
    seed: u64,
    checkpoint_every: u64,
}

impl Saver<'_> {
    /// Write the rows so far, the training state (when resumable and checkpointing) and the
    /// checkpoint of `l`.
    fn save(
        &self,
        l: &dyn Learner,
        head: Option<&Vec<String>>,
        rows: &[Vec<String>],
    ) -> Result<()> {
        if let Some(h) = head {
            write_csv_atomic(&self.csv_path, h, rows.iter())?;
        }
        if self.checkpoint_every > 0 && l.resumable() {
            let header = train_state::Header {
                format: "eftb-train-state".into(),
                version: 1,
                run: self.record.clone(),
                env: self.fingerprint.clone(),
                csv_header: head.cloned().unwrap_or_default(),
                rows: rows.to_vec(),
            };
            train_state::write(&self.out, &header, l)?;
        }
        let plan = self.plan;
        let ck = Checkpoint::of_learner(
            l,
            self.spec,
            plan.config.clone(),
            self.seed,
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
        write_atomic(&self.ck_path, |w| Ok(w.write_all(text.as_bytes())?))
    }
}

/// Train to the budget, appending a row per episode to `rows` (after those of a resumed run)
/// and saving every `--checkpoint-every` episodes; the steps of every episode.
fn train_loop(
    learner: &mut dyn Learner,
    env: &mut dyn eftb_api::Env,
    ctx: &TrainContext,
    budget: Budget,
    saver: &Saver,
    (head, rows): (&mut Option<Vec<String>>, &mut Vec<Vec<String>>),
    mut evaluator: Option<&mut Evaluator>,
) -> Result<Vec<usize>> {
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
    let mut last_steps = 0;
    let mut lengths: Vec<usize> = Vec::new();
    for r in rows.iter() {
        let at: usize = r.get(1).and_then(|v| v.parse().ok()).unwrap_or(last_steps);
        lengths.push(at - last_steps.min(at));
        last_steps = at;
    }
    if budget.episodes.is_some() {
        pb.inc(rows.len() as u64);
    } else {
        pb.set_position(last_steps as u64);
    }
    let every = saver.checkpoint_every;
    let result = learner::train(learner, env, ctx, budget, &mut |l, r| {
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
        if let Some(ev) = evaluator.as_deref_mut() {
            ev.after_episode(l, r.episode, r.env_steps)
                .map_err(|e| eftb_baselines::LearnerError::Checkpoint(format!("{e:#}")))?;
        }
        if every > 0 && (r.episode + 1) % every as usize == 0 {
            saver
                .save(l, Some(h), rows)
                .map_err(|e| eftb_baselines::LearnerError::Checkpoint(format!("{e:#}")))?;
        }
        Ok(Progress::Continue)
    });
    pb.finish_and_clear();
    if let Err(e) = result {
        let kept = if saver.ck_path.exists() {
            format!("; the last good checkpoint is {}", saver.ck_path.display())
        } else {
            String::new()
        };
        bail!(
            "training {} on {}: {e}{kept}",
            saver.plan.entry.name,
            saver.spec.id
        );
    }
    Ok(lengths)
}

/// The characters of the evaluation during training: those `eftb eval --method policy` gives a
/// checkpoint of this run (its society, else its fixed characters, else the defaults).
fn eval_characters(plan: &Plan, spec: &EnvSpec) -> Vec<Vec<f32>> {
    match (&plan.society, &plan.characters) {
        (Some(s), _) => s.characters(),
        (None, Characters::Fixed { characters }) => characters.clone(),
        _ => spec
            .agents
            .iter()
            .map(|a| a.default_character.clone())
            .collect(),
    }
}

/// The line a finished training run prints.
fn print_done(
    learner: &dyn Learner,
    spec: &EnvSpec,
    algo: &str,
    rows: &[Vec<String>],
    lengths: &[usize],
    ck_path: &std::path::Path,
) {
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
        algo,
        learner.episodes(),
        learner.env_steps(),
        learner.updates(),
        last.len(),
        last.iter().sum::<f32>() / last.len().max(1) as f32,
        super::final_path(ck_path).display()
    );
}
