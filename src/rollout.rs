//! Rollouts of fixed policies (`random`, `zero`) over many episodes, in parallel and reproducible.

use std::str::FromStr;

use eftb_api::{Action, ActionSpace, Env, EnvError, Params};
use eftb_baselines::runner::{self, EpisodeAgent, StepView, TransitionView};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::{registry, seed};

/// A policy that needs no training.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FixedPolicy {
    /// Uniform over the action space (box uniformly, each discrete choice equally likely).
    Random,
    /// The backend's null action (MPE: no-op / zero force; driving: zero accel, keep lane).
    Zero,
}

impl FixedPolicy {
    /// The name the command line takes (`random`, `zero`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Random => "random",
            Self::Zero => "zero",
        }
    }
}

impl FromStr for FixedPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "random" => Ok(Self::Random),
            "zero" => Ok(Self::Zero),
            _ => Err(format!("unknown policy '{s}'; allowed: random, zero")),
        }
    }
}

/// A uniformly random action from `space`.
pub fn random_action<R: Rng>(space: &ActionSpace, rng: &mut R) -> Action {
    let continuous = space.continuous.as_ref().map_or(Vec::new(), |b| {
        b.low
            .iter()
            .zip(&b.high)
            .map(|(&l, &h)| if l == h { l } else { rng.gen_range(l..=h) })
            .collect()
    });
    let discrete = space
        .discrete
        .map(|d| d.value_at(rng.gen_range(0..d.n as usize)));
    Action::new(continuous, discrete)
}

/// One finished episode: its index and seed, steps taken, and each agent's return.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeResult {
    /// Index from 0 (the `episode` column of `eftb rollout --out`).
    pub episode: usize,
    /// Its reset seed, `seed::derive(base seed, episode)`.
    pub seed: u64,
    /// Joint steps taken: until the environment finished or the step cap.
    pub steps: usize,
    /// Each agent's undiscounted return under the character rolled out, in agent order.
    pub returns: Vec<f64>,
}

/// What to roll out.
#[derive(Clone, Debug)]
pub struct RolloutConfig {
    /// The fixed policy every agent acts with.
    pub policy: FixedPolicy,
    /// Episodes to roll out, in parallel.
    pub episodes: usize,
    /// Base seed: episode e runs from `seed::derive(seed, e)`.
    pub seed: u64,
    /// One character for every agent; `None` uses each agent's default character (the original
    /// environment's reward).
    pub character: Option<Vec<f32>>,
}

/// Run one episode on `env` from `episode_seed`.
pub fn run_episode(
    env: &mut dyn Env,
    policy: FixedPolicy,
    episode_seed: u64,
    character: Option<&[f32]>,
) -> Result<(usize, Vec<f64>), EnvError> {
    run_episode_observed(env, policy, episode_seed, character, &mut |_| Ok(()))
}

/// [`run_episode`], calling `on_step` with the environment after the reset and after every
/// step (e.g. to write a trace from a concrete backend's own API). An error from `on_step`
/// stops the episode. Steps through the shared runner ([`eftb_baselines::runner`]).
pub fn run_episode_observed(
    env: &mut dyn Env,
    policy: FixedPolicy,
    episode_seed: u64,
    character: Option<&[f32]>,
    on_step: &mut dyn FnMut(&dyn Env) -> Result<(), EnvError>,
) -> Result<(usize, Vec<f64>), EnvError> {
    run_episode_capped(env, policy, episode_seed, character, usize::MAX, on_step)
}

/// [`run_episode_observed`] for at most `max_steps` steps.
pub fn run_episode_capped(
    env: &mut dyn Env,
    policy: FixedPolicy,
    episode_seed: u64,
    character: Option<&[f32]>,
    max_steps: usize,
    on_step: &mut dyn FnMut(&dyn Env) -> Result<(), EnvError>,
) -> Result<(usize, Vec<f64>), EnvError> {
    struct Fixed<'a> {
        policy: FixedPolicy,
        rng: ChaCha8Rng,
        mask: Vec<bool>,
        on_step: &'a mut dyn FnMut(&dyn Env) -> Result<(), EnvError>,
    }
    impl EpisodeAgent for Fixed<'_> {
        fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
            if view.step == 0 {
                (self.on_step)(view.env)?;
            }
            if self.policy == FixedPolicy::Random {
                for (i, a) in actions.iter_mut().enumerate() {
                    // Drawn for every agent, so the stream does not depend on who is done.
                    let space = &view.env.spec().agents[i].action;
                    let mut r = random_action(space, &mut self.rng);
                    // A choice the backend masks (SMAX's unavailable actions) is drawn again
                    // among the allowed ones; backends without masks never get here, so their
                    // random stream is unchanged.
                    if let (Some(d), Some(v)) = (space.discrete, r.discrete) {
                        let mask = &mut self.mask;
                        mask.clear();
                        mask.resize(d.n as usize, true);
                        view.env.action_mask(i, mask);
                        if !mask[(v - d.start) as usize] {
                            let allowed: Vec<usize> =
                                (0..mask.len()).filter(|&k| mask[k]).collect();
                            if !allowed.is_empty() {
                                let k = allowed[self.rng.gen_range(0..allowed.len())];
                                r.discrete = Some(d.value_at(k));
                            }
                        }
                    }
                    if view.active[i] {
                        *a = r;
                    }
                }
            }
            Ok(())
        }

        fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
            (self.on_step)(view.env)
        }
    }
    let spec = env.spec().clone();
    let characters: Vec<Vec<f32>> = match character {
        Some(c) => vec![c.to_vec(); spec.n_agents()],
        None => spec
            .agents
            .iter()
            .map(|a| a.default_character.clone())
            .collect(),
    };
    let mut agent = Fixed {
        policy,
        rng: ChaCha8Rng::seed_from_u64(seed::derive(episode_seed, 0xAC71)),
        mask: Vec::new(),
        on_step,
    };
    let out = runner::run_episode(env, episode_seed, max_steps, &characters, &mut agent)?;
    Ok((out.steps, out.returns.iter().map(|&r| r as f64).collect()))
}

/// Roll out `cfg.episodes` episodes of environment `id` in parallel. Episode `e` uses seed
/// `seed::derive(cfg.seed, e)`, so results are identical on any number of threads.
pub fn rollout(
    id: &str,
    params: &Params,
    cfg: &RolloutConfig,
    on_episode: &(dyn Fn() + Sync),
) -> Result<Vec<EpisodeResult>, EnvError> {
    // Build once (a bad id or parameter fails before any work); each worker forks it.
    let template = std::sync::Mutex::new(registry::make(id, params)?);
    (0..cfg.episodes)
        .into_par_iter()
        .map_init(
            || template.lock().unwrap_or_else(|e| e.into_inner()).fork(),
            |env, e| {
                let s = seed::derive(cfg.seed, e as u64);
                let (steps, returns) =
                    run_episode(env.as_mut(), cfg.policy, s, cfg.character.as_deref())?;
                on_episode();
                Ok(EpisodeResult {
                    episode: e,
                    seed: s,
                    steps,
                    returns,
                })
            },
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_results_on_any_thread_count() {
        let params = Params::new();
        let cfg = RolloutConfig {
            policy: FixedPolicy::Random,
            episodes: 16,
            seed: 3,
            character: None,
        };
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| rollout("toy/line", &params, &cfg, &|| {}).unwrap());
        let four = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap()
            .install(|| rollout("toy/line", &params, &cfg, &|| {}).unwrap());
        assert_eq!(one, four);
        assert_ne!(one[0].returns, one[1].returns);
    }

    #[test]
    fn zero_policy_uses_null_action() {
        let params = Params::new();
        let cfg = RolloutConfig {
            policy: FixedPolicy::Zero,
            episodes: 2,
            seed: 0,
            character: None,
        };
        let r = rollout("toy/line", &params, &cfg, &|| {}).unwrap();
        // Standing still: no progress, no effort, no boost.
        assert!(r.iter().all(|e| e.returns.iter().all(|&x| x == 0.0)));
        assert_eq!(r[0].steps, 25);
    }

    #[test]
    fn the_character_weights_the_components() {
        // Same seeds, same random actions: returns are linear in the character, so
        // R([1,1]) = R([1,0]) + R([0,1]) - R([0,0]) (R([0,0]) is the fixed term alone), and
        // R([1,0]) differs from R([0,1]).
        let run = |c: [f32; 2]| {
            let cfg = RolloutConfig {
                policy: FixedPolicy::Random,
                episodes: 3,
                seed: 5,
                character: Some(c.to_vec()),
            };
            rollout("toy/line", &Params::new(), &cfg, &|| {}).unwrap()
        };
        let (a, b, ab, z) = (
            run([1.0, 0.0]),
            run([0.0, 1.0]),
            run([1.0, 1.0]),
            run([0.0, 0.0]),
        );
        for e in 0..3 {
            for i in 0..2 {
                let lin = a[e].returns[i] + b[e].returns[i] - z[e].returns[i];
                assert!((ab[e].returns[i] - lin).abs() < 1e-4, "{e} {i}");
                assert!((a[e].returns[i] - b[e].returns[i]).abs() > 1e-3);
            }
        }
    }

    #[test]
    fn wrong_character_length_is_an_error() {
        let cfg = RolloutConfig {
            policy: FixedPolicy::Random,
            episodes: 1,
            seed: 0,
            character: Some(vec![1.0]),
        };
        let e = rollout("toy/line", &Params::new(), &cfg, &|| {}).unwrap_err();
        assert!(e.to_string().contains("one per reward component"), "{e}");
    }
}
