//! `eftb render`: pictures of an environment that draws itself (the `render` capability, e.g.
//! the driving world): SVG frames and an animated SVG.

use std::fs;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::{parse_params, EnvError, SvgAnimation};

use crate::rollout::FixedPolicy;

/// `eftb render`: one episode of a scenario drawn as SVG frames and an animation.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id; it must offer pictures (the driving scenarios do: driving/ring,
    /// driving/ring-humans, driving/ring-single).
    #[arg(long, default_value = "driving/ring")]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// Episode seed: the reset and the policy's random actions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps to simulate after reset.
    #[arg(long, default_value_t = 300)]
    pub steps: usize,
    /// random or zero (the null action: zero acceleration, keep lane).
    #[arg(long, default_value = "random")]
    pub policy: FixedPolicy,
    /// Draw every N-th step (frame files and animation).
    #[arg(long, default_value_t = 1, value_parser = super::limits::at_least_one)]
    pub every: u64,
    /// Seconds each frame shows in the animation.
    #[arg(long, default_value_t = 0.1)]
    pub frame_seconds: f64,
    /// Output folder: frame_NNNNN.svg for each drawn step and ring.svg (animated).
    #[arg(long)]
    pub out: PathBuf,
}

/// Roll out one episode and write every `--every`-th frame and the animation under `--out`.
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
    let spec = env.spec().clone();
    let mut anim = SvgAnimation::new();
    let mut drawn = 0usize;
    let mut step = 0usize;
    let mut io_err = None;
    // The rollout's own episode (same seed, same policy stream), through the shared runner;
    // every K-th state is drawn, step 0 being the state right after the reset.
    crate::rollout::run_episode_capped(
        env.as_mut(),
        args.policy,
        args.seed,
        None,
        args.steps,
        &mut |e: &dyn eftb_api::Env| {
            if (step as u64).is_multiple_of(args.every) {
                let render = e
                    .render()
                    .ok_or_else(|| EnvError::Backend("the render capability went away".into()))?;
                let path = args.out.join(format!("frame_{step:05}.svg"));
                if let Err(err) = fs::write(&path, render.svg_frame(step)?) {
                    let msg = format!("writing {}: {err}", path.display());
                    io_err = Some(msg.clone());
                    return Err(EnvError::Backend(msg));
                }
                render.svg_push(&mut anim, step)?;
                drawn += 1;
            }
            step += 1;
            Ok(())
        },
    )
    .map_err(|e| anyhow::anyhow!(io_err.clone().unwrap_or_else(|| e.to_string())))?;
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
