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
//! ascends it and each step is projected onto the character space; optional restarts begin from
//! characters drawn from the space and the best final objective wins.

use std::collections::BTreeMap;

use eftb_api::{Action, Env};
use eftb_baselines::nn::MlpCache;
use eftb_baselines::td3::{post_process, proto_bin_centre, Policy};
use eftb_baselines::{Adam, CharacterSpace};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// One agent's observed trajectory, in the policy's actor space.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub obs_dim: usize,
    /// `T x obs_dim`, row-major.
    pub obs: Vec<f32>,
    /// `T x cont_dim`, the continuous actions mapped to `[-1, 1]`.
    pub cont: Vec<f32>,
    /// The discrete actions (empty when the space has none).
    pub disc: Vec<i32>,
}

impl Trajectory {
    pub fn new(obs_dim: usize) -> Self {
        Self {
            obs_dim,
            ..Self::default()
        }
    }

    pub fn len(&self) -> usize {
        self.obs.len().checked_div(self.obs_dim).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Append one step: the observation and the action taken on it.
    pub fn push(&mut self, policy: &Policy, obs: &[f32], action: &Action) {
        assert_eq!(obs.len(), self.obs_dim);
        self.obs.extend_from_slice(obs);
        let cd = policy.cont_dim();
        let start = self.cont.len();
        self.cont.resize(start + cd, 0.0);
        policy.normalise_continuous(&action.continuous, &mut self.cont[start..]);
        if policy.discrete.is_some() {
            self.disc.push(action.discrete.unwrap_or(0));
        }
    }

    /// Keep only the last `t` steps.
    pub fn truncate_front(&mut self, t: usize) {
        let n = self.len();
        if n > t {
            let drop = n - t;
            let cd = self.cont.len() / n;
            self.obs.drain(..drop * self.obs_dim);
            self.cont.drain(..drop * cd);
            if !self.disc.is_empty() {
                self.disc.drain(..drop);
            }
        }
    }
}

/// Collects `(o_j, a_j)` of the agents one agent sees, with optional Gaussian noise of std
/// `noise` on each observed value (the paper's trajectory-noise study).
pub struct Observer {
    pub me: usize,
    pub noise: f32,
    rng: ChaCha8Rng,
    pub trajectories: BTreeMap<usize, Trajectory>,
    visible: Vec<usize>,
    buf: Vec<f32>,
}

impl Observer {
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
    pub fn record(&mut self, env: &dyn Env, policy: &Policy, actions: &[Action]) {
        env.visible_agents(self.me, &mut self.visible);
        let od = policy.obs_dim;
        self.buf.resize(od, 0.0);
        let normal = (self.noise > 0.0).then(|| Normal::new(0.0f32, self.noise).expect("std > 0"));
        for &j in &self.visible {
            if env.status(j).done() {
                continue;
            }
            env.observe(j, &mut self.buf);
            if let Some(n) = &normal {
                for v in self.buf.iter_mut() {
                    *v += n.sample(&mut self.rng);
                }
            }
            self.trajectories
                .entry(j)
                .or_insert_with(|| Trajectory::new(od))
                .push(policy, &self.buf, &actions[j]);
        }
    }
}

/// Inference settings; defaults follow the authors' code (Adam lr 1e-2, s = 0.4) with the
/// iteration count of Fig. 3 (500).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct InferConfig {
    pub iterations: usize,
    pub lr: f32,
    /// Std `s` of the Gaussian likelihood of the continuous part (actor space).
    pub sigma: f32,
    /// Weight of the discrete penalty.
    pub discrete_weight: f32,
    /// Starts: the first from the centre of the space's bounding box, the others drawn from
    /// the space.
    pub restarts: usize,
    pub seed: u64,
}

impl Default for InferConfig {
    fn default() -> Self {
        Self {
            iterations: 500,
            lr: 1e-2,
            sigma: 0.4,
            discrete_weight: 1.0,
            restarts: 1,
            seed: 0,
        }
    }
}

impl InferConfig {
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
        if self.restarts == 0 {
            return Err("restarts: must be >= 1".into());
        }
        Ok(())
    }
}

/// One iteration of the trace: the character after the step, and the objective before it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InferStep {
    pub iteration: usize,
    pub character: Vec<f32>,
    /// Mean per step of `sum_j ln N(a_j; mu_j, s^2) - discrete penalty` at the character
    /// before this iteration's step.
    pub loglik: f32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InferResult {
    pub character: Vec<f32>,
    pub loglik: f32,
    /// The trace of the winning start.
    pub trace: Vec<InferStep>,
    /// Which start won.
    pub start: usize,
}

/// The objective and its gradient with respect to the character, over the whole trajectory in
/// one batch. Reusable buffers live here.
pub struct Likelihood<'a> {
    policy: &'a Policy,
    traj: &'a Trajectory,
    sigma: f32,
    discrete_weight: f32,
    x: Vec<f32>,
    dout: Vec<f32>,
    dx: Vec<f32>,
    cache: MlpCache,
}

impl<'a> Likelihood<'a> {
    pub fn new(policy: &'a Policy, traj: &'a Trajectory, sigma: f32, discrete_weight: f32) -> Self {
        assert!(
            policy.char_dim > 0,
            "inference needs a policy with character input"
        );
        assert_eq!(
            traj.obs_dim, policy.obs_dim,
            "trajectory observations differ in size"
        );
        let t = traj.len();
        let row = policy.input_dim();
        let mut x = vec![0.0; t * row];
        for r in 0..t {
            x[r * row..r * row + policy.obs_dim]
                .copy_from_slice(&traj.obs[r * policy.obs_dim..(r + 1) * policy.obs_dim]);
        }
        Self {
            policy,
            traj,
            sigma,
            discrete_weight,
            x,
            dout: vec![0.0; t * policy.act_dim()],
            dx: vec![0.0; t * row],
            cache: MlpCache::default(),
        }
    }

    /// `(objective, d objective / d c)` at character `c`.
    pub fn eval(&mut self, c: &[f32], grad: &mut [f32]) -> f32 {
        let p = self.policy;
        let t = self.traj.len();
        let (od, k, ad, cd) = (p.obs_dim, p.char_dim, p.act_dim(), p.cont_dim());
        let row = od + k;
        for r in 0..t {
            self.x[r * row + od..(r + 1) * row].copy_from_slice(c);
        }
        let out = p.actor.forward(&self.x, t, &mut self.cache);
        let s2 = self.sigma * self.sigma;
        let log_norm = -0.5 * (2.0 * std::f32::consts::PI * s2).ln();
        let mut obj = 0.0f64;
        let tf = t as f32;
        for r in 0..t {
            for j in 0..cd {
                let mu = out[r * ad + j];
                let a = self.traj.cont[r * cd + j];
                let d = a - mu;
                obj += (log_norm - d * d / (2.0 * s2)) as f64;
                // d obj / d mu = (a - mu) / s^2; we ascend, so keep the sign.
                self.dout[r * ad + j] = d / s2 / tf;
            }
            if let Some(disc) = &p.discrete {
                let xbar = out[r * ad + cd];
                let target = self.traj.disc[r];
                if post_process(xbar, disc) != target {
                    let centre = proto_bin_centre(target, disc);
                    obj -= (self.discrete_weight * (centre - xbar).abs()) as f64;
                    self.dout[r * ad + cd] = self.discrete_weight * (centre - xbar).signum() / tf;
                } else {
                    self.dout[r * ad + cd] = 0.0;
                }
            }
        }
        p.actor
            .backward(&mut self.cache, &self.dout, None, Some(&mut self.dx));
        grad.fill(0.0);
        for r in 0..t {
            for (g, v) in grad.iter_mut().zip(&self.dx[r * row + od..(r + 1) * row]) {
                *g += v;
            }
        }
        (obj / t as f64) as f32
    }
}

/// Infer the character behind `traj` (Algorithm 2). `on_iteration` is called after each
/// iteration of each start (for progress bars).
pub fn infer_character(
    policy: &Policy,
    traj: &Trajectory,
    space: &CharacterSpace,
    config: &InferConfig,
    mut on_iteration: impl FnMut(),
) -> Result<InferResult, String> {
    config.validate()?;
    if policy.char_dim == 0 {
        return Err("the policy has no character input (a plain TD3 checkpoint); inference needs a multi-character policy".into());
    }
    if traj.is_empty() {
        return Err("empty trajectory: nothing to infer from".into());
    }
    space
        .validate(Some(policy.char_dim))
        .map_err(|e| e.to_string())?;
    let mut lik = Likelihood::new(policy, traj, config.sigma, config.discrete_weight);
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let (lo, hi) = space.bounds();
    let k = policy.char_dim;
    let mut best: Option<InferResult> = None;
    let mut grad = vec![0.0; k];
    for start in 0..config.restarts {
        let mut c: Vec<f32> = if start == 0 {
            lo.iter().zip(&hi).map(|(l, h)| 0.5 * (l + h)).collect()
        } else {
            space.sample_vec(&mut rng)
        };
        space.project(&mut c);
        let mut opt = Adam::new(k, config.lr);
        let mut trace = Vec::with_capacity(config.iterations);
        for it in 0..config.iterations {
            let obj = lik.eval(&c, &mut grad);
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
        if best.as_ref().is_none_or(|b| final_obj > b.loglik) {
            best = Some(InferResult {
                character: c,
                loglik: final_obj,
                trace,
                start,
            });
        }
    }
    Ok(best.expect("at least one start"))
}

/// L1 distance between two characters.
pub fn l1(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}
