//! The TD3 policy `pi(a | o; c)`: one deterministic actor per team, the post-processor `g` for
//! the discrete part, and the character likelihood that inference ascends (Algorithm 2).

use eftb_api::{Action, DiscreteSpace};
use rand::RngCore;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::discrete_score::DiscreteScore;
use crate::nn::{Mlp, MlpCache};
use crate::nn_jacobian::JacobianCache;
use crate::policy::{CharacterModel, Likelihood, Policy, Scratch, Trajectory};
use crate::team::{ActionLayout, InputLayout, Teams};

/// The paper's post-processor `g(x, W) = clamp(floor((2W+1)/(2W) (x + W/(2W+1))), -W, W)` for a
/// proto-action `x in [-W, W]` (Appendix D, with the implied lower clamp). `W = 0` maps to 0.
pub fn post_process_w(x: f32, w: u32) -> i32 {
    if w == 0 {
        return 0;
    }
    let wf = w as f32;
    let v = ((2.0 * wf + 1.0) / (2.0 * wf) * (x + wf / (2.0 * wf + 1.0))).floor() as i32;
    v.clamp(-(w as i32), w as i32)
}

/// The post-processor for any discrete space `{start..start+n-1}`, from a proto-action in
/// `[-1, 1]`: `start + clamp(floor(n (x + 1) / 2), 0, n - 1)`. For a symmetric space (`n = 2W+1`)
/// this equals [`post_process_w`]`(W x, W)`: the `n` bins split `[-1, 1]` evenly.
pub fn post_process(x: f32, d: &DiscreteSpace) -> i32 {
    let n = d.n as i64;
    let idx = ((n as f32) * (x + 1.0) / 2.0).floor() as i64;
    d.start + idx.clamp(0, n - 1) as i32
}

/// Centre of the proto-action bin of discrete value `v` (in `[-1, 1]`), the point
/// [`post_process`] maps to `v` most robustly.
pub fn proto_bin_centre(v: i32, d: &DiscreteSpace) -> f32 {
    let k = (v - d.start) as f32;
    (2.0 * k + 1.0) / d.n as f32 - 1.0
}

/// One team's actor and how its outputs map onto the team's action space. Inputs are
/// `[o, id, c]`: the observation and the one-hot agent id ([`InputLayout`]; `id_dim` 0 without
/// parameter-sharing ids) and the character (`char_dim` values, 0 for plain TD3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeamActor {
    /// The actor network, `[o, id, c] -> [-1, 1]^act_dim`.
    pub actor: Mlp,
    /// The `[o, id]` part of the input.
    #[serde(flatten)]
    pub input: InputLayout,
    /// Character inputs (`K`, or 0 for plain TD3).
    pub char_dim: usize,
    /// The team's action space.
    #[serde(flatten)]
    pub action: ActionLayout,
}

impl TeamActor {
    /// Actor outputs: continuous dims plus one proto-action when there is a discrete part.
    pub fn act_dim(&self) -> usize {
        self.cont_dim() + usize::from(self.action.discrete.is_some())
    }

    /// Continuous action dimensions.
    pub fn cont_dim(&self) -> usize {
        self.action.cont_dim()
    }

    /// Width of `[o, id, c]`.
    pub fn input_dim(&self) -> usize {
        self.input.input_dim() + self.char_dim
    }

    /// Append `[o, id, c]` to `out` (the id is dropped when the actor has no id input, the
    /// character when it has no character input).
    pub fn input(&self, obs: &[f32], character: &[f32], agent: usize, out: &mut Vec<f32>) {
        self.input.input(obs, agent, out);
        if self.char_dim > 0 {
            out.extend_from_slice(&character[..self.char_dim]);
        }
    }

    /// Offset of the character in the input (after the observation and the id).
    pub fn char_offset(&self) -> usize {
        self.input.input_dim()
    }

    /// Actor-space output (`[-1, 1]^act_dim`) for one observation and character.
    pub fn raw(&self, obs: &[f32], character: &[f32], agent: usize, s: &mut Scratch) {
        s.input.clear();
        self.input(obs, character, agent, &mut s.input);
        let out = self.actor.forward(&s.input, 1, &mut s.cache);
        s.output.clear();
        s.output.extend_from_slice(out);
    }

    /// Map an actor-space vector onto the environment's action.
    pub fn to_action(&self, raw: &[f32]) -> Action {
        let cont = self.action.scale_continuous(raw);
        let disc = self
            .action
            .discrete
            .as_ref()
            .map(|d| post_process(raw[self.cont_dim()], d));
        Action::new(cont, disc)
    }

    /// Map an environment's continuous action back to actor space (`[-1, 1]`).
    pub fn normalise_continuous(&self, a: &[f32], out: &mut [f32]) {
        if let Some(b) = &self.action.continuous {
            for i in 0..b.dim() {
                let w = b.high[i] - b.low[i];
                out[i] = if w > 0.0 {
                    2.0 * (a[i] - b.low[i]) / w - 1.0
                } else {
                    0.0
                };
            }
        }
    }

    /// The deterministic action `pi(o; c)` (with `g` on the discrete part).
    pub fn act(&self, obs: &[f32], character: &[f32], cache: &mut MlpCache) -> Action {
        let mut x = Vec::with_capacity(self.input_dim());
        self.input(obs, character, 0, &mut x);
        let raw = self.actor.forward(&x, 1, cache).to_vec();
        self.to_action(&raw)
    }
}

/// Exploration noise of a TD3 policy (actor space).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Exploration {
    /// Std on the continuous part.
    pub continuous: f32,
    /// Std on the proto-action.
    pub proto: f32,
}

/// The TD3 policy for every agent: one [`TeamActor`] per team.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Td3Policy {
    /// `eft` (character input) or `td3`.
    pub algo: String,
    /// The actors and each agent's team.
    #[serde(flatten)]
    pub teams: Teams<TeamActor>,
    /// Exploration noise of [`Policy::act`] with exploration.
    pub exploration: Exploration,
}

impl Td3Policy {
    /// The actor of agent `agent`'s team.
    pub fn actor_of(&self, agent: usize) -> &TeamActor {
        self.teams.actor_of(agent)
    }
}

impl Policy for Td3Policy {
    fn algo(&self) -> &str {
        &self.algo
    }

    fn n_agents(&self) -> usize {
        self.teams.n_agents()
    }

    fn obs_dim(&self, agent: usize) -> usize {
        self.actor_of(agent).input.obs_dim
    }

    fn character_dim(&self) -> usize {
        self.teams.first().map_or(0, |t| t.char_dim)
    }

    fn act(
        &self,
        agent: usize,
        obs: &[f32],
        character: &[f32],
        explore: Option<&mut dyn RngCore>,
        scratch: &mut Scratch,
    ) -> Action {
        let t = self.actor_of(agent);
        t.raw(obs, character, agent, scratch);
        if let Some(rng) = explore {
            let cd = t.cont_dim();
            for (j, v) in scratch.output.iter_mut().enumerate() {
                let s = if j < cd {
                    self.exploration.continuous
                } else {
                    self.exploration.proto
                };
                let e: f32 = StandardNormal.sample(rng);
                *v = (*v + s * e).clamp(-1.0, 1.0);
            }
        }
        t.to_action(&scratch.output)
    }

    /// `g` on the proto-action, then, when that value is masked, the allowed value whose bin
    /// centre is nearest to the proto-action.
    fn act_masked(
        &self,
        agent: usize,
        obs: &[f32],
        character: &[f32],
        mask: &[bool],
        scratch: &mut Scratch,
    ) -> Action {
        let t = self.actor_of(agent);
        t.raw(obs, character, agent, scratch);
        let mut a = t.to_action(&scratch.output);
        if let (Some(d), Some(v)) = (&t.action.discrete, a.discrete) {
            let k = (v - d.start) as usize;
            if mask.get(k) == Some(&false) {
                let x = scratch.output[t.cont_dim()];
                a.discrete = (0..d.n as usize)
                    .filter(|&j| mask.get(j) != Some(&false))
                    .map(|j| d.value_at(j))
                    .min_by(|p, q| {
                        let dp = (proto_bin_centre(*p, d) - x).abs();
                        let dq = (proto_bin_centre(*q, d) - x).abs();
                        dp.total_cmp(&dq)
                    })
                    .or(a.discrete);
            }
        }
        a
    }

    fn character_model(&self) -> Option<&dyn CharacterModel> {
        (Policy::character_dim(self) > 0).then_some(self as &dyn CharacterModel)
    }

    /// Without agent-id inputs an actor's action depends only on its team, the observation and
    /// the character, so any number of agents of the trained teams can use it.
    fn for_society(&self, trained_agent_of: &[usize]) -> Option<Box<dyn Policy>> {
        if self.teams.iter().any(|t| t.input.id_dim > 0) {
            return None;
        }
        let teams = self.teams.for_society(trained_agent_of)?;
        Some(Box::new(Td3Policy {
            teams,
            ..self.clone()
        }))
    }

    fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("policy serialises")
    }
}

impl CharacterModel for Td3Policy {
    fn character_dim(&self) -> usize {
        Policy::character_dim(self)
    }

    fn likelihood<'a>(
        &'a self,
        agent: usize,
        traj: &'a Trajectory,
        sigma: f32,
        discrete: DiscreteScore,
    ) -> Result<Box<dyn Likelihood + 'a>, String> {
        Ok(Box::new(
            self.actor_likelihood(agent, traj, sigma, discrete)?,
        ))
    }

    fn likelihood_eiv<'a>(
        &'a self,
        agent: usize,
        traj: &'a Trajectory,
        sigma: f32,
        discrete: DiscreteScore,
        obs_noise: f32,
    ) -> Result<Box<dyn Likelihood + 'a>, String> {
        Ok(Box::new(
            self.actor_likelihood(agent, traj, sigma, discrete)?
                .with_obs_noise(obs_noise)?,
        ))
    }
}

impl Td3Policy {
    /// The plain likelihood of `agent`'s trajectory under its team's actor, refusing an agent the
    /// policy does not act for.
    fn actor_likelihood<'a>(
        &'a self,
        agent: usize,
        traj: &'a Trajectory,
        sigma: f32,
        discrete: DiscreteScore,
    ) -> Result<ActorLikelihood<'a>, String> {
        if agent >= self.teams.n_agents() {
            return Err(format!(
                "agent {agent}: the policy acts for agents 0..{}",
                self.teams.n_agents()
            ));
        }
        ActorLikelihood::new(self.actor_of(agent), agent, traj, sigma, discrete)
    }
}

/// The inference objective of one agent's trajectory under a TD3 actor:
/// `(1/T) sum_t [ sum_j ln N(a^c_{t,j}; mu_j(o_t; c), s^2) - pen_t(c) ]`, where `mu` is the
/// actor's continuous output (actor space `[-1, 1]`), `s` a fixed std, and the discrete term is
/// the [`DiscreteScore`] of the observed value at the proto-action `abar_t(o_t; c)`: the paper's
/// penalty `pen_t = w |x*_t - abar_t|`, counted only when `g(abar_t) != a^d_t` (`x*` the centre
/// of the observed value's bin), or the categorical `w ln P(a^d_t | abar_t)`. The whole trajectory is one batch
/// through the actor; the gradient with respect to `c` is the sum of the actor's input gradients.
///
/// With an observation noise `s > 0` ([`ActorLikelihood::with_obs_noise`], the
/// errors-in-variables likelihood) the variance of continuous dimension `j` at step `t` is
/// `V_tj = s_a^2 + s^2 q_tj`, `q_tj = |d mu_j / d o (o_t; c)|^2` (the observation's inputs only,
/// not the id or the character; no covariance between action dimensions), and the Gaussian
/// term is `ln N(a; mu, V) = -0.5 ln(2 pi V) - (a - mu)^2 / (2 V)`. Its gradient is exact:
/// `d/dc = sum [ (a - mu)/V d mu/dc + s^2 ((a - mu)^2 - V) / (2 V^2) d q/dc ]`, the second term
/// by the second-order pass of [`crate::nn_jacobian`] (for a ReLU actor, `q` depends on `c`
/// through the tanh output inside each activation pattern; the jumps between patterns have no
/// derivative and are not followed).
pub struct ActorLikelihood<'a> {
    actor: &'a TeamActor,
    traj: &'a Trajectory,
    /// The observed continuous actions in actor space.
    cont: Vec<f32>,
    sigma: f32,
    discrete: DiscreteScore,
    x: Vec<f32>,
    dout: Vec<f32>,
    dx: Vec<f32>,
    cache: MlpCache,
    /// Std of the observation noise of the errors-in-variables variance (0: the plain
    /// likelihood).
    obs_noise: f32,
    jac: JacobianCache,
    /// `q_tj` and the weights `dobj / dq_tj` (`T x cont_dim`).
    q: Vec<f32>,
    wq: Vec<f32>,
}

impl<'a> ActorLikelihood<'a> {
    /// The objective of agent `agent`'s `traj` under `actor` with action std `sigma` (actor space)
    /// and the discrete term `discrete`; refused when the actor takes no character or the
    /// trajectory's widths do not match the actor's.
    pub fn new(
        actor: &'a TeamActor,
        agent: usize,
        traj: &'a Trajectory,
        sigma: f32,
        discrete: DiscreteScore,
    ) -> Result<Self, String> {
        discrete.validate()?;
        if actor.char_dim == 0 {
            return Err("the policy has no character input (a plain TD3 checkpoint); inference needs a multi-character policy".into());
        }
        let od = actor.input.obs_dim;
        if traj.obs_dim != od {
            return Err(format!(
                "trajectory observations have {} values, the policy reads {od}",
                traj.obs_dim
            ));
        }
        let t = traj.len();
        let row = actor.input_dim();
        let mut x = Vec::with_capacity(t * row);
        for r in 0..t {
            // `[o, id]`, and zeros where the character goes (`eval` writes it).
            actor
                .input
                .input(&traj.obs[r * od..(r + 1) * od], agent, &mut x);
            x.resize((r + 1) * row, 0.0);
        }
        let cd = actor.cont_dim();
        let mut cont = vec![0.0; t * cd];
        if traj.cont_dim == cd {
            for r in 0..t {
                actor.normalise_continuous(
                    &traj.cont[r * cd..(r + 1) * cd],
                    &mut cont[r * cd..(r + 1) * cd],
                );
            }
        } else {
            return Err(format!(
                "trajectory actions have {} continuous values, the policy {}",
                traj.cont_dim, cd
            ));
        }
        if let Some(d) = &actor.action.discrete {
            if let Some((t, v)) = traj
                .disc
                .iter()
                .enumerate()
                .find(|(_, v)| **v < d.start || **v >= d.start + d.n as i32)
            {
                return Err(format!(
                    "the observed discrete action at step {t} is {v}, outside the policy's {}..{}",
                    d.start,
                    d.start + d.n as i32 - 1
                ));
            }
        }
        Ok(Self {
            actor,
            traj,
            cont,
            sigma,
            discrete,
            x,
            dout: vec![0.0; t * actor.act_dim()],
            dx: vec![0.0; t * row],
            cache: MlpCache::default(),
            obs_noise: 0.0,
            jac: JacobianCache::default(),
            q: Vec::new(),
            wq: Vec::new(),
        })
    }

    /// The errors-in-variables likelihood for observations seen through Gaussian noise of std
    /// `s` (see the type's documentation); `s = 0` leaves the plain likelihood.
    pub fn with_obs_noise(mut self, s: f32) -> Result<Self, String> {
        if !(s.is_finite() && s >= 0.0) {
            return Err(format!(
                "observation noise {s}: the errors-in-variables likelihood needs a finite std >= 0"
            ));
        }
        self.obs_noise = s;
        let n = self.traj.len() * self.actor.cont_dim();
        self.q = vec![0.0; n];
        self.wq = vec![0.0; n];
        Ok(self)
    }
}

impl Likelihood for ActorLikelihood<'_> {
    fn eval(&mut self, c: &[f32], grad: &mut [f32]) -> f32 {
        let p = self.actor;
        let t = self.traj.len();
        let (co, k, ad, cd) = (p.char_offset(), p.char_dim, p.act_dim(), p.cont_dim());
        let row = p.input_dim();
        for r in 0..t {
            self.x[r * row + co..r * row + co + k].copy_from_slice(c);
        }
        p.actor.forward(&self.x, t, &mut self.cache);
        let eiv = self.obs_noise > 0.0 && cd > 0;
        if eiv {
            p.actor.jacobian_sq_norms(
                &self.cache,
                0..cd,
                0..p.input.obs_dim,
                &mut self.jac,
                &mut self.q,
            );
        }
        let out = self.cache.output();
        let s2 = self.sigma * self.sigma;
        let n2 = self.obs_noise * self.obs_noise;
        let log_norm = -0.5 * (2.0 * std::f32::consts::PI * s2).ln();
        let mut obj = 0.0f64;
        let tf = t as f32;
        for r in 0..t {
            for j in 0..cd {
                let mu = out[r * ad + j];
                let a = self.cont[r * cd + j];
                let d = a - mu;
                if eiv {
                    let v = s2 + n2 * self.q[r * cd + j];
                    let ln = -0.5 * (2.0 * std::f32::consts::PI * v).ln();
                    obj += (ln - d * d / (2.0 * v)) as f64;
                    self.dout[r * ad + j] = d / v / tf;
                    // d obj / d q = s^2 d obj / d V, d obj / d V = (d^2 - V) / (2 V^2).
                    self.wq[r * cd + j] = n2 * (d * d - v) / (2.0 * v * v) / tf;
                } else {
                    obj += (log_norm - d * d / (2.0 * s2)) as f64;
                    // d obj / d mu = (a - mu) / s^2; we ascend, so keep the sign.
                    self.dout[r * ad + j] = d / s2 / tf;
                }
            }
            if let Some(disc) = &p.action.discrete {
                let k = (self.traj.disc[r] - disc.start) as usize;
                let (v, d) = self.discrete.score(out[r * ad + cd], k, disc.n as usize);
                obj += v;
                self.dout[r * ad + cd] = d / tf;
            }
        }
        if eiv {
            p.actor.jacobian_backward(
                &self.cache,
                &mut self.jac,
                &self.dout,
                &self.wq,
                &mut self.dx,
            );
        } else {
            p.actor
                .backward(&mut self.cache, &self.dout, None, Some(&mut self.dx));
        }
        grad.fill(0.0);
        for r in 0..t {
            for (g, v) in grad
                .iter_mut()
                .zip(&self.dx[r * row + co..r * row + co + k])
            {
                *g += v;
            }
        }
        (obj / t as f64) as f32
    }
}
