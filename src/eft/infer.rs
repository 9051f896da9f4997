//! Character inference (the paper's Algorithm 2, Eq. 2) and the observer that collects the
//! trajectories it needs.
//!
//! Given another agent's observed `(o_t, a_t)`, find the character that makes the shared policy
//! reproduce its actions:
//! `c_hat = argmax_c (1/T) sum_t [ sum_j ln N(a^c_{t,j}; mu_j(o_t; c), s^2) - pen_t(c) ]`,
//! where `mu` is the actor's continuous output (actor space `[-1, 1]`), `s` a fixed std, and the
//! discrete penalty `pen_t = |x*_t - abar_t(o_t; c)|` counts only when `g(abar_t) != a^d_t`
//! (`abar` the proto-action, `x*` the centre of the observed value's bin, which for `W = 1` is
//! the paper's `a*_d` up to the bin scaling). Appendix F's signs are wrong; this is the correct
//! Gaussian log-likelihood (PAPER.md). The whole trajectory is one batch through the actor; the
//! gradient with respect to `c` is the sum of the actor's input gradients over the batch. Adam
//! ascends it and each step is projected onto the character space. It starts at the centre of
//! the space, of every box of a union (a projected ascent never crosses the gap between boxes);
//! optional restarts begin from characters drawn from the space; the best final objective wins.
//!
//! Under observation noise the errors-in-variables likelihood ([`LikelihoodKind::Eiv`]) widens
//! each step's Gaussian by the noise carried through the policy: variance
//! `s^2 + noise^2 |d mu_j / d o|^2`, its gradient exact (second derivatives through the actor).
//!
//! The objective comes from the policy's [`CharacterModel`] (any character-conditioned learner
//! can offer one; the TD3 actor's is `eftb_baselines::td3::ActorLikelihood`, the formula above).

use std::collections::BTreeMap;

use eftb_api::{Action, Env};
pub use eftb_baselines::policy::Trajectory;
use eftb_baselines::{Adam, CharacterModel, CharacterSpace, DiscreteScore};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// The paper's convergence criterion (tex line 312): L1 <= 5e-4. The default of
/// `infer.converge_l1` and `eftb report --converge-l1`.
pub const CONVERGE_L1: f64 = 5e-4;

/// Our own, looser criterion (L1 < 0.05), reported beside the paper's and labelled as ours
/// (`ours_*` columns of `infer_reach.csv`). It was the only criterion before.
pub const REACH_L1: f64 = 0.05;

/// Collects `(o_j, a_j)` of the agents one agent sees, with optional Gaussian noise of std
/// `noise` on each observed value (the paper's trajectory-noise study).
pub struct Observer {
    /// The observing agent.
    pub me: usize,
    /// Std of the Gaussian noise added to each observed value; 0 records exactly.
    pub noise: f32,
    rng: ChaCha8Rng,
    /// By observed agent: its observations and actions, in step order (agents it never saw have none).
    pub trajectories: BTreeMap<usize, Trajectory>,
    visible: Vec<usize>,
    buf: Vec<f32>,
}

impl Observer {
    /// An observer for agent `me`; `seed` drives the noise.
    pub fn new(me: usize, noise: f32, seed: u64) -> Self {
        Self {
            me,
            noise,
            rng: ChaCha8Rng::seed_from_u64(seed),
            trajectories: BTreeMap::new(),
            visible: Vec::new(),
            buf: Vec::new(),
        }
    }

    /// Record what `me` sees before a step: each visible agent's observation and the action it
    /// is about to take (`actions` is the joint action about to be stepped).
    pub fn record(&mut self, env: &dyn Env, actions: &[Action]) {
        env.visible_agents(self.me, &mut self.visible);
        let normal = (self.noise > 0.0).then(|| Normal::new(0.0f32, self.noise).expect("std > 0"));
        for &j in &self.visible {
            if env.status(j).done() {
                continue;
            }
            let spec = &env.spec().agents[j];
            self.buf.resize(spec.observation.dim(), 0.0);
            env.observe(j, &mut self.buf);
            if let Some(n) = &normal {
                for v in self.buf.iter_mut() {
                    *v += n.sample(&mut self.rng);
                }
            }
            self.trajectories
                .entry(j)
                .or_insert_with(|| Trajectory::for_agent(spec))
                .push(&self.buf, &actions[j]);
        }
    }
}

/// Which likelihood inference ascends (`eftb infer --likelihood`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LikelihoodKind {
    /// The paper's: the observed observation taken as exact ([`CharacterModel::likelihood`]).
    #[default]
    Default,
    /// Errors in variables: each continuous action's variance is `sigma^2 + s^2 |d mu / d o|^2`
    /// for observation noise `s` ([`CharacterModel::likelihood_eiv`]).
    Eiv,
}

impl LikelihoodKind {
    /// The names `--likelihood` and the suite key `infer.likelihood` take.
    pub const NAMES: &'static [&'static str] = &["default", "eiv"];

    /// Parse a name, refusing an unknown one with the allowed names.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "default" => Ok(Self::Default),
            "eiv" => Ok(Self::Eiv),
            other => Err(format!("`{other}`: allowed {}", Self::NAMES.join(", "))),
        }
    }

    /// The name [`LikelihoodKind::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::Eiv => "eiv",
        }
    }

    fn is_default(&self) -> bool {
        *self == Self::Default
    }
}

/// How the discrete part of an action is scored (`--discrete-likelihood`; see
/// [`eftb_baselines::discrete_score`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DiscreteKind {
    /// The paper's penalty where the action has a continuous part, the categorical where the
    /// action is purely discrete (where the penalty cannot identify a character).
    #[default]
    Auto,
    /// The paper's penalty `w |x* - abar|` outside the observed bin (Appendix F).
    Penalty,
    /// The ordered-probit categorical: `w ln P(a^d | abar)` with the proto-action's noise std
    /// `sigma`, the continuous part's `s`.
    Categorical,
}

impl DiscreteKind {
    /// The names `--discrete-likelihood` and the suite keys take.
    pub const NAMES: &'static [&'static str] = &["auto", "penalty", "categorical"];

    /// One of [`DiscreteKind::NAMES`]; anything else is an error naming the allowed ones.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "penalty" => Ok(Self::Penalty),
            "categorical" => Ok(Self::Categorical),
            other => Err(format!("`{other}`: allowed {}", Self::NAMES.join(", "))),
        }
    }

    /// The name as [`DiscreteKind::parse`] takes it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Penalty => "penalty",
            Self::Categorical => "categorical",
        }
    }

    fn is_auto(&self) -> bool {
        *self == Self::Auto
    }
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

/// Inference settings; defaults follow the authors' code (Adam lr 1e-2, s = 0.4) with the
/// iteration count of Fig. 3 (500).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct InferConfig {
    /// Gradient iterations L per start (default 500, Fig. 3).
    pub iterations: usize,
    /// Adam's learning rate (default 1e-2, the authors' code).
    pub lr: f32,
    /// Std `s` of the Gaussian likelihood of the continuous part (actor space).
    pub sigma: f32,
    /// Weight of the discrete term (the penalty, or the categorical's log-probability).
    pub discrete_weight: f32,
    /// How the discrete part is scored (not written when `auto`).
    #[serde(skip_serializing_if = "DiscreteKind::is_auto")]
    pub discrete: DiscreteKind,
    /// Starts: the space's own ([`CharacterSpace::starts`]: the centre of the box, of each box
    /// of a union), then `restarts - 1` more drawn from the space. The best final fit wins.
    pub restarts: usize,
    /// Seeds the random starts after the space's own.
    pub seed: u64,
    /// The likelihood ascended (not written when it is the default, so older configurations
    /// serialise as before).
    #[serde(skip_serializing_if = "LikelihoodKind::is_default")]
    pub likelihood: LikelihoodKind,
    /// Std of the observation noise the errors-in-variables likelihood assumes (the run's
    /// `--noise`); unused by the default likelihood.
    #[serde(skip_serializing_if = "is_zero")]
    pub obs_noise: f32,
}

impl Default for InferConfig {
    fn default() -> Self {
        Self {
            iterations: 500,
            lr: 1e-2,
            sigma: 0.4,
            discrete_weight: 1.0,
            discrete: DiscreteKind::Auto,
            restarts: 1,
            seed: 0,
            likelihood: LikelihoodKind::Default,
            obs_noise: 0.0,
        }
    }
}

impl InferConfig {
    /// How many optimisations [`infer_character`] runs on `space`: the space's own starts, then
    /// `restarts - 1` random ones.
    pub fn starts(&self, space: &CharacterSpace) -> usize {
        space.starts().len() + self.restarts.saturating_sub(1)
    }

    /// The score of the discrete part of `traj`'s actions, refusing a choice that cannot
    /// identify a character: the penalty on a purely discrete action (flat inside the observed
    /// bins, its maximum a region), or no score at all (`discrete_weight = 0`) on one.
    pub fn discrete_score(&self, traj: &Trajectory) -> Result<DiscreteScore, String> {
        let purely_discrete = traj.has_discrete && traj.cont_dim == 0;
        let kind = match self.discrete {
            DiscreteKind::Auto if purely_discrete => DiscreteKind::Categorical,
            DiscreteKind::Auto => DiscreteKind::Penalty,
            k => k,
        };
        if purely_discrete && kind == DiscreteKind::Penalty {
            return Err("discrete likelihood `penalty` on a purely discrete action: the penalty is 0 wherever the policy reproduces the observed values, so it has no gradient there and its maximum is a region of characters, not one; use `categorical` (or `auto`)".into());
        }
        if purely_discrete && self.discrete_weight == 0.0 {
            return Err("discrete_weight = 0 on a purely discrete action: nothing of the behaviour is scored; allowed > 0".into());
        }
        Ok(match kind {
            DiscreteKind::Categorical => DiscreteScore::Categorical {
                sigma: self.sigma,
                weight: self.discrete_weight,
            },
            _ => DiscreteScore::Penalty {
                weight: self.discrete_weight,
            },
        })
    }

    /// Check the settings: iterations and restarts >= 1, lr and sigma > 0, weights and noise finite >= 0.
    pub fn validate(&self) -> Result<(), String> {
        if self.iterations == 0 {
            return Err("iterations: must be >= 1".into());
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(format!("lr = {}: must be > 0", self.lr));
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(format!("sigma = {}: must be > 0", self.sigma));
        }
        if !(self.discrete_weight.is_finite() && self.discrete_weight >= 0.0) {
            return Err(format!(
                "discrete_weight = {}: must be >= 0",
                self.discrete_weight
            ));
        }
        if !(self.obs_noise.is_finite() && self.obs_noise >= 0.0) {
            return Err(format!(
                "obs_noise = {}: must be a finite value >= 0",
                self.obs_noise
            ));
        }
        if self.restarts == 0 {
            return Err("restarts: must be >= 1".into());
        }
        Ok(())
    }
}

/// One iteration of the trace: the character after the step, and the objective before it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InferStep {
    /// 1-based: row i follows the i-th Adam step.
    pub iteration: usize,
    /// The character after the step, projected onto the space.
    pub character: Vec<f32>,
    /// Mean per step of `sum_j ln N(a_j; mu_j, s^2) - discrete penalty` at this row's
    /// character (after the iteration's step), so the last row equals the result's `loglik`.
    pub loglik: f32,
}

/// What inference found: the best start's final fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InferResult {
    /// The inferred character (the winning start's last iterate).
    pub character: Vec<f32>,
    /// The objective at `character`, the mean per step log-likelihood as in [`InferStep::loglik`].
    pub loglik: f32,
    /// The trace of the winning start.
    pub trace: Vec<InferStep>,
    /// Which start won.
    pub start: usize,
    /// The likelihood's gradient with respect to the character was exactly 0 at every
    /// iteration of every start (every observed action saturated, the discrete part inside its
    /// bins): the trajectory says nothing of the character and `character` is the start point.
    /// `eftb infer` refuses such a result; a society's `proposed` keeps the start point and
    /// counts it ([`crate::eft::think::SocietyResult::flat`]).
    #[serde(default)]
    pub flat: bool,
}

/// Infer the character behind `traj`, agent `agent`'s observed behaviour (Algorithm 2).
/// `on_iteration` is called after each iteration of each start (for progress bars).
pub fn infer_character(
    model: &dyn CharacterModel,
    agent: usize,
    traj: &Trajectory,
    space: &CharacterSpace,
    config: &InferConfig,
    mut on_iteration: impl FnMut(),
) -> Result<InferResult, String> {
    config.validate()?;
    let k = model.character_dim();
    if k == 0 {
        return Err("the policy has no character input; inference needs a character-conditioned policy (e.g. --algo eft)".into());
    }
    if traj.is_empty() {
        return Err("empty trajectory: nothing to infer from".into());
    }
    space.validate(Some(k)).map_err(|e| e.to_string())?;
    check_trajectory(agent, traj)?;
    let discrete = config.discrete_score(traj)?;
    let mut lik = match config.likelihood {
        LikelihoodKind::Default => model.likelihood(agent, traj, config.sigma, discrete)?,
        LikelihoodKind::Eiv => model
            .likelihood_eiv(agent, traj, config.sigma, discrete, config.obs_noise)
            .map_err(|e| format!("likelihood `eiv`: {e}"))?,
    };
    // Whether the objective moved with the character anywhere it was evaluated.
    let mut moved = false;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let fixed = space.starts();
    let mut best: Option<InferResult> = None;
    let mut grad = vec![0.0; k];
    for start in 0..config.starts(space) {
        let mut c: Vec<f32> = match fixed.get(start) {
            Some(c) => c.clone(),
            None => space.sample_vec(&mut rng),
        };
        space.project(&mut c);
        let mut opt = Adam::new(k, config.lr);
        let mut trace = Vec::with_capacity(config.iterations);
        for it in 0..config.iterations {
            let obj = lik.eval(&c, &mut grad);
            check_objective(agent, start, it + 1, obj, &grad)?;
            moved |= grad.iter().any(|g| *g != 0.0);
            // Adam descends: give it the negated gradient of the objective.
            for g in grad.iter_mut() {
                *g = -*g;
            }
            opt.step(&mut c, &grad);
            space.project(&mut c);
            trace.push(InferStep {
                iteration: it + 1,
                character: c.clone(),
                loglik: obj,
            });
            on_iteration();
        }
        let final_obj = lik.eval(&c, &mut grad);
        check_objective(agent, start, config.iterations + 1, final_obj, &grad)?;
        // Each iteration evaluated the objective before its step: shift so every row carries
        // the objective at its own character.
        for i in 0..trace.len() {
            trace[i].loglik = trace.get(i + 1).map_or(final_obj, |n| n.loglik);
        }
        if best.as_ref().is_none_or(|b| final_obj > b.loglik) {
            best = Some(InferResult {
                character: c,
                loglik: final_obj,
                trace,
                start,
                flat: false,
            });
        }
    }
    let mut best = best.expect("at least one start");
    best.flat = !moved;
    Ok(best)
}

/// A non-finite observed value (an environment fault, or noise on one) would make every
/// likelihood NaN: refuse it, naming the agent, the step and the value.
fn check_trajectory(agent: usize, traj: &Trajectory) -> Result<(), String> {
    let rows = [
        ("observation", traj.obs_dim, &traj.obs),
        ("action", traj.cont_dim, &traj.cont),
    ];
    for (what, width, values) in rows {
        if let Some(p) = values.iter().position(|v| !v.is_finite()) {
            return Err(format!(
                "inference of agent {agent}: the observed {what}[{}] at step {} is {}, which is not finite; nothing can be inferred from it",
                p % width.max(1),
                p / width.max(1),
                values[p]
            ));
        }
    }
    Ok(())
}

/// A non-finite log-likelihood or gradient (a policy that outputs NaN, an overflow) stops the
/// inference, naming the agent, the start and the iteration, instead of returning a NaN
/// character.
fn check_objective(
    agent: usize,
    start: usize,
    iteration: usize,
    obj: f32,
    grad: &[f32],
) -> Result<(), String> {
    let bad = if !obj.is_finite() {
        Some(format!("the log-likelihood is {obj}"))
    } else {
        grad.iter()
            .position(|g| !g.is_finite())
            .map(|j| format!("the gradient's component c_{} is {}", j + 1, grad[j]))
    };
    match bad {
        None => Ok(()),
        Some(what) => Err(format!(
            "inference of agent {agent}, start {start}, iteration {iteration}: {what}, which is not finite; stopped"
        )),
    }
}

/// L1 distance between two characters.
pub fn l1(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}
