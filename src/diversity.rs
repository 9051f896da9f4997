//! `eftb diversity`: how much the character shapes behaviour and return, for any
//! character-conditioned policy.
//!
//! ## What is run
//!
//! * **Characters** ([`Selection`]): `corners+centre` (every corner of the checkpoint's
//!   character space's box, then its centre), `grid:N` (`N` evenly spaced values per
//!   component, bounds included), or a JSON list of characters from a file (`@FILE`). A
//!   component whose range is one value gives one value. Of a union of boxes each box in turn
//!   (its corners then its centre, or its grid; a point two boxes share is kept once), so
//!   `driving/ring-eftm`'s character space, one box per target speed `v*`, gives both `v*`
//!   values; of a finite space the grid selections give its points. Every character must lie
//!   in the space.
//! * **Mixed society** (one per placement `p = 0..K`): the focal agent, agent 0, has the
//!   character under study `c`; every other agent `j` has a character drawn from the space,
//!   agent by agent, from a generator seeded `derive(derive(seed, p), 0)` (the same for every
//!   `c`), and the episode is reset with `derive(derive(seed, p), 4)`: placement `p` is the same
//!   road and the same others for every character, so comparisons between characters are
//!   paired. Every agent acts with the checkpoint's policy (deterministic, no exploration) on its
//!   own character, except that the focal agent's policy may be *fed* another character `c'`.
//! * **Swap regret**: for every true `c` and fed `c'`, the focal agent's return under `c` when
//!   its policy is fed `c'`, over the `K` placements. The diagonal (`c' = c`) is the
//!   per-character evaluation.
//! * **Behaviour** (backends with the [`eftb_api::Behaviour`] capability): the focal agent's
//!   measures after every step it acted, averaged over the episode (on the diagonal), and the
//!   episode's ceiling: the per-step reward ceiling times the steps it acted. Headroom is
//!   ceiling − return.
//! * **eta^2** of each measure and of the return: between-character sum of squares over the
//!   total, over characters x placements, with the one-way ANOVA `F` and `p`
//!   ([`crate::stats::one_way_anova`]).
//! * **oracle − fce** at `n = 2` and `3`: `eftb eval`'s societies (the same seeds, through
//!   [`Society::evaluate`], so the numbers equal `eftb eval --method oracle|fce --groups n
//!   --seeds K --seed S` for agent 0), agent 0 thinking ahead with the exact `D`. Skipped (and
//!   said) where the environment has fewer than `n` agents.

use std::fmt::Write as _;
use std::path::Path;
use std::sync::Mutex;

use anyhow::Result;
use eftb_api::{Env, EnvError};
use eftb_baselines::runner::{
    run_episode, EpisodeAgent, PolicyAgent, Society as Groups, StepView, TransitionView,
};
use eftb_baselines::{CharacterSpace, Policy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::eft::infer::InferConfig;
use crate::eft::think::{EvalSeeds, ExactImagination, Method, Society, Thinkers};
use crate::io::{write_atomic, write_csv_atomic};
use crate::{seed, stats};

/// The agent whose character is studied.
pub const FOCAL: usize = 0;
/// `--placements` when not given.
pub const DEFAULT_PLACEMENTS: usize = 10;
/// The societies (numbers of character groups) of the oracle − fce comparison.
pub const FCE_GROUPS: [usize; 2] = [2, 3];
/// The most characters one run takes (the swap-regret matrix has their square of cells).
pub const MAX_CHARACTERS: usize = 100;
/// What the issue expects of a task where characters matter: eta^2 of the mean speed.
pub const EXPECT_ETA2_SPEED: f64 = 0.5;
/// ... the share of swap-regret rows whose own character is best by more than the interval.
pub const EXPECT_OWN_BEST: f64 = 0.8;
/// ... the headroom as a share of the ceiling.
pub const EXPECT_HEADROOM: f64 = 0.1;

/// Why a diversity run cannot start.
#[derive(Debug, thiserror::Error)]
pub enum DiversityError {
    /// A bad `--characters` value or character.
    #[error("--characters: {0}")]
    Characters(String),
    /// A bad count.
    #[error("{flag} {value}: allowed {allowed}")]
    Range {
        flag: &'static str,
        value: String,
        allowed: String,
    },
    /// The environment failed.
    #[error(transparent)]
    Env(#[from] EnvError),
}

/// Which characters to study (`--characters`).
#[derive(Clone, Debug, PartialEq)]
pub enum Selection {
    /// The corners of the space's box, then its centre (of a union: box by box).
    CornersCentre,
    /// `N` evenly spaced values per component.
    Grid(usize),
    /// An explicit list.
    List(Vec<Vec<f32>>),
}

impl Selection {
    /// Parse `corners+centre`, `grid:N` (`N >= 2`), `@FILE` (a JSON list of characters,
    /// `[[c1, c2, ...], ...]`, read now) or such a list inline.
    pub fn parse(s: &str) -> Result<Self, DiversityError> {
        let bad = |d: String| DiversityError::Characters(d);
        if s == "corners+centre" || s == "corners+center" {
            return Ok(Self::CornersCentre);
        }
        if let Some(n) = s.strip_prefix("grid:") {
            let n: usize = n
                .parse()
                .map_err(|_| bad(format!("`{s}`: grid:N needs a whole number N >= 2")))?;
            if n < 2 {
                return Err(bad(format!(
                    "`{s}`: grid:N needs N >= 2 (2 gives the corners)"
                )));
            }
            return Ok(Self::Grid(n));
        }
        if s.trim_start().starts_with('[') {
            let list: Vec<Vec<f32>> = serde_json::from_str(s).map_err(|e| {
                bad(format!(
                    "`{s}`: {e}; expected a JSON list of characters [[c1, c2, ...], ...]"
                ))
            })?;
            if list.is_empty() {
                return Err(bad("the list of characters is empty".into()));
            }
            return Ok(Self::List(list));
        }
        if let Some(path) = s.strip_prefix('@') {
            let text =
                std::fs::read_to_string(path).map_err(|e| bad(format!("reading {path}: {e}")))?;
            let list: Vec<Vec<f32>> = serde_json::from_str(&text).map_err(|e| {
                bad(format!(
                    "{path}: {e}; expected a JSON list of characters [[c1, c2, ...], ...]"
                ))
            })?;
            if list.is_empty() {
                return Err(bad(format!("{path}: the list of characters is empty")));
            }
            return Ok(Self::List(list));
        }
        Err(bad(format!(
            "`{s}`: allowed corners+centre, grid:N (N values per component) or @FILE (a JSON list)"
        )))
    }

    /// The characters, checked against `space` (components named by `names`).
    pub fn characters(
        &self,
        space: &CharacterSpace,
        names: &[String],
    ) -> Result<Vec<Vec<f32>>, DiversityError> {
        let k = space.dim();
        // A grid of `n` values per component over the box `lo..hi`.
        let grid = |lo: &[f32], hi: &[f32], n: usize| -> Vec<Vec<f32>> {
            let mut out: Vec<Vec<f32>> = vec![Vec::new()];
            for i in 0..k {
                let vals: Vec<f32> = if hi[i] <= lo[i] {
                    vec![lo[i]]
                } else {
                    (0..n)
                        .map(|j| lo[i] + (hi[i] - lo[i]) * j as f32 / (n - 1) as f32)
                        .collect()
                };
                out = out
                    .iter()
                    .flat_map(|p| {
                        vals.iter().map(move |v| {
                            let mut q = p.clone();
                            q.push(*v);
                            q
                        })
                    })
                    .collect();
            }
            out
        };
        // The boxes the grids are laid over: a union's own boxes, one after the other (its
        // bounding box would put most grid points in the gaps between them: driving/ring-eftm's
        // v* boxes), else the space's box.
        let boxes: Vec<(Vec<f32>, Vec<f32>)> = match space {
            CharacterSpace::Union { boxes } => boxes
                .iter()
                .map(|b| (b.low.clone(), b.high.clone()))
                .collect(),
            _ => vec![space.bounds()],
        };
        let centre = |lo: &[f32], hi: &[f32]| -> Vec<f32> {
            lo.iter().zip(hi).map(|(l, h)| 0.5 * (l + h)).collect()
        };
        let mut list = match (self, space) {
            (Self::List(l), _) => l.clone(),
            (_, CharacterSpace::Finite { points }) => points.clone(),
            (Self::Grid(n), _) => boxes.iter().flat_map(|(l, h)| grid(l, h, *n)).collect(),
            (Self::CornersCentre, _) => boxes
                .iter()
                .flat_map(|(l, h)| {
                    let mut g = grid(l, h, 2);
                    g.push(centre(l, h));
                    g
                })
                .collect(),
        };
        if !matches!(self, Self::List(_)) {
            list.retain(|c| space.contains(c));
            let mut seen: Vec<Vec<f32>> = Vec::new();
            list.retain(|c| {
                let new = !seen.contains(c);
                if new {
                    seen.push(c.clone());
                }
                new
            });
        }
        if list.len() > MAX_CHARACTERS {
            return Err(DiversityError::Characters(format!(
                "{} characters; allowed at most {MAX_CHARACTERS} (the swap-regret matrix runs \
                 their square of cells): use a coarser grid",
                list.len()
            )));
        }
        for (index, c) in list.iter().enumerate() {
            check_character(index, c, space, names)?;
        }
        Ok(list)
    }
}

/// Refuse a character of the wrong length, not finite or outside `space`, naming its index,
/// the component and the allowed range.
pub fn check_character(
    index: usize,
    c: &[f32],
    space: &CharacterSpace,
    names: &[String],
) -> Result<(), DiversityError> {
    let k = space.dim();
    let bad = |d: String| DiversityError::Characters(format!("character {index}: {d}"));
    if c.len() != k {
        return Err(bad(format!(
            "{} values; allowed {k}, one per reward component ({})",
            c.len(),
            names.join(", ")
        )));
    }
    let (lo, hi) = space.bounds();
    for (i, v) in c.iter().enumerate() {
        let name = names.get(i).map_or("?", String::as_str);
        if !v.is_finite() || *v < lo[i] || *v > hi[i] {
            return Err(bad(format!(
                "component {} ({name}) = {v} is outside the character space: allowed [{}, {}]",
                i + 1,
                lo[i],
                hi[i]
            )));
        }
    }
    if !space.contains(c) {
        return Err(bad(format!(
            "{c:?} is outside the character space (inside its bounds, but in none of its parts: {})",
            serde_json::to_string(space).unwrap_or_default()
        )));
    }
    Ok(())
}

/// What to run.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// The characters studied.
    pub characters: Vec<Vec<f32>>,
    /// `K`, the mixed societies (evaluation seeds) per character.
    pub placements: usize,
    /// Steps per episode.
    pub steps: usize,
    /// Base seed.
    pub seed: u64,
    /// The `n` of the oracle − fce comparison.
    pub fce_groups: Vec<usize>,
}

/// oracle and fce returns of agent 0 in `n`-group societies, one per placement.
#[derive(Clone, Debug, PartialEq)]
pub struct OracleFce {
    pub groups: usize,
    pub oracle: Vec<f64>,
    pub fce: Vec<f64>,
}

/// Everything a run measured; the tables are functions of it.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    pub env: String,
    /// The reward components' names (the characters' components).
    pub components: Vec<String>,
    /// The backend's behaviour measures (empty without the capability).
    pub measure_names: Vec<String>,
    pub characters: Vec<Vec<f32>>,
    pub placements: usize,
    pub steps: usize,
    pub seed: u64,
    /// `[true][fed][placement]`: the focal agent's return under the true character.
    pub swap: Vec<Vec<Vec<f64>>>,
    /// `[character][placement][measure]`: the focal agent's per-step means, fed its own
    /// character (rows empty without the capability).
    pub measures: Vec<Vec<Vec<f64>>>,
    /// `[character][placement]`: the episode's reward ceiling, where the backend has one.
    pub ceilings: Vec<Vec<Option<f64>>>,
    pub oracle_fce: Vec<OracleFce>,
    /// The oracle − fce societies not run, with why.
    pub skipped: Vec<(usize, String)>,
}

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
    let n_agents = env.n_agents();
    let m = cfg.characters.len();
    let kp = cfg.placements;
    let template = Mutex::new(env.fork());
    let fork = || template.lock().unwrap_or_else(|e| e.into_inner()).fork();
    let measure_names: Vec<String> = env
        .behaviour()
        .map(|b| b.measure_names().iter().map(|s| s.to_string()).collect())
        .unwrap_or_default();
    // Every (true, fed, placement) episode, in that order.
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
    // oracle and fce in eftb eval's n-group societies.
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
    Ok(Outcome {
        env: env.spec().id.clone(),
        components: names,
        measure_names,
        characters: cfg.characters.clone(),
        placements: kp,
        steps: cfg.steps,
        seed: cfg.seed,
        swap,
        measures,
        ceilings,
        oracle_fce,
        skipped,
    })
}

/// The number of episodes [`run`] runs (for a progress bar).
pub fn episodes(cfg: &Config, n_agents: usize) -> u64 {
    let m = cfg.characters.len() as u64;
    let k = cfg.placements as u64;
    let g = cfg.fce_groups.iter().filter(|&&n| n <= n_agents).count() as u64;
    m * m * k + 2 * g * k
}

/// eta^2 and the ANOVA of one quantity over characters x placements.
#[derive(Clone, Debug, PartialEq)]
pub struct Eta2Row {
    /// A measure's name, or `return`.
    pub quantity: String,
    pub anova: stats::Anova,
}

/// One swap-regret row: true character `index`, its own-character return against the best
/// other fed character's.
#[derive(Clone, Debug, PartialEq)]
pub struct SwapRow {
    pub index: usize,
    /// Mean return fed each character (the row of the matrix).
    pub means: Vec<f64>,
    /// The fed character (other than the true one) with the highest mean return.
    pub best_other: Option<usize>,
    /// Paired differences own − best other over the placements.
    pub margin: Option<stats::Summary>,
}

impl SwapRow {
    /// Whether the own character is the row's best by more than the interval: the 95 % paired
    /// t-interval of own − best other lies above 0.
    pub fn own_best(&self) -> Option<bool> {
        self.margin.map(|s| s.low() > 0.0)
    }
}

/// The headline figures, beside what the issue expects of a task where characters matter.
#[derive(Clone, Debug, PartialEq)]
pub struct Headline {
    /// eta^2 of the mean speed (backends with a `speed` measure).
    pub eta2_speed: Option<f64>,
    /// eta^2 of the return.
    pub eta2_return: f64,
    /// The share of swap-regret rows whose own character is best by more than the interval.
    pub own_best_share: Option<f64>,
    /// Mean headroom over the mean ceiling, over characters and placements.
    pub headroom_share: Option<f64>,
    /// The largest change of the mean return under the true character from feeding another,
    /// relative to the own-character return.
    pub max_swap_change: f64,
    /// The largest swap regret: own-character mean return minus fed-another's, over the rows
    /// (`NaN` with one character; negative where feeding any other character helps).
    pub max_regret: f64,
}

impl Outcome {
    /// eta^2 of every measure, then of the return.
    pub fn eta2(&self) -> Vec<Eta2Row> {
        let mut out: Vec<Eta2Row> = self
            .measure_names
            .iter()
            .enumerate()
            .map(|(j, name)| {
                let groups: Vec<Vec<f64>> = self
                    .measures
                    .iter()
                    .map(|rows| rows.iter().filter_map(|r| r.get(j).copied()).collect())
                    .collect();
                Eta2Row {
                    quantity: name.clone(),
                    anova: stats::one_way_anova(&groups),
                }
            })
            .collect();
        let returns: Vec<Vec<f64>> = (0..self.characters.len())
            .map(|c| self.swap[c][c].clone())
            .collect();
        out.push(Eta2Row {
            quantity: "return".into(),
            anova: stats::one_way_anova(&returns),
        });
        // The return as a share of the ceiling: the character's reward weights scale the return
        // (eta^2 of the return is near 1 whenever they differ); this share is what is left.
        let shares: Option<Vec<Vec<f64>>> = (0..self.characters.len())
            .map(|c| {
                self.ceilings[c]
                    .iter()
                    .zip(&self.swap[c][c])
                    .map(|(ceil, r)| ceil.filter(|x| *x > 0.0).map(|x| r / x))
                    .collect()
            })
            .collect();
        if let Some(shares) = shares {
            out.push(Eta2Row {
                quantity: "return_share".into(),
                anova: stats::one_way_anova(&shares),
            });
        }
        out
    }

    /// The swap-regret rows.
    pub fn swap_rows(&self) -> Vec<SwapRow> {
        let m = self.characters.len();
        (0..m)
            .map(|t| {
                let means: Vec<f64> = self.swap[t].iter().map(|xs| stats::mean(xs)).collect();
                let best_other = (0..m)
                    .filter(|&f| f != t)
                    .max_by(|&a, &b| means[a].total_cmp(&means[b]));
                let margin = best_other.map(|b| {
                    let d: Vec<f64> = self.swap[t][t]
                        .iter()
                        .zip(&self.swap[t][b])
                        .map(|(own, other)| own - other)
                        .collect();
                    stats::ci95(&d)
                });
                SwapRow {
                    index: t,
                    means,
                    best_other,
                    margin,
                }
            })
            .collect()
    }

    /// Per character: headroom (ceiling − return) over the placements, where there is a ceiling.
    pub fn headroom(&self, c: usize) -> Option<(stats::Summary, f64)> {
        let ceil: Option<Vec<f64>> = self.ceilings[c].iter().copied().collect();
        let ceil = ceil?;
        let h: Vec<f64> = ceil
            .iter()
            .zip(&self.swap[c][c])
            .map(|(c, r)| c - r)
            .collect();
        // The ceiling bounds the return: headroom is at least 0.
        Some((
            stats::t_interval_within(&h, 0.95, 0.0, f64::INFINITY),
            stats::mean(&ceil),
        ))
    }

    /// The headline figures.
    pub fn headline(&self) -> Headline {
        let eta = self.eta2();
        let eta2_speed = eta
            .iter()
            .find(|r| r.quantity == "speed")
            .map(|r| r.anova.eta2);
        let eta2_return = eta
            .iter()
            .find(|r| r.quantity == "return")
            .map_or(f64::NAN, |r| r.anova.eta2);
        let rows = self.swap_rows();
        let verdicts: Vec<bool> = rows.iter().filter_map(SwapRow::own_best).collect();
        let own_best_share = (!verdicts.is_empty())
            .then(|| verdicts.iter().filter(|v| **v).count() as f64 / verdicts.len() as f64);
        let hs: Option<Vec<(stats::Summary, f64)>> = (0..self.characters.len())
            .map(|c| self.headroom(c))
            .collect();
        let headroom_share = hs.filter(|v| !v.is_empty()).map(|v| {
            let h: f64 = v.iter().map(|(s, _)| s.mean).sum();
            let c: f64 = v.iter().map(|(_, c)| c).sum();
            h / c
        });
        let max_swap_change = rows
            .iter()
            .flat_map(|r| {
                let own = r.means[r.index];
                r.means.iter().map(move |x| ((x - own) / own).abs())
            })
            .filter(|x| x.is_finite())
            .fold(0.0, f64::max);
        let max_regret = rows
            .iter()
            .flat_map(|r| {
                let own = r.means[r.index];
                r.means
                    .iter()
                    .enumerate()
                    .filter(move |(f, _)| *f != r.index)
                    .map(move |(_, x)| own - x)
            })
            .fold(f64::NAN, f64::max);
        Headline {
            max_regret,
            eta2_speed,
            eta2_return,
            own_best_share,
            headroom_share,
            max_swap_change,
        }
    }

    fn char_header(&self) -> Vec<String> {
        (1..=self.components.len())
            .map(|k| format!("c_{k}"))
            .collect()
    }

    fn char_cells(&self, c: usize) -> Vec<String> {
        self.characters[c].iter().map(|v| v.to_string()).collect()
    }

    /// Write every table and `summary.md` into `dir`, each file atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let m = self.characters.len();
        let h = |v: &[&str]| -> Vec<String> { v.iter().map(|s| s.to_string()).collect() };
        // characters.csv
        let mut header = h(&["index"]);
        header.extend(self.char_header());
        write_csv_atomic(
            &dir.join("characters.csv"),
            &header,
            (0..m).map(|c| {
                let mut r = vec![c.to_string()];
                r.extend(self.char_cells(c));
                r
            }),
        )?;
        // per_character.csv
        let mut header = h(&["index"]);
        header.extend(self.char_header());
        header.push("placement".into());
        header.extend(self.measure_names.iter().cloned());
        header.extend(h(&["return", "ceiling", "headroom", "return_share"]));
        let mut rows = Vec::new();
        for c in 0..m {
            for p in 0..self.placements {
                let mut r = vec![c.to_string()];
                r.extend(self.char_cells(c));
                r.push(p.to_string());
                let ms = &self.measures[c][p];
                r.extend((0..self.measure_names.len()).map(|j| opt(ms.get(j).copied())));
                let ret = self.swap[c][c][p];
                let ceil = self.ceilings[c][p];
                r.push(ret.to_string());
                r.push(opt(ceil));
                r.push(opt(ceil.map(|x| x - ret)));
                r.push(opt(ceil.filter(|x| *x > 0.0).map(|x| ret / x)));
                rows.push(r);
            }
        }
        write_csv_atomic(&dir.join("per_character.csv"), &header, rows)?;
        // eta2.csv
        let eta = self.eta2();
        write_csv_atomic(
            &dir.join("eta2.csv"),
            &h(&[
                "quantity",
                "eta2",
                "f",
                "df_between",
                "df_within",
                "p",
                "characters",
                "placements",
            ]),
            eta.iter().map(|e| {
                vec![
                    e.quantity.clone(),
                    num(e.anova.eta2),
                    num(e.anova.f),
                    e.anova.df_between.to_string(),
                    e.anova.df_within.to_string(),
                    num(e.anova.p),
                    m.to_string(),
                    self.placements.to_string(),
                ]
            }),
        )?;
        // swap_regret.csv (the matrix) and swap_regret_cells.csv (with intervals)
        let rows = self.swap_rows();
        let mut header = h(&["true_index"]);
        header.extend((0..m).map(|f| format!("fed_{f}")));
        header.extend(h(&[
            "best_other",
            "margin",
            "margin_ci95_low",
            "margin_ci95_high",
            "own_best",
        ]));
        write_csv_atomic(
            &dir.join("swap_regret.csv"),
            &header,
            rows.iter().map(|r| {
                let mut v = vec![r.index.to_string()];
                v.extend(r.means.iter().map(|x| x.to_string()));
                v.push(r.best_other.map_or(String::new(), |b| b.to_string()));
                v.push(opt(r.margin.map(|s| s.mean)));
                v.push(opt(r.margin.map(|s| s.low())));
                v.push(opt(r.margin.map(|s| s.high())));
                v.push(r.own_best().map_or(String::new(), |b| b.to_string()));
                v
            }),
        )?;
        let mut cells = Vec::new();
        for (t, row) in rows.iter().enumerate() {
            for f in 0..m {
                let s = stats::ci95(&self.swap[t][f]);
                let own = row.means[t];
                cells.push(vec![
                    t.to_string(),
                    f.to_string(),
                    self.placements.to_string(),
                    s.mean.to_string(),
                    num(s.low()),
                    num(s.high()),
                    (own - s.mean).to_string(),
                ]);
            }
        }
        write_csv_atomic(
            &dir.join("swap_regret_cells.csv"),
            &h(&[
                "true_index",
                "fed_index",
                "placements",
                "mean",
                "ci95_low",
                "ci95_high",
                "regret",
            ]),
            cells,
        )?;
        // headroom.csv
        let mut header = h(&["index"]);
        header.extend(self.char_header());
        header.extend(h(&[
            "placements",
            "return_mean",
            "ceiling_mean",
            "headroom_mean",
            "headroom_ci95_low",
            "headroom_ci95_high",
            "headroom_pct",
        ]));
        write_csv_atomic(
            &dir.join("headroom.csv"),
            &header,
            (0..m).map(|c| {
                let mut r = vec![c.to_string()];
                r.extend(self.char_cells(c));
                r.push(self.placements.to_string());
                r.push(stats::mean(&self.swap[c][c]).to_string());
                match self.headroom(c) {
                    Some((s, ceil)) => r.extend([
                        ceil.to_string(),
                        s.mean.to_string(),
                        num(s.low()),
                        num(s.high()),
                        (100.0 * s.mean / ceil).to_string(),
                    ]),
                    None => r.extend(vec![String::new(); 5]),
                }
                r
            }),
        )?;
        // oracle_fce.csv and oracle_fce_placements.csv
        let mut sum = Vec::new();
        let mut per = Vec::new();
        for o in &self.oracle_fce {
            let d: Vec<f64> = o.oracle.iter().zip(&o.fce).map(|(a, b)| a - b).collect();
            let s = stats::ci95(&d);
            let t = stats::paired_t_test(&o.oracle, &o.fce);
            sum.push(vec![
                o.groups.to_string(),
                o.oracle.len().to_string(),
                stats::mean(&o.oracle).to_string(),
                stats::mean(&o.fce).to_string(),
                s.mean.to_string(),
                num(s.low()),
                num(s.high()),
                opt(t.map(|t| t.p)),
            ]);
            for (p, (a, b)) in o.oracle.iter().zip(&o.fce).enumerate() {
                per.push(vec![
                    o.groups.to_string(),
                    p.to_string(),
                    a.to_string(),
                    b.to_string(),
                    (a - b).to_string(),
                ]);
            }
        }
        write_csv_atomic(
            &dir.join("oracle_fce.csv"),
            &h(&[
                "n",
                "placements",
                "oracle_mean",
                "fce_mean",
                "diff_mean",
                "diff_ci95_low",
                "diff_ci95_high",
                "p",
            ]),
            sum,
        )?;
        write_csv_atomic(
            &dir.join("oracle_fce_placements.csv"),
            &h(&["n", "placement", "oracle", "fce", "diff"]),
            per,
        )?;
        let md = self.summary_markdown();
        write_atomic(&dir.join("summary.md"), |w| Ok(w.write_all(md.as_bytes())?))
    }

    /// The Markdown summary (`summary.md`).
    pub fn summary_markdown(&self) -> String {
        let hl = self.headline();
        let m = self.characters.len();
        let mut s = String::new();
        let _ = writeln!(s, "# Character diversity on `{}`\n", self.env);
        let _ = writeln!(
            s,
            "{m} characters x {} placements x {} steps, seed {}. Agent 0 has the character \
             under study; every other agent a character drawn from the space per placement (the \
             same for every character). Files: `per_character.csv`, `eta2.csv`, \
             `swap_regret.csv`, `swap_regret_cells.csv`, `headroom.csv`, `oracle_fce.csv`.\n",
            self.placements, self.steps, self.seed
        );
        let _ = writeln!(
            s,
            "| figure | value | a character-blind policy | a task where characters matter |"
        );
        let _ = writeln!(s, "|---|---|---|---|");
        let pct = |x: f64| format!("{:.1} %", 100.0 * x);
        let _ = writeln!(
            s,
            "| eta² of mean speed | {} | 0 | >= {EXPECT_ETA2_SPEED} |",
            hl.eta2_speed
                .map_or("unavailable (no behaviour measures)".into(), |x| format!(
                    "{x:.3}"
                ))
        );
        let _ = writeln!(
            s,
            "| own character best in swap-regret rows (by more than the 95 % interval) | {} | 0 % | >= {} |",
            hl.own_best_share.map_or("n/a (one character)".into(), pct),
            pct(EXPECT_OWN_BEST)
        );
        let _ = writeln!(
            s,
            "| largest swap regret (own − fed, mean over placements) | {} | 0 | |",
            fmt3(hl.max_regret)
        );
        let _ = writeln!(
            s,
            "| largest change of the return from feeding another character | {} | 0 % | |",
            pct(hl.max_swap_change)
        );
        let _ = writeln!(
            s,
            "| headroom (ceiling − return) / ceiling | {} | | >= {} |",
            hl.headroom_share
                .map_or("unavailable (no reward ceiling)".into(), pct),
            pct(EXPECT_HEADROOM)
        );
        let _ = writeln!(
            s,
            "| eta² of return (the reward weights scale it) | {} | | |",
            fmt3(hl.eta2_return)
        );
        if let Some(e) = self.eta2().iter().find(|e| e.quantity == "return_share") {
            let _ = writeln!(
                s,
                "| eta² of return / ceiling | {} | | |",
                fmt3(e.anova.eta2)
            );
        }
        s.push('\n');
        if self.measure_names.is_empty() {
            let _ = writeln!(
                s,
                "Behaviour measures are unavailable: `{}` offers no `behaviour` capability \
                 (return-based figures only).\n",
                self.env
            );
        }
        let _ = writeln!(s, "## eta² (between-character share of variance)\n");
        let _ = writeln!(s, "| quantity | eta² | F | p |");
        let _ = writeln!(s, "|---|---|---|---|");
        for e in self.eta2() {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                e.quantity,
                fmt3(e.anova.eta2),
                fmt3(e.anova.f),
                fmt3(e.anova.p)
            );
        }
        let _ = writeln!(s, "\n## Per character (means over placements)\n");
        let mut head = String::from("| # | character |");
        let mut rule = String::from("|---|---|");
        for n in &self.measure_names {
            let _ = write!(head, " {n} |");
            rule.push_str("---|");
        }
        head.push_str(" return | headroom % |");
        rule.push_str("---|---|");
        let _ = writeln!(s, "{head}\n{rule}");
        for c in 0..m {
            let _ = write!(s, "| {c} | {:?} |", self.characters[c]);
            for j in 0..self.measure_names.len() {
                let xs: Vec<f64> = self.measures[c]
                    .iter()
                    .filter_map(|r| r.get(j).copied())
                    .collect();
                let _ = write!(s, " {:.4} |", stats::mean(&xs));
            }
            let hr = self.headroom(c).map_or(String::new(), |(h, ceil)| {
                format!("{:.2}", 100.0 * h.mean / ceil)
            });
            let _ = writeln!(s, " {:.2} | {hr} |", stats::mean(&self.swap[c][c]));
        }
        let _ = writeln!(s, "\n## oracle − fce (agent 0 thinking ahead, exact D)\n");
        if self.oracle_fce.is_empty() && self.skipped.is_empty() {
            let _ = writeln!(s, "Not run.");
        }
        for o in &self.oracle_fce {
            let d: Vec<f64> = o.oracle.iter().zip(&o.fce).map(|(a, b)| a - b).collect();
            let _ = writeln!(
                s,
                "- n = {}: oracle {:.2}, fce {:.2}, oracle − fce {}",
                o.groups,
                stats::mean(&o.oracle),
                stats::mean(&o.fce),
                stats::ci95(&d).mean_pm(|v| format!("{v:.3}"))
            );
        }
        for (n, why) in &self.skipped {
            let _ = writeln!(s, "- n = {n}: not run ({why})");
        }
        s
    }
}

/// A number for a CSV cell: empty when `NaN`.
fn num(x: f64) -> String {
    if x.is_nan() {
        String::new()
    } else {
        x.to_string()
    }
}

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), num)
}

fn fmt3(x: f64) -> String {
    if x.is_nan() {
        "—".into()
    } else {
        format!("{x:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space() -> CharacterSpace {
        CharacterSpace::new_box(vec![1.5, 0.1, 0.1], vec![2.0, 0.5, 0.5]).unwrap()
    }

    fn names() -> Vec<String> {
        ["R1", "R2", "R3"].iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn selections_expand_over_the_space() {
        let cc = Selection::parse("corners+centre").unwrap();
        let c = cc.characters(&space(), &names()).unwrap();
        assert_eq!(c.len(), 9);
        assert_eq!(c[0], [1.5, 0.1, 0.1]);
        assert_eq!(c[7], [2.0, 0.5, 0.5]);
        assert_eq!(c[8], [1.75, 0.3, 0.3]);
        let g = Selection::parse("grid:3").unwrap();
        assert_eq!(g.characters(&space(), &names()).unwrap().len(), 27);
        // A degenerate component gives one value.
        let flat = CharacterSpace::new_box(vec![1.0, 0.2], vec![2.0, 0.2]).unwrap();
        let two = ["a".to_string(), "b".to_string()];
        assert_eq!(cc.characters(&flat, &two).unwrap().len(), 3);
        // A union, box by box: driving/ring-eftm's one box per v* gives both v* values (its
        // bounding box's corners would have both R1 weights 0 or both 2.1, outside the space).
        let eftm = CharacterSpace::from_json(
            r#"{"kind": "union", "boxes": [
                {"low": [1.5, 0, 0.1, 0.1], "high": [2.1, 0, 0.5, 0.5]},
                {"low": [0, 1.5, 0.1, 0.1], "high": [0, 2.1, 0.5, 0.5]}]}"#,
            4,
        )
        .unwrap();
        let four: Vec<String> = ["R1@3.5", "R1@4.0", "R2", "R3"].map(String::from).to_vec();
        let c = cc.characters(&eftm, &four).unwrap();
        assert_eq!(c.len(), 18);
        assert_eq!(c[0], [1.5, 0.0, 0.1, 0.1]);
        assert_eq!(c[8], [1.8, 0.0, 0.3, 0.3]);
        assert_eq!(c[17], [0.0, 1.8, 0.3, 0.3]);
        assert!(c.iter().all(|x| (x[0] == 0.0) != (x[1] == 0.0)));
        assert_eq!(g.characters(&eftm, &four).unwrap().len(), 54);
        // Touching boxes: a shared corner once.
        let touching = CharacterSpace::from_json(
            r#"{"kind": "union", "boxes": [{"low": [0, 0], "high": [1, 1]},
                {"low": [1, 0], "high": [2, 1]}]}"#,
            2,
        )
        .unwrap();
        assert_eq!(cc.characters(&touching, &two).unwrap().len(), 8);
        for bad in ["grid:1", "grid:x", "corners", "@/nonexistent/x.json"] {
            let e = Selection::parse(bad).unwrap_err().to_string();
            assert!(e.starts_with("--characters"), "{e}");
        }
    }

    #[test]
    fn a_character_outside_the_space_is_refused_by_index_component_and_range() {
        let l = Selection::List(vec![vec![1.6, 0.2, 0.2], vec![1.6, 0.9, 0.2]]);
        let e = l.characters(&space(), &names()).unwrap_err().to_string();
        assert!(e.contains("character 1"), "{e}");
        assert!(e.contains("component 2 (R2) = 0.9"), "{e}");
        assert!(e.contains("[0.1, 0.5]"), "{e}");
        let l = Selection::List(vec![vec![1.6, 0.2]]);
        let e = l.characters(&space(), &names()).unwrap_err().to_string();
        assert!(e.contains("character 0: 2 values; allowed 3"), "{e}");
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
