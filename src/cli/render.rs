//! `eftb render`: pictures of an environment that draws itself (the `render` capability: the
//! driving world, the MPE scenarios): SVG frames and an animated SVG of one episode, acted by a
//! fixed policy (`--policy random|zero`) or by a trained checkpoint's policy (`--checkpoint`).

use std::fs;
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::{parse_params, Action, Env, EnvError, SvgAnimation};
use eftb_baselines::runner::{run_episode, EpisodeAgent, PolicyAgent, StepView, TransitionView};

use crate::checkpoint::{Checkpoint, FREE_PARAMS};
use crate::rollout::FixedPolicy;

/// `eftb render`: one episode of a scenario drawn as SVG frames and an animation.
#[derive(clap::Args)]
pub struct Args {
    /// Environment id; it must offer pictures (the driving scenarios and the MPE scenarios do:
    /// `eftb envs` lists `rendering` among a backend's capabilities).
    #[arg(long, default_value = "driving/ring")]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// Episode seed: the reset and the policy's random actions.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps to simulate after reset (at least 1; the episode may end sooner).
    #[arg(long, default_value_t = 300, value_parser = super::limits::at_least_one)]
    pub steps: u64,
    /// random or zero (the null action: zero acceleration, keep lane); not with --checkpoint.
    #[arg(long)]
    pub policy: Option<FixedPolicy>,
    /// A checkpoint from `eftb train` (any learner): every agent acts with its policy,
    /// deterministically, in the society it was trained in (else each agent's default
    /// character), as `eftb eval --method policy`.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Draw every N-th step (frame files and animation).
    #[arg(long, default_value_t = 1, value_parser = super::limits::at_least_one)]
    pub every: u64,
    /// Seconds each frame shows in the animation.
    #[arg(long, default_value_t = 0.1)]
    pub frame_seconds: f64,
    /// Output folder: frame_NNNNN.svg for each drawn step and the animation (ring.svg for the
    /// driving scenarios, episode.svg for the others).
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
            "render: '{}' offers no pictures (the render capability; the driving and MPE \
             scenarios have it)",
            args.env
        );
    }
    let spec = env.spec().clone();
    let policy = match &args.checkpoint {
        Some(path) if args.policy.is_some() => bail!(
            "--policy and --checkpoint {}: give one (the checkpoint's policy acts)",
            path.display()
        ),
        Some(path) => {
            let ck = Checkpoint::load(path)?;
            let p = ck
                .policy_for(&spec, FREE_PARAMS)
                .with_context(|| format!("--checkpoint {}", path.display()))?;
            let characters = ck
                .training_characters()
                .filter(|c| c.len() == spec.n_agents())
                .unwrap_or_else(|| default_characters(&spec));
            Some((p, characters))
        }
        None => None,
    };
    fs::create_dir_all(&args.out)
        .with_context(|| format!("creating folder {}", args.out.display()))?;
    let mut anim = SvgAnimation::new();
    let mut drawn = 0usize;
    let mut step = 0usize;
    let mut io_err = None;
    // Every K-th state is drawn, step 0 being the state right after the reset.
    let mut draw = |e: &dyn Env| {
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
    };
    let outcome = match &policy {
        // The checkpoint's policy through the shared runner, as `eftb eval --method policy`.
        Some((p, characters)) => {
            let mut agent = Drawing {
                inner: PolicyAgent::new(p.as_ref()),
                on_step: &mut draw,
            };
            run_episode(
                env.as_mut(),
                args.seed,
                args.steps as usize,
                characters,
                &mut agent,
            )
            .map(|_| ())
        }
        // The rollout's own episode (same seed, same policy stream).
        None => crate::rollout::run_episode_capped(
            env.as_mut(),
            args.policy.unwrap_or(FixedPolicy::Random),
            args.seed,
            None,
            args.steps as usize,
            &mut draw,
        )
        .map(|_| ()),
    };
    outcome.map_err(|e| anyhow::anyhow!(io_err.clone().unwrap_or_else(|| e.to_string())))?;
    // The driving ring's animation keeps its first name.
    let name = if spec.id.starts_with("driving/") {
        "ring.svg"
    } else {
        "episode.svg"
    };
    let path = args.out.join(name);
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

fn default_characters(spec: &eftb_api::EnvSpec) -> Vec<Vec<f32>> {
    spec.agents
        .iter()
        .map(|a| a.default_character.clone())
        .collect()
}

/// An agent that draws the state before the first action and after every step, then acts as
/// `inner`.
struct Drawing<'a, A> {
    inner: A,
    on_step: &'a mut dyn FnMut(&dyn Env) -> Result<(), EnvError>,
}

impl<A: EpisodeAgent> EpisodeAgent for Drawing<'_, A> {
    fn wants_global_state(&self) -> bool {
        self.inner.wants_global_state()
    }

    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        if view.step == 0 {
            (self.on_step)(view.env)?;
        }
        self.inner.act(view, actions)
    }

    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        self.inner.transition(view)?;
        (self.on_step)(view.env)
    }
}
