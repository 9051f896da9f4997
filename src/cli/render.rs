//! `eftb render`: pictures of an environment that draws itself (the `render` capability: the
//! driving world, the MPE scenarios): SVG frames and an animated SVG, PNG frames or an animated
//! GIF of one episode, acted by a fixed policy (`--policy random|zero`) or by a trained
//! checkpoint (`--checkpoint`): its policy for every agent (`--method policy`), or an EFT method
//! in a society of `--groups n` character groups, as `eftb eval` evaluates it. With a
//! checkpoint the episode is `eftb eval --seed S`'s first society (its `seed` 0 rows), each
//! agent marked with its group and index and a panel beside the picture giving the groups'
//! characters, what the thinker inferred (`proposed`) and the returns.

use std::path::PathBuf;

use anyhow::{bail, Result};
use eftb_api::parse_params;

use crate::eft::think::Thinkers;
use crate::jobs::eval::{EvalMethod, Evaluation};
use crate::render::{Format, Frames};
use crate::rollout::FixedPolicy;

/// `eftb render`: one episode of a scenario drawn as pictures.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id; it must offer pictures (the driving scenarios and the MPE scenarios do:
    /// `eftb envs` lists `rendering` among a backend's capabilities).
    #[arg(long, default_value = "driving/ring")]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// Episode seed: with --policy, the reset and the policy's random actions; with
    /// --checkpoint, `eftb eval --seed`'s (the first of its societies is drawn).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps to simulate after reset (at least 1; the episode may end sooner).
    #[arg(long, default_value_t = 300, value_parser = super::limits::at_least_one)]
    pub steps: u64,
    /// random or zero (the null action: zero acceleration, keep lane); not with --checkpoint.
    #[arg(long)]
    pub policy: Option<FixedPolicy>,
    /// A checkpoint from `eftb train` (any learner): it acts as `eftb eval --checkpoint` with
    /// --method.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// With --checkpoint: policy (every agent acts with the checkpoint's policy, deterministically,
    /// in the society it was trained in, else each agent's default character, or --groups n),
    /// or an EFT method for agent 0: proposed, fce, without, oracle (these need --groups).
    #[arg(long, default_value = "policy", value_parser = EvalMethod::parse)]
    pub method: EvalMethod,
    /// Number of character groups n (as `eftb eval --groups`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::GROUPS))]
    pub groups: Option<u64>,
    /// one: agent 0 thinks ahead (the paper's setting); all: every agent (as `eftb eval`;
    /// default one).
    #[arg(long, value_parser = crate::jobs::eval::parse_thinkers)]
    pub thinkers: Option<Thinkers>,
    /// Steps of the observation episode that feeds inference (proposed; not drawn; default
    /// 1000, as `eftb eval`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::STEPS))]
    pub observe_steps: Option<u64>,
    /// Inference iterations (proposed; default 500, as `eftb eval`).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::ITERATIONS))]
    pub iterations: Option<u64>,
    /// The mental simulator D: exact or kinematic (as `eftb eval --imagination`; default
    /// exact).
    #[arg(long)]
    pub imagination: Option<String>,
    /// Draw every N-th step (frame files and animation).
    #[arg(long, default_value_t = 1, value_parser = super::limits::at_least_one)]
    pub every: u64,
    /// Seconds each frame shows in the animation.
    #[arg(long, default_value_t = 0.1)]
    pub frame_seconds: f64,
    /// svg: frame_NNNNN.svg for each drawn step and the animated SVG; png: frame_NNNNN.png;
    /// gif: one animated GIF. PNG and GIF are rasterised from the same SVG frames.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: Format,
    /// Output folder: the frames and the animation (ring.svg / ring.gif for the driving
    /// scenarios, episode.svg / episode.gif for the others).
    #[arg(long)]
    pub out: PathBuf,
}

/// Roll out one episode and write its pictures under `--out`.
pub fn run(args: Args) -> Result<()> {
    if !(args.frame_seconds.is_finite() && args.frame_seconds > 0.0) {
        bail!(
            "--frame-seconds must be a positive number, got {}",
            args.frame_seconds
        );
    }
    let params = parse_params(&args.params)?;
    let env = crate::registry::make(&args.env, &params)?;
    if env.render().is_none() {
        bail!(
            "render: '{}' offers no pictures (the render capability; the driving and MPE \
             scenarios have it)",
            args.env
        );
    }
    let id = env.spec().id.clone();
    // The driving ring's animation keeps its first name.
    let stem = if id.starts_with("driving/") {
        "ring"
    } else {
        "episode"
    };
    let (frames, panel) = match &args.checkpoint {
        Some(path) if args.policy.is_some() => bail!(
            "--policy and --checkpoint {}: give one (the checkpoint's policy acts)",
            path.display()
        ),
        Some(path) => {
            drop(env);
            let (frames, panel) = checkpoint_episode(&args, path.clone())?;
            (frames, Some(panel))
        }
        None => {
            let society_flags = [
                ("--method", args.method != EvalMethod::Policy),
                ("--groups", args.groups.is_some()),
                ("--thinkers", args.thinkers.is_some()),
                ("--observe-steps", args.observe_steps.is_some()),
                ("--iterations", args.iterations.is_some()),
                ("--imagination", args.imagination.is_some()),
            ];
            if let Some((flag, _)) = society_flags.iter().find(|(_, given)| *given) {
                bail!(
                    "{flag} needs --checkpoint (a trained policy's society; a fixed --policy \
                     has no characters to think with){}",
                    if *flag == "--method" {
                        format!(": --method {} was given", args.method.name())
                    } else {
                        String::new()
                    }
                );
            }
            (fixed_episode(&args, env)?, None)
        }
    };
    let written = crate::render::write(
        &frames,
        panel.as_ref(),
        &args.out,
        stem,
        args.format,
        args.frame_seconds,
    )?;
    println!(
        "{id}: {} frames drawn, {} files in {} ({})",
        frames.svgs.len(),
        written.len(),
        args.out.display(),
        match args.format {
            Format::Svg => format!("frame_NNNNN.svg and the animation {stem}.svg"),
            Format::Png => "frame_NNNNN.png".to_string(),
            Format::Gif => format!("the animation {stem}.gif"),
        }
    );
    if let Some(p) = &panel {
        for (_, line) in &p.lines {
            println!("  {line}");
        }
    }
    Ok(())
}

/// The rollout's own episode with a fixed policy (same seed, same policy stream as `eftb
/// rollout`).
fn fixed_episode(args: &Args, mut env: Box<dyn eftb_api::Env>) -> Result<Frames> {
    let mut frames = Frames::new(args.every, Vec::new());
    crate::rollout::run_episode_capped(
        env.as_mut(),
        args.policy.unwrap_or(FixedPolicy::Random),
        args.seed,
        None,
        args.steps as usize,
        &mut |e| frames.on_state(e),
    )?;
    Ok(frames)
}

/// The first society of `eftb eval --seed S --method M` on the checkpoint, drawn.
fn checkpoint_episode(args: &Args, checkpoint: PathBuf) -> Result<(Frames, crate::render::Panel)> {
    let eval_args = crate::jobs::eval::Args {
        checkpoint: checkpoint.clone(),
        env: args.env.clone(),
        params: args.params.clone(),
        method: args.method,
        groups: args.groups,
        seeds: 1,
        // Not written: `watch` runs one society and writes nothing.
        out: args.out.join("eval.csv"),
        seed: args.seed,
        steps: Some(args.steps),
        thinkers: args.thinkers.unwrap_or(Thinkers::One),
        observe_steps: args.observe_steps.unwrap_or(1000),
        iterations: args.iterations.unwrap_or(500),
        restarts: 1,
        noise: 0.0,
        imagination: args.imagination.clone().unwrap_or_else(|| "exact".into()),
        likelihood: "default".into(),
        discrete_likelihood: "auto".into(),
        without_checkpoint: None,
    };
    let (eval, mut env) = Evaluation::prepare(eval_args)
        .map_err(|e| anyhow::anyhow!("--checkpoint {}: {e:#}", checkpoint.display()))?;
    crate::render::draw_society(&eval, env.as_mut(), 0, args.every, usize::MAX)
}
