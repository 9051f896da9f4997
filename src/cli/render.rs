//! `eftb render`: pictures of an environment that draws itself (the `render` capability, e.g.
//! the driving world): SVG frames and an animated SVG.

use std::fs;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::{parse_params, Action, SvgAnimation};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::rollout::{random_action, FixedPolicy};
use crate::seed;

#[derive(clap::Args)]
pub struct Args {
    /// Environment id; it must offer pictures (the driving scenarios do: driving/ring,
    /// driving/ring-humans, driving/ring-single).
    #[arg(long, default_value = "driving/ring")]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps to simulate after reset.
    #[arg(long, default_value_t = 300)]
    pub steps: usize,
    /// random or zero (the null action: zero acceleration, keep lane).
    #[arg(long, default_value = "random")]
    pub policy: FixedPolicy,
    /// Draw every N-th step (frame files and animation).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub every: u64,
    /// Seconds each frame shows in the animation.
    #[arg(long, default_value_t = 0.1)]
    pub frame_seconds: f64,
    /// Output folder: frame_NNNNN.svg for each drawn step and ring.svg (animated).
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: Args) -> Result<()> {
    if !(args.frame_seconds.is_finite() && args.frame_seconds > 0.0) {
        bail!(
            "--frame-seconds must be a positive number, got {}",
            args.frame_seconds
        );
    }
    let params = parse_params(&args.params)?;
    let mut env = crate::registry::make(&args.env, &params)?;
    if env.render().is_none() {
        bail!(
            "render: '{}' offers no pictures (the render capability; the driving scenarios \
             have it)",
            args.env
        );
    }
    fs::create_dir_all(&args.out)
        .with_context(|| format!("creating folder {}", args.out.display()))?;
    env.reset(args.seed)?;
    let spec = env.spec().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(seed::derive(args.seed, 0xAC71));
    let mut anim = SvgAnimation::new();
    let mut actions: Vec<Action> = (0..env.n_agents()).map(|i| env.null_action(i)).collect();
    let mut drawn = 0usize;
    for step in 0..=args.steps {
        if step > 0 {
            if env.is_finished() {
                break;
            }
            if args.policy == FixedPolicy::Random {
                for (i, a) in actions.iter_mut().enumerate() {
                    *a = random_action(&spec.agents[i].action, &mut rng);
                }
            }
            env.step(&actions)?;
        }
        if (step as u64).is_multiple_of(args.every) {
            let render = env.render().context("the render capability went away")?;
            let path = args.out.join(format!("frame_{step:05}.svg"));
            fs::write(&path, render.svg_frame(step)?)
                .with_context(|| format!("writing {}", path.display()))?;
            render.svg_push(&mut anim, step)?;
            drawn += 1;
        }
    }
    let path = args.out.join("ring.svg");
    fs::write(&path, anim.finish(args.frame_seconds))
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "{}: {drawn} frames in {} (frame_NNNNN.svg) and the animation {}",
        spec.id,
        args.out.display(),
        path.display()
    );
    Ok(())
}
