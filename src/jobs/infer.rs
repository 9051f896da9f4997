//! `eftb infer`: collect a trajectory of an agent with a given true character, infer its
//! character with Algorithm 2, and write the per-iteration trace
//! (`iteration,c_1..c_K,l1,loglik`).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use eftb_api::{parse_params, Action, Env, EnvError};
use eftb_baselines::character::parse_character;
use eftb_baselines::runner::{run_episode, EpisodeAgent, StepView};
use eftb_baselines::{CharacterSpace, Memory, Policy, Scratch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::eft::checkpoint::FREE_PARAMS;
use crate::eft::infer::{
    infer_character, l1, DiscreteKind, InferConfig, InferResult, LikelihoodKind, Trajectory,
};
use crate::eft::Checkpoint;
use crate::io::write_csv_atomic;
use crate::{registry, seed};

/// `eftb infer`: one agent's character inferred from its observed trajectory, with the trace.
#[derive(clap::Args)]
pub struct Args {
    /// A character-conditioned checkpoint (e.g. `eftb train --algo eft`).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Environment id (see `eftb envs`); it must fit the checkpoint.
    #[arg(long)]
    pub env: String,
    /// Backend parameter KEY=VALUE (repeatable).
    #[arg(long = "param", value_name = "KEY=VALUE", allow_hyphen_values = true)]
    pub params: Vec<String>,
    /// The observed agent's true character c1,c2,...
    #[arg(long, allow_hyphen_values = true)]
    pub character: String,
    /// Trajectory length T (steps observed; episodes restart as needed).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::STEPS))]
    pub steps: u64,
    /// Gradient iterations L.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=super::limits::ITERATIONS))]
    pub iterations: u64,
    /// Std of Gaussian noise added to every observed observation value.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub noise: f32,
    /// Base seed: the observed episodes and the inference's random starts derive from it.
    #[arg(long)]
    pub seed: u64,
    /// Output CSV: the trace, one row per iteration (iteration,c_1..c_K,l1,loglik).
    #[arg(long)]
    pub out: PathBuf,
    /// Which agent is observed (the others draw characters from the checkpoint's space).
    /// Default: agent 1, or agent 0 on a one-agent environment.
    #[arg(long)]
    pub agent: Option<usize>,
    /// Adam learning rate.
    #[arg(long, default_value_t = 1e-2)]
    pub lr: f32,
    /// The likelihood ascended: `default` (the paper's, observations taken as exact) or `eiv`
    /// (errors in variables: each continuous action's variance is sigma^2 + s^2 |d mu / d o|^2,
    /// `s` the --noise of this run; equal to `default` at --noise 0).
    #[arg(long, default_value = "default")]
    pub likelihood: String,
    /// How the discrete part of the actions is scored: `penalty` (the paper's: |x* - abar|
    /// outside the observed bin, flat inside it), `categorical` (the log-probability of the
    /// observed value when the proto-action has Gaussian noise of std --sigma: an ordered probit
    /// over the bins of g), or `auto` (the penalty beside a continuous part, the categorical on
    /// a purely discrete action, where the penalty cannot identify a character and is refused).
    #[arg(long, default_value = "auto")]
    pub discrete_likelihood: String,
    /// Std of the Gaussian likelihood (actor space).
    #[arg(long, default_value_t = 0.4)]
    pub sigma: f32,
    /// Weight of the discrete-action penalty against the Gaussian log-likelihood (0: the
    /// continuous action alone).
    #[arg(long, default_value_t = 1.0)]
    pub discrete_weight: f32,
    /// Starts of the optimisation: the centre of the space (of each box of a union) and N - 1
    /// more drawn from the space; the best final fit wins.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=super::limits::RESTARTS))]
    pub restarts: u64,
    /// The space inference searches, as `eftb train --space` (JSON or @FILE); default the
    /// checkpoint's character space. The out-of-distribution study searches beyond the space
    /// the policy trained on (e.g. its hull, to find characters inside a gap of a union). The
    /// other agents' characters still come from the checkpoint's space.
    #[arg(long)]
    pub space: Option<String>,
    /// Convergence criterion of the printed summary: the first iteration with L1 at or below
    /// this (default 5e-4, the paper's, tex line 312; changes no result).
    #[arg(long, default_value_t = crate::eft::infer::CONVERGE_L1)]
    pub converge_l1: f64,
}

/// Roll the society out for `steps` steps (all agents on the policy: `target` with `character`,
/// the others with characters from the space) and record the target's `(o, a)`, with noise.
#[allow(clippy::too_many_arguments)]
pub fn collect_trajectory(
    policy: &dyn Policy,
    space: &CharacterSpace,
    env: &mut dyn Env,
    target: usize,
    character: &[f32],
    steps: usize,
    noise: f32,
    base_seed: u64,
) -> Result<Trajectory> {
    /// Everyone on the policy; the target's observation (with noise) and action recorded.
    struct Record<'a> {
        policy: &'a dyn Policy,
        target: usize,
        steps: usize,
        normal: Option<Normal<f32>>,
        rng: ChaCha8Rng,
        traj: Trajectory,
        noisy: Vec<f32>,
        scratch: Scratch,
        memory: Memory,
    }
    impl EpisodeAgent for Record<'_> {
        fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
            if view.step == 0 {
                self.memory.reset_all();
            }
            for (i, a) in actions.iter_mut().enumerate() {
                if view.active[i] {
                    *a = self.policy.act_with_hidden(
                        i,
                        &view.obs[i],
                        &view.characters[i],
                        self.memory.agent_mut(i),
                        None,
                        &mut self.scratch,
                    );
                }
            }
            let t = self.target;
            if view.active[t] {
                self.noisy.clone_from(&view.obs[t]);
                if let Some(nm) = &self.normal {
                    for v in self.noisy.iter_mut() {
                        *v += nm.sample(&mut self.rng);
                    }
                }
                self.traj.push(&self.noisy, &actions[t]);
            }
            Ok(())
        }

        fn wants_stop(&self) -> bool {
            self.traj.len() >= self.steps
        }
    }

    let n = env.n_agents();
    let mut rec = Record {
        policy,
        target,
        steps,
        normal: (noise > 0.0)
            .then(|| Normal::new(0.0f32, noise))
            .transpose()?,
        rng: ChaCha8Rng::seed_from_u64(seed::derive(base_seed, 1)),
        traj: Trajectory::for_agent(&env.spec().agents[target]),
        noisy: Vec::new(),
        scratch: Scratch::default(),
        memory: Memory::for_policy(policy),
    };
    let mut episode = 0u64;
    while rec.traj.len() < steps {
        let chars: Vec<Vec<f32>> = (0..n)
            .map(|i| {
                if i == target {
                    character.to_vec()
                } else {
                    space.sample_vec(&mut rec.rng)
                }
            })
            .collect();
        let before = rec.traj.len();
        let s = seed::derive(base_seed, 100 + episode);
        episode += 1;
        run_episode(env, s, usize::MAX, &chars, &mut rec)?;
        if rec.traj.len() == before {
            bail!(
                "agent {target} never acts in {}: nothing to observe",
                env.spec().id
            );
        }
    }
    Ok(rec.traj)
}

/// Run `eftb infer`: collect the trajectory, infer, write the trace and print the result.
pub fn run(args: Args) -> Result<()> {
    if !(args.converge_l1.is_finite() && args.converge_l1 > 0.0) {
        bail!(
            "--converge-l1 {}: allowed finite values > 0 (the paper's is 5e-4)",
            args.converge_l1
        );
    }
    let ck = Checkpoint::load(&args.checkpoint)?;
    let params = parse_params(&args.params)?;
    let mut env = registry::make(&args.env, &params)?;
    let policy = ck.policy_for(env.spec(), FREE_PARAMS)?;
    let model = policy.character_model().with_context(|| {
        format!(
            "{}: a `{}` policy takes no character, so there is nothing to infer; train one with --algo eft",
            args.checkpoint.display(),
            ck.algo
        )
    })?;
    let space = ck.character_space.clone().with_context(|| {
        format!(
            "{}: the checkpoint records no character space",
            args.checkpoint.display()
        )
    })?;
    let k = ck.env.reward_components.len();
    let (truth, search) = truth_and_search(&args, &space, k)?;
    let agent = args.agent.unwrap_or(1.min(env.n_agents() - 1));
    if agent >= env.n_agents() {
        bail!(
            "--agent {agent}: allowed 0..={} (the environment has {} agents)",
            env.n_agents() - 1,
            env.n_agents()
        );
    }
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise {}: must be a finite value >= 0", args.noise);
    }
    let cfg = config(&args)?;
    // Refuse before the rollout what cannot score this agent's actions.
    let empty = Trajectory::for_agent(&env.spec().agents[agent]);
    let discrete = cfg
        .discrete_score(&empty)
        .map_err(|e| anyhow::anyhow!("--discrete-likelihood {}: {e}", cfg.discrete.name()))?;
    if cfg.likelihood == LikelihoodKind::Eiv {
        // ... and a policy that cannot give d mu / d o.
        model
            .likelihood_eiv(agent, &empty, cfg.sigma, discrete, cfg.obs_noise)
            .map_err(|e| {
                anyhow::anyhow!(
                    "--likelihood eiv: {} (`{}` policy): {e}",
                    args.checkpoint.display(),
                    ck.algo
                )
            })?;
    }
    let traj = collect_trajectory(
        policy.as_ref(),
        &space,
        env.as_mut(),
        agent,
        &truth,
        args.steps as usize,
        args.noise,
        args.seed,
    )
    .context("collecting the trajectory")?;
    let pb = super::progress(
        args.iterations * cfg.starts(&search) as u64,
        "inference iterations",
    );
    let r = infer_character(model, agent, &traj, &search, &cfg, || pb.inc(1))
        .map_err(anyhow::Error::msg)?;
    pb.finish_and_clear();
    if r.flat {
        bail!(
            "inference of agent {agent}: the likelihood's gradient with respect to the character was 0 at every iteration of every start, so the result would be the start point: the policy's actions on this trajectory do not depend on the character (saturated actions, every discrete value inside its bin); nothing was inferred"
        );
    }
    write_trace(&args, &r, &truth, k)?;
    print_result(&args, &ck, &r, &truth, traj.len(), cfg.likelihood);
    Ok(())
}

/// The true character of `--character` (K = `k` values) and the space inference searches
/// (`--space`, else the checkpoint's `space`), with a warning where the truth lies outside
/// either.
fn truth_and_search(
    args: &Args,
    space: &CharacterSpace,
    k: usize,
) -> Result<(Vec<f32>, CharacterSpace)> {
    let truth = parse_character(&args.character, k, "--character")?;
    let search = match &args.space {
        Some(s) => CharacterSpace::from_json(&super::train::json_arg(s, "--space")?, k)
            .with_context(|| format!("--space (K = {k})"))?,
        None => space.clone(),
    };
    if !search.contains(&truth) {
        // Allowed (the out-of-distribution study infers characters in the gap of a union from
        // the union), but the estimate can only be the nearest point of the searched space.
        eprintln!(
            "warning: --character {}: outside the space inference searches ({}); the estimate can at best be its nearest point there (a --space that holds it widens the search)",
            args.character,
            if args.space.is_some() {
                "--space"
            } else {
                "the checkpoint's character space"
            }
        );
    }
    if !space.contains(&truth) {
        eprintln!(
            "warning: --character {}: outside the checkpoint's character space; the policy never trained on it (an out-of-distribution inference)",
            args.character
        );
    }
    Ok((truth, search))
}

/// The inference configuration of the flags, validated.
fn config(args: &Args) -> Result<InferConfig> {
    let cfg = InferConfig {
        iterations: args.iterations as usize,
        lr: args.lr,
        sigma: args.sigma,
        discrete_weight: args.discrete_weight,
        discrete: DiscreteKind::parse(&args.discrete_likelihood)
            .map_err(|e| anyhow::anyhow!("--discrete-likelihood {e}"))?,
        restarts: args.restarts as usize,
        seed: seed::derive(args.seed, 2),
        likelihood: LikelihoodKind::parse(&args.likelihood)
            .map_err(|e| anyhow::anyhow!("--likelihood {e}"))?,
        obs_noise: args.noise,
    };
    cfg.validate().map_err(anyhow::Error::msg)?;
    Ok(cfg)
}

/// `infer.csv`: one row per iteration, the estimate, its L1 to the truth and the
/// log-likelihood.
fn write_trace(args: &Args, r: &InferResult, truth: &[f32], k: usize) -> Result<()> {
    let mut header = vec!["iteration".to_string()];
    header.extend((1..=k).map(|i| format!("c_{i}")));
    header.push("l1".into());
    header.push("loglik".into());
    let rows = r.trace.iter().map(|s| {
        let mut row = vec![s.iteration.to_string()];
        row.extend(s.character.iter().map(|v| v.to_string()));
        row.push(l1(&s.character, truth).to_string());
        row.push(s.loglik.to_string());
        row
    });
    write_csv_atomic(&args.out, &header, rows)
}

/// The line an inference prints: truth, estimate, L1, log-likelihood, and the first iteration
/// that met the convergence criterion and ours.
fn print_result(
    args: &Args,
    ck: &Checkpoint,
    r: &InferResult,
    truth: &[f32],
    steps: usize,
    likelihood: LikelihoodKind,
) {
    let first_below = |x: f64| {
        r.trace
            .iter()
            .find(|s| f64::from(l1(&s.character, truth)) <= x)
            .map_or("never".to_string(), |s| s.iteration.to_string())
    };
    println!(
        "{} | true c {:?} | inferred {:?} | L1 {:.4} | loglik {:.4} | T = {} | noise {} | first iteration with L1 <= {}: {} | ours, L1 < 0.05: {}{}",
        ck.env.id,
        truth,
        r.character,
        l1(&r.character, truth),
        r.loglik,
        steps,
        args.noise,
        args.converge_l1,
        first_below(args.converge_l1),
        r.trace
            .iter()
            .find(|s| f64::from(l1(&s.character, truth)) < crate::eft::infer::REACH_L1)
            .map_or("never".to_string(), |s| s.iteration.to_string()),
        match likelihood {
            LikelihoodKind::Default => String::new(),
            other => format!(" | likelihood {}", other.name()),
        }
    );
}
