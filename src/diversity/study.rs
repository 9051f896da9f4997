//! The episodes of a diversity run ([`run`]): every (true, fed, placement) swap-regret episode
//! in its mixed society ([`mixed_society`], [`placement_seed`]), then oracle and fce in `eftb
//! eval`'s `n`-group societies.

use std::sync::Mutex;

use eftb_api::{Env, EnvError};
use eftb_baselines::runner::{
    run_episode, EpisodeAgent, PolicyAgent, Society as Groups, StepView, TransitionView,
};
use eftb_baselines::{CharacterSpace, Policy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::{check_character, Config, DiversityError, OracleFce, Outcome, FOCAL};
use crate::eft::infer::InferConfig;
use crate::eft::think::{EvalSeeds, ExactImagination, Method, Society, Thinkers};
use crate::seed;

/// The mixed society of placement `placement`: agent 0 has `focal`, every other agent a
/// character drawn from `space` (see the module docs).
pub fn mixed_society(
    n_agents: usize,
    space: &CharacterSpace,
    seed: u64,
    placement: usize,
    focal: &[f32],
) -> Vec<Vec<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed::derive(seed::derive(seed, placement as u64), 0));
    let mut c: Vec<Vec<f32>> = (0..n_agents).map(|_| space.sample_vec(&mut rng)).collect();
    c[FOCAL] = focal.to_vec();
    c
}

/// The reset seed of placement `placement`.
pub fn placement_seed(seed: u64, placement: usize) -> u64 {
    seed::derive(seed::derive(seed, placement as u64), 4)
}

/// The episode loop's agent: the policy for everyone, the focal agent fed `fed`, its behaviour
/// measured under its true character.
struct Fed<'a> {
    inner: PolicyAgent<'a>,
    fed: Vec<Vec<f32>>,
    true_character: &'a [f32],
    measure: bool,
    sums: Vec<f64>,
    buf: Vec<f64>,
    acted: usize,
}

impl EpisodeAgent for Fed<'_> {
    fn act(&mut self, view: &StepView, actions: &mut [eftb_api::Action]) -> Result<(), EnvError> {
        let fed = StepView {
            env: view.env,
            step: view.step,
            obs: view.obs,
            state: view.state,
            active: view.active,
            characters: &self.fed,
        };
        self.inner.act(&fed, actions)
    }

    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        if !view.active[FOCAL] {
            return Ok(());
        }
        self.acted += 1;
        if let (true, Some(b)) = (self.measure, view.env.behaviour()) {
            self.buf.resize(b.measure_names().len(), 0.0);
            self.sums.resize(self.buf.len(), 0.0);
            b.measure(FOCAL, self.true_character, &mut self.buf)?;
            for (s, v) in self.sums.iter_mut().zip(&self.buf) {
                *s += v;
            }
        }
        Ok(())
    }
}

/// One swap-regret episode's results: return, per-step mean measures, ceiling.
type Cell = (f64, Vec<f64>, Option<f64>);

/// The swap-regret episodes' results, indexed as [`Outcome`]'s fields of the same names.
struct SwapCells {
    /// `[true][fed][placement]`: the focal agent's return under the true character.
    swap: Vec<Vec<Vec<f64>>>,
    /// `[character][placement][measure]`: the focal agent's per-step means on the diagonal.
    measures: Vec<Vec<Vec<f64>>>,
    /// `[character][placement]`: the episode's reward ceiling, where the backend has one.
    ceilings: Vec<Vec<Option<f64>>>,
}

/// Run the study of `policy` (character-conditioned, trained on `space`) on `env`.
pub fn run(
    policy: &dyn Policy,
    env: &dyn Env,
    space: &CharacterSpace,
    cfg: &Config,
    progress: impl Fn() + Sync,
) -> Result<Outcome, DiversityError> {
    if cfg.placements == 0 {
        return Err(DiversityError::Range {
            flag: "--placements",
            value: "0".into(),
            allowed: "at least 1".into(),
        });
    }
    if cfg.steps == 0 {
        return Err(DiversityError::Range {
            flag: "--steps",
            value: "0".into(),
            allowed: format!("1..={}", env.spec().max_steps),
        });
    }
    let names = env.spec().reward_components.clone();
    for (i, c) in cfg.characters.iter().enumerate() {
        check_character(i, c, space, &names)?;
    }
    let template = Mutex::new(env.fork());
    let measure_names: Vec<String> = env
        .behaviour()
        .map(|b| b.measure_names().iter().map(|s| s.to_string()).collect())
        .unwrap_or_default();
    let SwapCells {
        swap,
        measures,
        ceilings,
    } = swap_cells(policy, env.n_agents(), space, cfg, &template, &progress)?;
    let (oracle_fce, skipped) = run_oracle_fce(policy, env, space, cfg, &template, &progress)?;
    Ok(Outcome {
        env: env.spec().id.clone(),
        components: names,
        measure_names,
        characters: cfg.characters.clone(),
        placements: cfg.placements,
        steps: cfg.steps,
        seed: cfg.seed,
        swap,
        measures,
        ceilings,
        oracle_fce,
        skipped,
    })
}

/// Every (true, fed, placement) episode, in that order, on forks of `template`: the swap-regret
/// matrix, and on its diagonal the focal agent's measures and ceilings.
fn swap_cells(
    policy: &dyn Policy,
    n_agents: usize,
    space: &CharacterSpace,
    cfg: &Config,
    template: &Mutex<Box<dyn Env>>,
    progress: &(impl Fn() + Sync),
) -> Result<SwapCells, EnvError> {
    let m = cfg.characters.len();
    let kp = cfg.placements;
    let fork = || template.lock().unwrap_or_else(|e| e.into_inner()).fork();
    let cells: Vec<Result<Cell, EnvError>> = (0..m * m * kp)
        .into_par_iter()
        .map_init(fork, |env, idx| {
            let (t, f, p) = (idx / (m * kp), (idx / kp) % m, idx % kp);
            let truth = &cfg.characters[t];
            let characters = mixed_society(n_agents, space, cfg.seed, p, truth);
            let mut fed = characters.clone();
            fed[FOCAL] = cfg.characters[f].clone();
            let mut agent = Fed {
                inner: PolicyAgent::new(policy),
                fed,
                true_character: truth,
                measure: t == f,
                sums: Vec::new(),
                buf: Vec::new(),
                acted: 0,
            };
            let out = run_episode(
                env.as_mut(),
                placement_seed(cfg.seed, p),
                cfg.steps,
                &characters,
                &mut agent,
            )?;
            let steps = agent.acted.max(1) as f64;
            let means = agent.sums.iter().map(|s| s / steps).collect();
            let ceiling = env
                .behaviour()
                .and_then(|b| b.step_reward_ceiling(FOCAL, truth))
                .map(|c| c * agent.acted as f64);
            progress();
            Ok((f64::from(out.returns[FOCAL]), means, ceiling))
        })
        .collect();
    let cells = cells.into_iter().collect::<Result<Vec<_>, _>>()?;
    let at = |t: usize, f: usize, p: usize| &cells[(t * m + f) * kp + p];
    let swap = (0..m)
        .map(|t| {
            (0..m)
                .map(|f| (0..kp).map(|p| at(t, f, p).0).collect())
                .collect()
        })
        .collect();
    let measures = (0..m)
        .map(|c| (0..kp).map(|p| at(c, c, p).1.clone()).collect())
        .collect();
    let ceilings = (0..m)
        .map(|c| (0..kp).map(|p| at(c, c, p).2).collect())
        .collect();
    Ok(SwapCells {
        swap,
        measures,
        ceilings,
    })
}

/// The `n` of the oracle − fce comparison not run, each with why ([`Outcome::skipped`]).
type Skipped = Vec<(usize, String)>;

/// oracle and fce in eftb eval's `n`-group societies (`cfg.fce_groups`), one episode per
/// placement and method on forks of `template`; the `n` larger than the society are skipped,
/// with why.
fn run_oracle_fce(
    policy: &dyn Policy,
    env: &dyn Env,
    space: &CharacterSpace,
    cfg: &Config,
    template: &Mutex<Box<dyn Env>>,
    progress: &(impl Fn() + Sync),
) -> Result<(Vec<OracleFce>, Skipped), EnvError> {
    let n_agents = env.n_agents();
    let kp = cfg.placements;
    let fork = || template.lock().unwrap_or_else(|e| e.into_inner()).fork();
    let mut skipped = Vec::new();
    let groups: Vec<usize> = cfg
        .fce_groups
        .iter()
        .copied()
        .filter(|&n| {
            let ok = n <= n_agents;
            if !ok {
                skipped.push((
                    n,
                    format!(
                        "{} has {n_agents} agent(s), fewer than n = {n} groups",
                        env.spec().id
                    ),
                ));
            }
            ok
        })
        .collect();
    let methods = [Method::Oracle, Method::Fce];
    let tasks = groups.len() * kp * methods.len();
    let thought: Vec<Result<f64, EnvError>> = (0..tasks)
        .into_par_iter()
        .map_init(fork, |env, idx| {
            let (g, p, mi) = (
                idx / (kp * methods.len()),
                (idx / methods.len()) % kp,
                idx % methods.len(),
            );
            let seeds = EvalSeeds::of(cfg.seed, p as u64);
            let mut rng = ChaCha8Rng::seed_from_u64(seeds.society);
            let society = Groups::draw(n_agents, groups[g], space, &mut rng);
            let soc = Society {
                policy,
                characters: society.characters(),
                thinkers: Thinkers::One,
                method: methods[mi],
                imagination: &ExactImagination,
                space,
                infer: InferConfig {
                    seed: seeds.infer,
                    ..InferConfig::default()
                },
                observe_steps: 0,
                noise: 0.0,
                without_policy: None,
            };
            let r = soc.evaluate(env.as_mut(), seeds, cfg.steps)?;
            progress();
            Ok(f64::from(r.returns[FOCAL]))
        })
        .collect();
    let thought = thought.into_iter().collect::<Result<Vec<_>, _>>()?;
    let oracle_fce = groups
        .iter()
        .enumerate()
        .map(|(g, &n)| {
            let of = |mi: usize| -> Vec<f64> {
                (0..kp)
                    .map(|p| thought[(g * kp + p) * methods.len() + mi])
                    .collect()
            };
            OracleFce {
                groups: n,
                oracle: of(0),
                fce: of(1),
            }
        })
        .collect();
    Ok((oracle_fce, skipped))
}

/// The number of episodes [`run`] runs (for a progress bar).
pub fn episodes(cfg: &Config, n_agents: usize) -> u64 {
    let m = cfg.characters.len() as u64;
    let k = cfg.placements as u64;
    let g = cfg.fce_groups.iter().filter(|&&n| n <= n_agents).count() as u64;
    m * m * k + 2 * g * k
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space() -> CharacterSpace {
        CharacterSpace::new_box(vec![1.5, 0.1, 0.1], vec![2.0, 0.5, 0.5]).unwrap()
    }

    #[test]
    fn the_mixed_society_keeps_the_others_across_characters() {
        let a = mixed_society(5, &space(), 3, 2, &[1.5, 0.1, 0.1]);
        let b = mixed_society(5, &space(), 3, 2, &[2.0, 0.5, 0.5]);
        assert_eq!(a[1..], b[1..]);
        assert_eq!(b[0], [2.0, 0.5, 0.5]);
        assert_ne!(
            a[1..],
            mixed_society(5, &space(), 3, 3, &[1.5, 0.1, 0.1])[1..]
        );
    }
}
