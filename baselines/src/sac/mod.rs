//! Soft actor-critic (Haarnoja et al. 2018) for teams of agents, on any action space of the
//! contract: `sac`, `isac` and `masac` (BenchMARL's MASAC).
//!
//! * **Actors** are decentralised and stochastic (`policy.rs`): a tanh-squashed Gaussian for the
//!   continuous part (with the log-det correction of the squashing), a categorical over the
//!   allowed choices for the discrete part, their product for hybrid actions. One actor per
//!   *unit*: a team whose agents share it with a one-hot agent id (`sac`, `masac`), or one agent
//!   (`isac`: independent learners, nothing shared). Characters are not inputs: as MADDPG here,
//!   each agent learns from its own reward under its training character (`eftb train --groups n`).
//! * **Twin critics** per unit with Polyak-averaged targets and the clipped double-Q target (the
//!   minimum of the two). `sac` and `isac` read `[o_i, id, a_i]`, `masac` the global state and
//!   every agent's action, `[s, a_1..a_N, id]` (BenchMARL's MASAC). A critic's input holds agent
//!   `i`'s continuous part only; its outputs are one value per discrete choice of agent `i`, so
//!   every expectation over `i`'s own categorical is exact (discrete SAC, Christodoulou 2019) and
//!   the stored choice picks the output the TD error trains. Without a discrete part it has one
//!   output.
//! * **The update** (`update.rs`): the soft TD target
//!   `y = r + gamma (1 - term) [sum_k p'_k (min_c Q'_c(s', a'_-i, a'^c_i, k) - alpha_d ln p'_k)
//!   - alpha_c ln pi_c(a'^c_i)]` with every agent's next action sampled from its current actor;
//!   the critics' squared error; the actor's
//!   `alpha_c ln pi_c(a^c) + sum_k p_k (alpha_d ln p_k - min_c Q_c(s, a_-i, a^c, k))`,
//!   reparameterised through the squashed Gaussian, with the other agents' actions sampled from
//!   their current actors (held fixed: each actor's gradient goes through its own action only);
//!   then automatic entropy tuning of both temperatures (targets `-dim` and
//!   `weight * ln(n)`; [`SacConfig`]) and the target critics' Polyak step.
//!
//! Defaults and their sources: [`SacConfig`]. Checkpoints resume bit for bit.

mod actor;
mod config;
mod entry;
mod policy;
mod update;

pub use actor::{actor_loss, ActorBatch, ActorScratch, ActorStats};
pub use config::SacConfig;
pub use entry::{entry_isac, entry_masac, entry_sac};
pub use policy::{
    alpha_loss, bounded_log_std, expectation_backward, log1m_tanh2, masked_softmax, softplus,
    squashed_backward, squashed_sample, SacActor, SacPolicy,
};
pub use update::{critic_loss, UpdateStats};

use eftb_api::{Action, Env, EnvError, EnvSpec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use crate::adam::Adam;
use crate::learner::{team_layout, Counters, EpisodeRecord, Learner, LearnerError, TrainContext};
use crate::maddpg::{check_actions, store_step, JointBuffer, Layout, StepScratch, Widths};
use crate::nn::{Activation, Mlp, MlpCache};
use crate::policy::Policy;
use crate::runner::{run_episode, Characters, EpisodeAgent, StepView, TransitionView};
use crate::state::{StateError, StateReader, StateWriter};
use crate::team::{ActionLayout, InputLayout, Teams};

/// Which of the three learners.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// One actor and twin critics per team, critics over each agent's own observation and action.
    Sac,
    /// Independent learners: one actor and twin critics per agent, nothing shared.
    Isac,
    /// One actor per team, twin critics per team over the global state and the joint action.
    Masac,
}

impl Variant {
    /// The registry name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Sac => "sac",
            Variant::Isac => "isac",
            Variant::Masac => "masac",
        }
    }

    /// Whether the critics read the global state and the joint action.
    pub fn centralised(self) -> bool {
        self == Variant::Masac
    }
}

/// One unit's critics, targets, temperatures, optimisers (its actor lives in the policy).
struct Unit {
    agents: Vec<usize>,
    critics: [Mlp; 2],
    targets: [Mlp; 2],
    actor_opt: Adam,
    critic_opts: [Adam; 2],
    /// `ln alpha` of the continuous and of the discrete part.
    log_alpha: [f32; 2],
    alpha_opts: [Adam; 2],
    /// Target entropies of the continuous and the discrete part.
    target_entropy: [f32; 2],
    cache_t: [MlpCache; 2],
    cache_q: [MlpCache; 2],
    grad_a: Vec<f32>,
    grad_q: [Vec<f32>; 2],
}

/// Per-episode sums of the update statistics.
#[derive(Default)]
struct Sums {
    n: usize,
    s: UpdateStats,
    non_finite: bool,
}

/// Reusable buffers of acting and updating.
#[derive(Default)]
struct Work {
    step: StepScratch,
    acts: Vec<f32>,
    mask: Vec<bool>,
    cache: MlpCache,
    x: Vec<f32>,
    idx: Vec<usize>,
    /// Sampled joint action vectors (`bs` rows of `total_act`).
    joint: Vec<f32>,
    /// Per row and agent: each choice's probability and log-probability (`total_mask` per
    /// row), and the continuous part's `ln pi` (one per agent).
    jp: Vec<f32>,
    jlogp: Vec<f32>,
    jlpc: Vec<f32>,
    y: Vec<f32>,
    w: Vec<f32>,
    choice: Vec<usize>,
    slots: Vec<usize>,
    noise: Vec<f32>,
    masks: Vec<bool>,
    q_in: Vec<f32>,
    actor: ActorScratch,
}

/// The learner (`sac`, `isac` or `masac`).
pub struct Sac {
    /// The configuration the learner was built with (validated).
    pub config: SacConfig,
    /// The actors being trained, one per unit; what checkpoints save and `eval` runs.
    pub policy: SacPolicy,
    variant: Variant,
    units: Vec<Unit>,
    layout: Layout,
    buffer: JointBuffer,
    /// Where the agents' characters (their rewards) come from.
    pub characters: Characters,
    gamma: f32,
    rng: ChaCha8Rng,
    count: Counters,
    sums: Sums,
    work: Work,
}

/// The agents of each unit: the teams (`sac`, `masac`; each team's agents must share one
/// shape) or one unit per agent (`isac`).
fn unit_groups(spec: &EnvSpec, variant: Variant) -> Result<Vec<Vec<usize>>, LearnerError> {
    let algo = variant.name();
    if variant == Variant::Isac {
        if spec.agents.is_empty() {
            return Err(LearnerError::Unsupported {
                algo: algo.into(),
                env: spec.id.clone(),
                reason: "no agents".into(),
            });
        }
        return Ok((0..spec.n_agents()).map(|i| vec![i]).collect());
    }
    Ok(team_layout(spec, algo)?
        .into_iter()
        .map(|(_, m)| m)
        .collect())
}

/// A network of `sizes[0]` inputs, the hidden layers, `out` outputs.
fn mlp(input: usize, hidden: &[usize], out: usize, seed: u64) -> Mlp {
    let mut sizes = vec![input];
    sizes.extend_from_slice(hidden);
    sizes.push(out);
    Mlp::new(&sizes, Activation::Relu, Activation::Identity, seed)
}

impl Sac {
    /// A learner of `variant` for `spec`.
    pub fn new(
        spec: &EnvSpec,
        characters: Characters,
        config: SacConfig,
        seed: u64,
        variant: Variant,
    ) -> Result<Self, LearnerError> {
        let algo = variant.name();
        config.validate(algo)?;
        if let Characters::Space { space } = &characters {
            space.validate(Some(spec.n_components()))?;
        }
        check_actions(spec, algo)?;
        let groups = unit_groups(spec, variant)?;
        let n = spec.n_agents();
        // An agent id only where agents share a network.
        let id_dim = if config.agent_id && variant != Variant::Isac {
            n
        } else {
            0
        };
        let lay = Layout::of(spec);
        let mut actors = Vec::new();
        let mut units = Vec::new();
        for (u, members) in groups.iter().enumerate() {
            let a = &spec.agents[members[0]];
            let action = ActionLayout::of(&a.action);
            let (od, cd, nc) = (a.observation.dim(), action.cont_dim(), action.n_choices());
            let us = if u == 0 {
                seed
            } else {
                crate::seed_for(seed, u)
            };
            let actor = mlp(od + id_dim, &config.hidden, 2 * cd + nc, us ^ 0xA11CE);
            let q_in = if variant.centralised() {
                lay.state_dim + lay.total_act + id_dim
            } else {
                od + id_dim + cd
            };
            let critics = [
                mlp(q_in, &config.hidden, nc.max(1), us ^ 0xC1),
                mlp(q_in, &config.hidden, nc.max(1), us ^ 0xC2),
            ];
            let (na, nq) = (actor.n_params(), critics[0].n_params());
            let la = config.alpha_init.ln();
            units.push(Unit {
                agents: members.clone(),
                targets: critics.clone(),
                critics,
                actor_opt: Adam::new(na, config.actor_lr),
                critic_opts: [
                    Adam::new(nq, config.critic_lr),
                    Adam::new(nq, config.critic_lr),
                ],
                log_alpha: [la, la],
                alpha_opts: [Adam::new(1, config.alpha_lr), Adam::new(1, config.alpha_lr)],
                target_entropy: [
                    config.target_entropy.unwrap_or(-(cd as f32)),
                    config.discrete_target_entropy_weight * (nc.max(1) as f32).ln(),
                ],
                cache_t: Default::default(),
                cache_q: Default::default(),
                grad_a: vec![0.0; na],
                grad_q: [vec![0.0; nq], vec![0.0; nq]],
            });
            actors.push(SacActor {
                actor,
                input: InputLayout {
                    obs_dim: od,
                    id_dim,
                },
                action,
                log_std_min: config.log_std_min,
                log_std_max: config.log_std_max,
            });
        }
        let own = variant.centralised() && lay.own_state;
        let widths = Widths {
            agents: n,
            state: if own { lay.state_dim } else { 0 },
            obs: lay.total_obs,
            act: lay.total_act,
            mask: lay.total_mask,
        };
        crate::learner::check_buffer_memory(
            algo,
            "buffer_size",
            config.buffer_size,
            JointBuffer::bytes_per_row(widths),
        )?;
        Ok(Self {
            policy: SacPolicy {
                algo: algo.into(),
                units: Teams::new(actors, &groups, n),
            },
            variant,
            units,
            layout: lay,
            buffer: JointBuffer::new(config.buffer_size, widths),
            characters,
            gamma: config.gamma.unwrap_or(spec.gamma),
            rng: ChaCha8Rng::seed_from_u64(seed),
            count: Counters::default(),
            sums: Sums::default(),
            work: Work::default(),
            config,
        })
    }

    /// Joint transitions stored.
    pub fn buffer_len(&self) -> usize {
        self.buffer.len()
    }

    /// Number of units (actor and twin-critic sets).
    pub fn n_units(&self) -> usize {
        self.units.len()
    }

    /// The temperatures `[alpha_c, alpha_d]` of unit `u` (continuous, discrete).
    pub fn alphas(&self, u: usize) -> [f32; 2] {
        self.units[u].log_alpha.map(f32::exp)
    }

    /// The target entropies `[continuous, discrete]` of unit `u`.
    pub fn target_entropies(&self, u: usize) -> [f32; 2] {
        self.units[u].target_entropy
    }

    /// Critic `c` (0 or 1) of unit `u`.
    pub fn critic(&self, u: usize, c: usize) -> &Mlp {
        &self.units[u].critics[c]
    }

    /// One training episode of at most `max_steps` steps, reset with `seed`: every agent acts
    /// with a sample of its unit's actor, every joint transition is stored, and the learner
    /// updates every `update_every` frames once `learning_starts` are stored.
    pub fn train_episode(
        &mut self,
        env: &mut dyn Env,
        seed: u64,
        max_steps: usize,
    ) -> Result<EpisodeRecord, LearnerError> {
        let chars = self.characters.draw(env.spec(), &mut self.rng);
        self.sums = Sums::default();
        let out = run_episode(env, seed, max_steps, &chars, self)?;
        let ep = self.count.episodes;
        self.count.episodes += 1;
        let (n, s) = (self.sums.n, self.sums.s);
        let mean = |v: f32| (n > 0).then(|| v / n as f32);
        let mut rec = EpisodeRecord::from_outcome(ep, self.count.env_steps, &out);
        rec.critic_loss = mean(s.critic);
        rec.actor_loss = mean(s.actor);
        rec.updates = n;
        rec.extra = vec![
            ("q_mean".into(), mean(s.q)),
            ("alpha".into(), mean(s.alpha_c)),
            ("alpha_discrete".into(), mean(s.alpha_d)),
            ("log_prob".into(), mean(s.log_prob)),
            ("entropy_discrete".into(), mean(s.entropy_d)),
            ("critic_grad_norm".into(), mean(s.critic_norm)),
            ("actor_grad_norm".into(), mean(s.actor_norm)),
        ];
        Ok(rec)
    }
}

impl EpisodeAgent for Sac {
    fn wants_global_state(&self) -> bool {
        // The default global state is the observations, which the buffer already holds.
        self.variant.centralised() && self.layout.own_state
    }

    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        let lay = &self.layout;
        let wk = &mut self.work;
        wk.acts.clear();
        wk.acts.resize(lay.total_act, 0.0);
        lay.fill_masks(view.env, &mut wk.mask);
        for (u, unit) in self.units.iter().enumerate() {
            let actor = &self.policy.units[u];
            let (ad, od) = (actor.act_dim(), actor.out_dim());
            wk.x.clear();
            let mut rows = 0;
            for &i in unit.agents.iter().filter(|&&i| view.active[i]) {
                actor.input(&view.obs[i], i, &mut wk.x);
                rows += 1;
            }
            if rows == 0 {
                continue;
            }
            let z = actor.actor.forward(&wk.x, rows, &mut wk.cache);
            for (r, &i) in unit.agents.iter().filter(|&&i| view.active[i]).enumerate() {
                let o = lay.act_off[i];
                let slot = &mut wk.acts[o..o + ad];
                actor.sample(
                    &z[r * od..(r + 1) * od],
                    lay.mask(&wk.mask, i),
                    &mut self.rng,
                    slot,
                );
                actions[i] = actor.to_action(slot);
            }
        }
        Ok(())
    }

    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        self.count.env_steps += 1;
        let own = self.variant.centralised() && self.layout.own_state;
        let wk = &mut self.work;
        store_step(
            &mut self.buffer,
            &self.layout,
            own,
            view,
            &wk.acts,
            &wk.mask,
            &mut wk.step,
        );
        if self.buffer.len() >= self.config.learning_starts
            && self
                .count
                .env_steps
                .is_multiple_of(self.config.update_every)
        {
            let s = self.update();
            self.count.updates += 1;
            let t = &mut self.sums;
            t.n += 1;
            t.non_finite |= !s.all_finite();
            t.s.add(&s);
        }
        Ok(())
    }

    /// A non-finite update ends the episode at once, so its record carries the bad loss to the
    /// training loop's guard (which stops the run) before a poisoned actor acts again.
    fn wants_stop(&self) -> bool {
        self.sums.non_finite
    }
}

const EXTRA: [&str; 7] = [
    "q_mean",
    "alpha",
    "alpha_discrete",
    "log_prob",
    "entropy_discrete",
    "critic_grad_norm",
    "actor_grad_norm",
];

impl Learner for Sac {
    fn algo(&self) -> &str {
        &self.policy.algo
    }

    fn extra_columns(&self) -> Vec<String> {
        EXTRA.iter().map(|s| s.to_string()).collect()
    }

    fn train_iteration(
        &mut self,
        env: &mut dyn Env,
        ctx: &TrainContext,
    ) -> Result<Vec<EpisodeRecord>, LearnerError> {
        let seed = eftb_api::seed::derive(ctx.seed, self.count.episodes as u64);
        Ok(vec![self.train_episode(env, seed, ctx.max_steps)?])
    }

    fn policy(&self) -> Box<dyn Policy> {
        Box::new(self.policy.clone())
    }

    fn state_json(&self) -> Value {
        let critics: Vec<&Mlp> = self.units.iter().flat_map(|u| u.critics.iter()).collect();
        let alphas: Vec<[f32; 2]> = (0..self.units.len()).map(|u| self.alphas(u)).collect();
        serde_json::json!({ "critics": critics, "alphas": alphas })
    }

    fn resumable(&self) -> bool {
        true
    }

    fn save_state(&self, w: &mut StateWriter) -> std::io::Result<()> {
        w.usize(self.count.episodes)?;
        w.usize(self.count.env_steps)?;
        w.usize(self.count.updates)?;
        w.rng(&self.rng)?;
        w.usize(self.units.len())?;
        for (u, unit) in self.units.iter().enumerate() {
            w.f32s(&self.policy.units[u].actor.params)?;
            for c in 0..2 {
                w.f32s(&unit.critics[c].params)?;
                w.f32s(&unit.targets[c].params)?;
            }
            w.f32s(&unit.log_alpha)?;
            unit.actor_opt.save_state(w)?;
            for opt in unit.critic_opts.iter().chain(&unit.alpha_opts) {
                opt.save_state(w)?;
            }
        }
        self.buffer.save_state(w)
    }

    fn load_state(&mut self, r: &mut StateReader) -> Result<(), StateError> {
        self.count.episodes = r.usize("episodes")?;
        self.count.env_steps = r.usize("env_steps")?;
        self.count.updates = r.usize("updates")?;
        self.rng = r.rng("random stream")?;
        r.expect_usize("units", self.units.len())?;
        for (u, unit) in self.units.iter_mut().enumerate() {
            let f = |what: &str| format!("unit {u} {what}");
            r.f32s_exact(&f("actor"), &mut self.policy.units[u].actor.params)?;
            for c in 0..2 {
                r.f32s_exact(&f(&format!("critic {c}")), &mut unit.critics[c].params)?;
                r.f32s_exact(
                    &f(&format!("target critic {c}")),
                    &mut unit.targets[c].params,
                )?;
            }
            r.f32s_exact(&f("log temperatures"), &mut unit.log_alpha)?;
            unit.actor_opt.load_state(r, &f("actor optimiser"))?;
            for (c, opt) in unit.critic_opts.iter_mut().enumerate() {
                opt.load_state(r, &f(&format!("critic {c} optimiser")))?;
            }
            for (c, opt) in unit.alpha_opts.iter_mut().enumerate() {
                opt.load_state(r, &f(&format!("temperature {c} optimiser")))?;
            }
        }
        self.buffer.load_state(r, "replay buffer")
    }

    fn counters(&self) -> Counters {
        self.count
    }
}
