//! Multi-character TD3 with hybrid actions (the paper's Algorithm 1).
//!
//! The actor maps `[o, c]` to `tanh` outputs in `[-1, 1]`: first the continuous action
//! (normalised; scaled onto the action box for the environment), then one proto-action that the
//! post-processor [`post_process`] maps onto the discrete choices. Twin critics score
//! `[o, c, a]` where `a` is the actor-space vector (continuous part and proto-action), so the
//! actor gradient flows through the proto-action. Target policy smoothing, delayed policy updates
//! and soft target updates follow TD3 (Fujimoto et al. 2018). Each episode every policy agent
//! draws its own character from a [`CharacterSpace`]; one policy is shared by all of them.
//! With `K = 0` inputs (`Td3Config::character_input = false`) this is plain TD3, the paper's
//! "without EFT" learner (rewards still follow each agent's character).

use eftb_api::{Action, BoxSpace, DiscreteSpace, Env, EnvError, EnvSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::adam::Adam;
use crate::character::CharacterSpace;
use crate::nn::{mse_loss, Activation, Mlp, MlpCache};
use crate::replay::{Batch, ReplayBuffer};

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

/// The learned policy `pi(a | o; c)`: the actor and how its outputs map onto an action space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Policy {
    pub actor: Mlp,
    pub obs_dim: usize,
    /// Character inputs (`K`, or 0 for plain TD3).
    pub char_dim: usize,
    pub continuous: Option<BoxSpace>,
    pub discrete: Option<DiscreteSpace>,
}

impl Policy {
    /// Actor outputs: continuous dims plus one proto-action when there is a discrete part.
    pub fn act_dim(&self) -> usize {
        self.cont_dim() + usize::from(self.discrete.is_some())
    }

    pub fn cont_dim(&self) -> usize {
        self.continuous.as_ref().map_or(0, BoxSpace::dim)
    }

    pub fn input_dim(&self) -> usize {
        self.obs_dim + self.char_dim
    }

    /// Write `[o, c]` into `out` (the character is dropped when the policy has no character input).
    pub fn input(&self, obs: &[f32], character: &[f32], out: &mut Vec<f32>) {
        out.extend_from_slice(obs);
        if self.char_dim > 0 {
            out.extend_from_slice(&character[..self.char_dim]);
        }
    }

    /// Actor-space output (`[-1, 1]^act_dim`) for one observation and character.
    pub fn raw(&self, obs: &[f32], character: &[f32], cache: &mut MlpCache) -> Vec<f32> {
        let mut x = Vec::with_capacity(self.input_dim());
        self.input(obs, character, &mut x);
        self.actor.forward(&x, 1, cache).to_vec()
    }

    /// Map an actor-space vector onto the environment's action.
    pub fn to_action(&self, raw: &[f32]) -> Action {
        let cont = match &self.continuous {
            Some(b) => (0..b.dim())
                .map(|i| {
                    let u = raw[i].clamp(-1.0, 1.0);
                    let v = b.low[i] + (u + 1.0) * 0.5 * (b.high[i] - b.low[i]);
                    v.clamp(b.low[i], b.high[i])
                })
                .collect(),
            None => Vec::new(),
        };
        let disc = self
            .discrete
            .as_ref()
            .map(|d| post_process(raw[self.cont_dim()], d));
        Action::new(cont, disc)
    }

    /// Map an environment's continuous action back to actor space (`[-1, 1]`).
    pub fn normalise_continuous(&self, a: &[f32], out: &mut [f32]) {
        if let Some(b) = &self.continuous {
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
        let raw = self.raw(obs, character, cache);
        self.to_action(&raw)
    }
}

/// Hyperparameters; defaults follow the paper's Appendix C.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Td3Config {
    pub hidden: Vec<usize>,
    pub actor_lr: f32,
    pub critic_lr: f32,
    /// Discount; `None` takes the environment's `spec().gamma`.
    pub gamma: Option<f32>,
    pub tau: f32,
    pub policy_delay: usize,
    pub target_noise: f32,
    pub target_noise_clip: f32,
    /// Exploration noise std on the continuous part (actor space `[-1, 1]`).
    pub explore_noise: f32,
    /// Exploration noise std on the proto-action.
    pub proto_noise: f32,
    pub batch_size: usize,
    pub buffer_size: usize,
    /// Transitions collected with uniformly random actions before the policy acts.
    pub random_transitions: usize,
    /// Transitions stored before updates start.
    pub learning_starts: usize,
    /// Gradient updates per environment step.
    pub updates_per_step: usize,
    /// Probability of relabelling a sampled transition with a fresh character.
    pub relabel: f32,
    /// Whether the character is an input (multi-character TD3) or not (plain TD3).
    pub character_input: bool,
}

impl Default for Td3Config {
    fn default() -> Self {
        Self {
            hidden: vec![64, 64],
            actor_lr: 5e-4,
            critic_lr: 5e-4,
            gamma: None,
            tau: 1e-3,
            policy_delay: 2,
            target_noise: 0.2,
            target_noise_clip: 0.5,
            explore_noise: 0.1,
            proto_noise: 0.6,
            batch_size: 128,
            buffer_size: 4_000_000,
            random_transitions: 0,
            learning_starts: 1000,
            updates_per_step: 1,
            relabel: 0.0,
            character_input: true,
        }
    }
}

impl Td3Config {
    /// Check ranges, naming the field.
    pub fn validate(&self) -> Result<(), Td3Error> {
        let bad = |field: &'static str, allowed: &'static str, value: String| {
            Err(Td3Error::Config {
                field,
                allowed,
                value,
            })
        };
        let pos = |v: f32| v.is_finite() && v > 0.0;
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad(
                "hidden",
                "non-empty, every size > 0",
                format!("{:?}", self.hidden),
            );
        }
        if !pos(self.actor_lr) {
            return bad("actor_lr", "> 0", self.actor_lr.to_string());
        }
        if !pos(self.critic_lr) {
            return bad("critic_lr", "> 0", self.critic_lr.to_string());
        }
        if let Some(g) = self.gamma {
            if !(0.0..=1.0).contains(&g) {
                return bad("gamma", "[0, 1]", g.to_string());
            }
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "(0, 1]", self.tau.to_string());
        }
        if self.policy_delay == 0 {
            return bad("policy_delay", ">= 1", "0".into());
        }
        for (f, v) in [
            ("target_noise", self.target_noise),
            ("target_noise_clip", self.target_noise_clip),
            ("explore_noise", self.explore_noise),
            ("proto_noise", self.proto_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, ">= 0", v.to_string());
            }
        }
        if self.batch_size == 0 {
            return bad("batch_size", ">= 1", "0".into());
        }
        if self.buffer_size == 0 {
            return bad("buffer_size", ">= 1", "0".into());
        }
        if !(0.0..=1.0).contains(&self.relabel) {
            return bad("relabel", "[0, 1]", self.relabel.to_string());
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum Td3Error {
    #[error("TD3 config `{field}` = {value}: allowed {allowed}")]
    Config {
        field: &'static str,
        allowed: &'static str,
        value: String,
    },
    #[error("environment `{env}` cannot be learned by TD3: {reason}")]
    Unsupported { env: String, reason: String },
    #[error("character space: {0}")]
    Character(#[from] crate::character::CharacterSpaceError),
    #[error(transparent)]
    Env(#[from] EnvError),
}

/// What one training episode produced (one row of `train.csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeStats {
    pub episode: usize,
    /// Environment steps taken so far (all episodes).
    pub env_steps: usize,
    /// Mean over agents of the episode return under each agent's own character.
    pub mean_return: f32,
    /// Mean critic loss (both critics) over this episode's updates (NaN when none).
    pub critic_loss: f32,
    /// Mean actor loss (`-Q1`) over this episode's policy updates (NaN when none).
    pub actor_loss: f32,
    pub updates: usize,
}

/// Check that every agent of `spec` shares one observation and action shape, and return them.
pub fn shared_shapes(
    spec: &EnvSpec,
) -> Result<(usize, Option<BoxSpace>, Option<DiscreteSpace>), Td3Error> {
    let first = spec.agents.first().ok_or_else(|| Td3Error::Unsupported {
        env: spec.id.clone(),
        reason: "no agents".into(),
    })?;
    for a in &spec.agents {
        if a.observation.dim() != first.observation.dim() || a.action != first.action {
            return Err(Td3Error::Unsupported {
                env: spec.id.clone(),
                reason: format!(
                    "agents `{}` and `{}` differ in observation or action space; one shared policy needs one shape",
                    first.name, a.name
                ),
            });
        }
    }
    if let Some(b) = &first.action.continuous {
        if !b.is_bounded() {
            return Err(Td3Error::Unsupported {
                env: spec.id.clone(),
                reason: "continuous action box is unbounded".into(),
            });
        }
    }
    Ok((
        first.observation.dim(),
        first.action.continuous.clone(),
        first.action.discrete,
    ))
}

/// The learner: the policy, twin critics, targets, optimisers and the replay buffer.
pub struct Td3 {
    pub config: Td3Config,
    pub policy: Policy,
    actor_target: Mlp,
    critics: [Mlp; 2],
    critic_targets: [Mlp; 2],
    actor_opt: Adam,
    critic_opts: [Adam; 2],
    pub buffer: ReplayBuffer,
    pub space: CharacterSpace,
    gamma: f32,
    rng: ChaCha8Rng,
    updates: usize,
    env_steps: usize,
    episodes: usize,
    // scratch
    batch: Batch,
    cache_a: MlpCache,
    cache_q: [MlpCache; 2],
    grad_a: Vec<f32>,
    grad_q: Vec<f32>,
    xbuf: Vec<f32>,
    dbuf: Vec<f32>,
}

impl Td3 {
    /// A learner for `spec`'s agents (all sharing one shape) with characters from `space`.
    pub fn new(
        spec: &EnvSpec,
        space: CharacterSpace,
        config: Td3Config,
        seed: u64,
    ) -> Result<Self, Td3Error> {
        config.validate()?;
        space.validate(Some(spec.n_components()))?;
        let (obs_dim, continuous, discrete) = shared_shapes(spec)?;
        let char_dim = if config.character_input {
            spec.n_components()
        } else {
            0
        };
        let act_dim =
            continuous.as_ref().map_or(0, BoxSpace::dim) + usize::from(discrete.is_some());
        if act_dim == 0 {
            return Err(Td3Error::Unsupported {
                env: spec.id.clone(),
                reason: "empty action space".into(),
            });
        }
        let mut sizes = vec![obs_dim + char_dim];
        sizes.extend_from_slice(&config.hidden);
        sizes.push(act_dim);
        let actor = Mlp::new(&sizes, Activation::Relu, Activation::Tanh, seed ^ 0xA11CE);
        let mut qsizes = vec![obs_dim + char_dim + act_dim];
        qsizes.extend_from_slice(&config.hidden);
        qsizes.push(1);
        let q1 = Mlp::new(&qsizes, Activation::Relu, Activation::Identity, seed ^ 0xC1);
        let q2 = Mlp::new(&qsizes, Activation::Relu, Activation::Identity, seed ^ 0xC2);
        let gamma = config.gamma.unwrap_or(spec.gamma);
        let na = actor.n_params();
        let nq = q1.n_params();
        Ok(Self {
            actor_target: actor.clone(),
            critic_targets: [q1.clone(), q2.clone()],
            actor_opt: Adam::new(na, config.actor_lr),
            critic_opts: [
                Adam::new(nq, config.critic_lr),
                Adam::new(nq, config.critic_lr),
            ],
            buffer: ReplayBuffer::new(config.buffer_size, obs_dim, act_dim, spec.n_components()),
            policy: Policy {
                actor,
                obs_dim,
                char_dim,
                continuous,
                discrete,
            },
            critics: [q1, q2],
            space,
            gamma,
            rng: ChaCha8Rng::seed_from_u64(seed),
            updates: 0,
            env_steps: 0,
            episodes: 0,
            batch: Batch::default(),
            cache_a: MlpCache::default(),
            cache_q: [MlpCache::default(), MlpCache::default()],
            grad_a: vec![0.0; na],
            grad_q: vec![0.0; nq],
            xbuf: Vec::new(),
            dbuf: Vec::new(),
            config,
        })
    }

    pub fn updates(&self) -> usize {
        self.updates
    }

    pub fn env_steps(&self) -> usize {
        self.env_steps
    }

    pub fn episodes(&self) -> usize {
        self.episodes
    }

    /// The twin critics (for inspection and checkpoints).
    pub fn critics(&self) -> &[Mlp; 2] {
        &self.critics
    }

    /// One TD3 update from a sampled minibatch; returns `(critic loss, actor loss if updated)`.
    pub fn update(&mut self) -> (f32, Option<f32>) {
        let bs = self.config.batch_size;
        let ad = self.policy.act_dim();
        self.buffer.sample(
            bs,
            &mut self.rng,
            self.config.character_input,
            self.config.relabel,
            Some(&self.space),
            None,
            &mut self.batch,
        );
        let row = self.policy.input_dim();
        let qin = row + ad;

        // ---- targets: y = r + gamma * not_done * min_k Q'_k(o', pi'(o') + clipped noise)
        let next_a = self
            .actor_target
            .forward(&self.batch.next_obs, bs, &mut self.cache_a)
            .to_vec();
        self.xbuf.clear();
        for r in 0..bs {
            self.xbuf
                .extend_from_slice(&self.batch.next_obs[r * row..(r + 1) * row]);
            for j in 0..ad {
                let n: f32 = StandardNormal.sample(&mut self.rng);
                let n = (n * self.config.target_noise).clamp(
                    -self.config.target_noise_clip,
                    self.config.target_noise_clip,
                );
                self.xbuf.push((next_a[r * ad + j] + n).clamp(-1.0, 1.0));
            }
        }
        let qt1 = self.critic_targets[0]
            .forward(&self.xbuf, bs, &mut self.cache_q[0])
            .to_vec();
        let qt2 = self.critic_targets[1].forward(&self.xbuf, bs, &mut self.cache_q[1]);
        let target: Vec<f32> = (0..bs)
            .map(|r| {
                self.batch.reward[r] + self.gamma * self.batch.not_done[r] * qt1[r].min(qt2[r])
            })
            .collect();

        // ---- critics
        self.xbuf.clear();
        for r in 0..bs {
            self.xbuf
                .extend_from_slice(&self.batch.obs[r * row..(r + 1) * row]);
            self.xbuf
                .extend_from_slice(&self.batch.action[r * ad..(r + 1) * ad]);
        }
        debug_assert_eq!(self.xbuf.len(), bs * qin);
        let mut closs = 0.0;
        self.dbuf.resize(bs, 0.0);
        for k in 0..2 {
            let q = self.critics[k].forward(&self.xbuf, bs, &mut self.cache_q[k]);
            closs += mse_loss(q, &target, &mut self.dbuf);
            self.grad_q.fill(0.0);
            self.critics[k].backward(
                &mut self.cache_q[k],
                &self.dbuf,
                Some(&mut self.grad_q),
                None,
            );
            self.critic_opts[k].step(&mut self.critics[k].params, &self.grad_q);
        }
        self.updates += 1;

        // ---- delayed policy update and soft target updates
        let mut aloss = None;
        if self.updates % self.config.policy_delay == 0 {
            let a = self
                .policy
                .actor
                .forward(&self.batch.obs, bs, &mut self.cache_a)
                .to_vec();
            self.xbuf.clear();
            for r in 0..bs {
                self.xbuf
                    .extend_from_slice(&self.batch.obs[r * row..(r + 1) * row]);
                self.xbuf.extend_from_slice(&a[r * ad..(r + 1) * ad]);
            }
            let q = self.critics[0].forward(&self.xbuf, bs, &mut self.cache_q[0]);
            aloss = Some(-q.iter().sum::<f32>() / bs as f32);
            let dq = vec![-1.0 / bs as f32; bs];
            let mut dx = vec![0.0; bs * qin];
            self.critics[0].backward(&mut self.cache_q[0], &dq, None, Some(&mut dx));
            let mut da = vec![0.0; bs * ad];
            for r in 0..bs {
                da[r * ad..(r + 1) * ad].copy_from_slice(&dx[r * qin + row..(r + 1) * qin]);
            }
            self.grad_a.fill(0.0);
            self.policy
                .actor
                .backward(&mut self.cache_a, &da, Some(&mut self.grad_a), None);
            self.actor_opt
                .step(&mut self.policy.actor.params, &self.grad_a);
            let tau = self.config.tau;
            self.actor_target.soft_update(&self.policy.actor, tau);
            for k in 0..2 {
                self.critic_targets[k].soft_update(&self.critics[k], tau);
            }
        }
        (closs / 2.0, aloss)
    }

    /// Run one training episode of at most `max_steps` steps on `env` (reset with `seed`):
    /// every agent draws a character from the space, acts with the shared policy plus
    /// exploration noise, stores its transitions, and the learner updates after every step.
    pub fn train_episode(
        &mut self,
        env: &mut dyn Env,
        seed: u64,
        max_steps: usize,
    ) -> Result<EpisodeStats, Td3Error> {
        env.reset(seed)?;
        let n = env.n_agents();
        let k = env.spec().n_components();
        let od = self.policy.obs_dim;
        let ad = self.policy.act_dim();
        let cd = self.policy.cont_dim();
        let row = self.policy.input_dim();
        let chars: Vec<Vec<f32>> = (0..n)
            .map(|_| self.space.sample_vec(&mut self.rng))
            .collect();
        let mut obs = vec![0.0f32; n * od];
        let mut next = vec![0.0f32; od];
        let mut x = Vec::with_capacity(n * row);
        let mut returns = vec![0.0f32; n];
        let (mut closs, mut cl_n, mut aloss, mut al_n, mut ups) =
            (0.0f64, 0usize, 0.0f64, 0usize, 0usize);
        let mut raws = vec![0.0f32; n * ad];
        let mut steps = 0;
        while !env.is_finished() && steps < max_steps {
            let active: Vec<bool> = (0..n).map(|i| !env.status(i).done()).collect();
            x.clear();
            for i in 0..n {
                env.observe(i, &mut obs[i * od..(i + 1) * od]);
                self.policy
                    .input(&obs[i * od..(i + 1) * od], &chars[i], &mut x);
            }
            let random = self.buffer.len() < self.config.random_transitions;
            if random {
                for v in raws.iter_mut() {
                    *v = self.rng.gen_range(-1.0..=1.0);
                }
            } else {
                let out = self.policy.actor.forward(&x, n, &mut self.cache_a);
                raws.copy_from_slice(out);
                for i in 0..n {
                    for j in 0..ad {
                        let s = if j < cd {
                            self.config.explore_noise
                        } else {
                            self.config.proto_noise
                        };
                        let e: f32 = StandardNormal.sample(&mut self.rng);
                        let v = &mut raws[i * ad + j];
                        *v = (*v + s * e).clamp(-1.0, 1.0);
                    }
                }
            }
            let actions: Vec<Action> = (0..n)
                .map(|i| {
                    if active[i] {
                        self.policy.to_action(&raws[i * ad..(i + 1) * ad])
                    } else {
                        env.null_action(i)
                    }
                })
                .collect();
            env.step(&actions)?;
            steps += 1;
            self.env_steps += 1;
            for i in 0..n {
                if !active[i] {
                    continue;
                }
                env.observe(i, &mut next);
                let comps = env.reward_components(i);
                let fixed = env.fixed_reward(i);
                debug_assert_eq!(comps.len(), k);
                returns[i] += eftb_api::reward(&chars[i], comps, fixed);
                self.buffer.push(
                    &obs[i * od..(i + 1) * od],
                    &raws[i * ad..(i + 1) * ad],
                    comps,
                    fixed,
                    &next,
                    env.status(i).terminated,
                    &chars[i],
                );
            }
            if self.buffer.len() >= self.config.learning_starts.max(1) {
                for _ in 0..self.config.updates_per_step {
                    let (c, a) = self.update();
                    closs += c as f64;
                    cl_n += 1;
                    ups += 1;
                    if let Some(a) = a {
                        aloss += a as f64;
                        al_n += 1;
                    }
                }
            }
        }
        let ep = self.episodes;
        self.episodes += 1;
        let mean = |s: f64, n: usize| {
            if n == 0 {
                f32::NAN
            } else {
                (s / n as f64) as f32
            }
        };
        Ok(EpisodeStats {
            episode: ep,
            env_steps: self.env_steps,
            mean_return: returns.iter().sum::<f32>() / n as f32,
            critic_loss: mean(closs, cl_n),
            actor_loss: mean(aloss, al_n),
            updates: ups,
        })
    }
}

/// Roll out `policy` deterministically (no noise) for one episode with the given per-agent
/// characters; returns each agent's return under its own character.
pub fn evaluate_policy(
    policy: &Policy,
    env: &mut dyn Env,
    characters: &[Vec<f32>],
    seed: u64,
    max_steps: usize,
) -> Result<Vec<f32>, EnvError> {
    env.reset(seed)?;
    let n = env.n_agents();
    let mut obs = vec![0.0; policy.obs_dim];
    let mut cache = MlpCache::default();
    let mut returns = vec![0.0; n];
    let mut steps = 0;
    while !env.is_finished() && steps < max_steps {
        let active: Vec<bool> = (0..n).map(|i| !env.status(i).done()).collect();
        let actions: Vec<Action> = (0..n)
            .map(|i| {
                if active[i] {
                    env.observe(i, &mut obs);
                    policy.act(&obs, &characters[i], &mut cache)
                } else {
                    env.null_action(i)
                }
            })
            .collect();
        env.step(&actions)?;
        steps += 1;
        for i in 0..n {
            if active[i] {
                returns[i] += env.reward_with(i, &characters[i]);
            }
        }
    }
    Ok(returns)
}
