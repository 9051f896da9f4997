//! Multi-character TD3 with hybrid actions (the paper's Algorithm 1).
//!
//! The actor maps `[o, c]` to `tanh` outputs in `[-1, 1]`: first the continuous action
//! (normalised; scaled onto the action box for the environment), then one proto-action that the
//! post-processor [`post_process`] maps onto the discrete choices. Twin critics score
//! `[o, c, a]` where `a` is the actor-space vector (continuous part and proto-action), so the
//! actor gradient flows through the proto-action. Target policy smoothing, delayed policy updates
//! and soft target updates follow TD3 (Fujimoto et al. 2018). Each episode every agent gets its
//! character from the run's [`Characters`] source (Algorithm 1: a draw from the character space
//! per agent and episode); agents of one team share one actor and one pair of critics.
//! With `K = 0` inputs (`Td3Config::character_input = false`) this is plain TD3, the paper's
//! "without EFT" learner (rewards still follow each agent's character).
//!
//! **Updates run one environment step behind.** The updates a transition earns
//! (`updates_per_step` once the buffer holds `learning_starts`) run beside the physics of the
//! next step (`EpisodeAgent::step_beside`: the environment on one core, the update on the
//! other), and the episode's last ones right after its last step. So the actions of step
//! `t + 1` come from the actor before the update of step `t`: one update stale, as in
//! asynchronous actor-learner implementations; every update still samples every transition
//! stored before it. The order is fixed by this definition, not by the threads: one thread
//! runs the same sequence and gets the same bits.
//!
//! Registered twice: `eft` (character input) and `td3` (none), by `entry.rs` (which also reads
//! version-1 checkpoints). `build.rs` builds each team's networks, optimisers and buffer;
//! `update.rs` holds the update math.

mod build;
mod config;
mod entry;
mod policy;
mod update;

pub use config::Td3Config;
pub use entry::{entry_eft, entry_td3, upgrade_v1};
pub use policy::{
    post_process, post_process_w, proto_bin_centre, ActorLikelihood, Exploration, Td3Policy,
    TeamActor,
};

use build::{build_team, check_characters};
use eftb_api::{Action, Env, EnvError, EnvSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::Value;

use crate::adam::Adam;
use crate::character::CharacterSpace;
use crate::learner::{team_layout, Counters, EpisodeRecord, Learner, LearnerError, TrainContext};
use crate::nn::{Mlp, MlpCache};
use crate::per::Prioritized;
use crate::policy::Policy;
use crate::replay::{Batch, ReplayBuffer};
use crate::runner::{run_episode, Characters, EpisodeAgent, StepView, TransitionView};
use crate::state::{StateError, StateReader, StateWriter};
use crate::team::Teams;

/// One team's critics, targets, optimisers, replay buffer and scratch.
struct Team {
    agents: Vec<usize>,
    actor_target: Mlp,
    critics: [Mlp; 2],
    critic_targets: [Mlp; 2],
    actor_opt: Adam,
    critic_opts: [Adam; 2],
    buffer: ReplayBuffer,
    /// The buffer's priorities under `replay = "prioritized"`.
    per: Option<Prioritized>,
    batch: Batch,
    cache_a: MlpCache,
    /// The actor's cache for acting (its batch, the team's agents, differs from the update's:
    /// one cache each keeps both from reallocating every step).
    cache_act: MlpCache,
    cache_q: [MlpCache; 2],
    grad_a: Vec<f32>,
    grad_q: [Vec<f32>; 2],
    xbuf: Vec<f32>,
    dbuf: [Vec<f32>; 2],
    work: update::Work,
}

/// The learner: the policy, and per team twin critics, targets, optimisers and a replay buffer.
pub struct Td3 {
    /// The configuration the learner was built with (checked by [`Td3Config::validate`]).
    pub config: Td3Config,
    /// The actors being trained, one per team; what checkpoints save and `eval` runs.
    pub policy: Td3Policy,
    teams: Vec<Team>,
    /// Where the agents' characters come from during training.
    pub characters: Characters,
    /// The space relabelling draws from (the training space).
    pub space: Option<CharacterSpace>,
    gamma: f32,
    rng: ChaCha8Rng,
    count: Counters,
    // per-episode scratch for the rollout
    raws: Vec<f32>,
    x: Vec<f32>,
    losses: LossSums,
    /// Teams whose updates for the last transition have not run yet (see `step_beside`).
    pending: Vec<usize>,
}

#[derive(Default)]
struct LossSums {
    critic: f64,
    critic_n: usize,
    actor: f64,
    actor_n: usize,
    updates: usize,
}

impl Td3 {
    /// A learner for `spec` whose agents draw their characters from `space` each episode (the
    /// paper's Algorithm 1).
    pub fn new(
        spec: &EnvSpec,
        space: CharacterSpace,
        config: Td3Config,
        seed: u64,
    ) -> Result<Self, LearnerError> {
        Self::build(
            spec,
            Characters::Space {
                space: space.clone(),
            },
            Some(space),
            config,
            seed,
        )
    }

    /// A learner with characters from any source (`space` is what relabelling draws from).
    pub fn build(
        spec: &EnvSpec,
        characters: Characters,
        space: Option<CharacterSpace>,
        config: Td3Config,
        seed: u64,
    ) -> Result<Self, LearnerError> {
        let algo = if config.character_input { "eft" } else { "td3" };
        config.validate()?;
        let k = spec.n_components();
        check_characters(&config, space.as_ref(), &characters, k, algo)?;
        let layout = team_layout(spec, algo)?;
        let char_dim = if config.character_input { k } else { 0 };
        let id_dim = if config.agent_id { spec.n_agents() } else { 0 };
        // One buffer per team, each of `buffer_size` transitions: refuse what cannot fit.
        let per_transition: usize = layout
            .iter()
            .map(|(_, members)| {
                let a = &spec.agents[members[0]];
                let act_dim = a.action.continuous_dim() + usize::from(a.action.discrete.is_some());
                ReplayBuffer::bytes_per_transition(a.observation.dim() + id_dim, act_dim, k)
            })
            .sum();
        crate::learner::check_buffer_memory(
            algo,
            "buffer_size",
            config.buffer_size,
            per_transition,
        )?;
        let mut actors = Vec::new();
        let mut teams = Vec::new();
        for (t, (_, members)) in layout.iter().enumerate() {
            // Team 0 keeps the seeds of the single-team learner; later teams get their own.
            let ts = if t == 0 {
                seed
            } else {
                crate::seed_for(seed, t)
            };
            let (team, actor) = build_team(spec, members, ts, &config, id_dim, char_dim, k, algo)?;
            teams.push(team);
            actors.push(actor);
        }
        let gamma = config.gamma.unwrap_or(spec.gamma);
        Ok(Self {
            policy: Td3Policy {
                algo: algo.into(),
                teams: Teams::new(actors, layout.iter().map(|(_, m)| m), spec.n_agents()),
                exploration: Exploration {
                    continuous: config.explore_noise,
                    proto: config.proto_noise,
                },
            },
            teams,
            characters,
            space,
            gamma,
            rng: ChaCha8Rng::seed_from_u64(seed),
            count: Counters::default(),
            raws: Vec::new(),
            x: Vec::new(),
            losses: LossSums::default(),
            pending: Vec::new(),
            config,
        })
    }

    /// The twin critics of team `t` (for inspection and checkpoints).
    pub fn critics(&self, t: usize) -> &[Mlp; 2] {
        &self.teams[t].critics
    }

    /// Transitions stored in team `t`'s replay buffer.
    pub fn buffer_len(&self, t: usize) -> usize {
        self.teams[t].buffer.len()
    }

    /// Team `t`'s replay buffer (to fill it by hand, e.g. in a benchmark).
    pub fn buffer_mut(&mut self, t: usize) -> &mut ReplayBuffer {
        &mut self.teams[t].buffer
    }

    /// Under prioritized replay, give every filled slot of team `t`'s buffer that has no
    /// priority yet the largest one so far (after filling the buffer by hand with
    /// [`Td3::buffer_mut`]); nothing under uniform replay.
    pub fn sync_priorities(&mut self, t: usize) {
        let team = &mut self.teams[t];
        if let Some(per) = &mut team.per {
            for slot in 0..team.buffer.len() {
                if per.priority(slot) == 0.0 {
                    per.insert(slot);
                }
            }
        }
    }

    /// One TD3 update of team `t` from a sampled minibatch; returns `(critic loss, actor loss
    /// if the policy was updated)`.
    pub fn update(&mut self, t: usize) -> (f32, Option<f32>) {
        let team = &mut self.teams[t];
        let (c, a) = update::update(
            team,
            &mut self.policy.teams[t].actor,
            &self.config,
            self.space.as_ref(),
            self.gamma,
            self.count.updates + 1,
            self.count.env_steps,
            &mut self.rng,
        );
        self.count.updates += 1;
        (c, a)
    }

    /// The updates the last transition earned (`updates_per_step` for every team in `pending`).
    fn run_pending(&mut self) {
        for p in 0..self.pending.len() {
            let t = self.pending[p];
            for _ in 0..self.config.updates_per_step {
                let (c, a) = self.update(t);
                let l = &mut self.losses;
                l.critic += c as f64;
                l.critic_n += 1;
                l.updates += 1;
                if let Some(a) = a {
                    l.actor += a as f64;
                    l.actor_n += 1;
                }
            }
        }
        self.pending.clear();
    }

    /// Run one training episode of at most `max_steps` steps on `env` (reset with `seed`):
    /// every agent gets its character from the learner's source, acts with its team's actor plus
    /// exploration noise, stores its transitions, and the learner updates after every step (beside
    /// the next step's physics; see the module documentation).
    pub fn train_episode(
        &mut self,
        env: &mut dyn Env,
        seed: u64,
        max_steps: usize,
    ) -> Result<EpisodeRecord, LearnerError> {
        let chars = self.characters.draw(env.spec(), &mut self.rng);
        self.losses = LossSums::default();
        let out = run_episode(env, seed, max_steps, &chars, self)?;
        let ep = self.count.episodes;
        self.count.episodes += 1;
        let l = &self.losses;
        let mean = |s: f64, n: usize| (n > 0).then(|| (s / n as f64) as f32);
        let mut rec = EpisodeRecord::from_outcome(ep, self.count.env_steps, &out);
        rec.critic_loss = mean(l.critic, l.critic_n);
        rec.actor_loss = mean(l.actor, l.actor_n);
        rec.updates = l.updates;
        Ok(rec)
    }
}

impl EpisodeAgent for Td3 {
    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        let n = view.obs.len();
        let ad_of = |p: &Td3Policy, i: usize| p.actor_of(i).act_dim();
        let total: usize = (0..n).map(|i| ad_of(&self.policy, i)).sum();
        self.raws.resize(total, 0.0);
        let offsets: Vec<usize> = (0..n)
            .scan(0, |at, i| {
                let o = *at;
                *at += ad_of(&self.policy, i);
                Some(o)
            })
            .collect();
        // Each team's actor on all its agents in one batch.
        let mut policy_rows = vec![false; n];
        for (t, team) in self.teams.iter_mut().enumerate() {
            if team.buffer.len() < self.config.random_transitions {
                continue;
            }
            let actor = &self.policy.teams[t];
            self.x.clear();
            for &i in &team.agents {
                actor.input(&view.obs[i], &view.characters[i], i, &mut self.x);
            }
            let out = actor
                .actor
                .forward(&self.x, team.agents.len(), &mut team.cache_act);
            let ad = actor.act_dim();
            for (r, &i) in team.agents.iter().enumerate() {
                self.raws[offsets[i]..offsets[i] + ad].copy_from_slice(&out[r * ad..(r + 1) * ad]);
                policy_rows[i] = true;
            }
        }
        // Exploration, in agent order: uniform actions while a team fills its buffer, then
        // Gaussian noise on the actor's output (its std times the decay schedule's scale).
        let scale = self.config.explore_scale(self.count.env_steps);
        for i in 0..n {
            let actor = self.policy.actor_of(i);
            let (ad, cd) = (actor.act_dim(), actor.cont_dim());
            let raw = &mut self.raws[offsets[i]..offsets[i] + ad];
            if !policy_rows[i] {
                for v in raw.iter_mut() {
                    *v = self.rng.gen_range(-1.0..=1.0);
                }
                continue;
            }
            for (j, v) in raw.iter_mut().enumerate() {
                if j >= cd && self.config.proto_epsilon_greedy {
                    if let Some(d) = actor.action.discrete.as_ref() {
                        if self.rng.gen::<f32>() < scale {
                            let k = self.rng.gen_range(0..d.n) as i32;
                            *v = proto_bin_centre(d.start + k, d);
                        }
                    }
                    continue;
                }
                let s = scale
                    * if j < cd {
                        self.config.explore_noise
                    } else {
                        self.config.proto_noise
                    };
                let e: f32 = StandardNormal.sample(&mut self.rng);
                *v = (*v + s * e).clamp(-1.0, 1.0);
            }
        }
        for (i, a) in actions.iter_mut().enumerate() {
            if view.active[i] {
                let actor = self.policy.actor_of(i);
                *a = actor.to_action(&self.raws[offsets[i]..offsets[i] + actor.act_dim()]);
            }
        }
        Ok(())
    }

    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        self.count.env_steps += 1;
        let mut at = 0;
        let mut row = Vec::new();
        let mut next_row = Vec::new();
        for i in 0..view.obs.len() {
            let actor = self.policy.actor_of(i);
            let ad = actor.act_dim();
            if view.active[i] {
                let team = &mut self.teams[self.policy.teams.team_of[i]];
                let (obs, next): (&[f32], &[f32]) = if actor.input.id_dim > 0 {
                    row.clear();
                    next_row.clear();
                    actor.input(&view.obs[i], &[], i, &mut row);
                    actor.input(&view.next_obs[i], &[], i, &mut next_row);
                    (&row, &next_row)
                } else {
                    (&view.obs[i], &view.next_obs[i])
                };
                let slot = team.buffer.push(
                    obs,
                    &self.raws[at..at + ad],
                    view.env.reward_components(i),
                    view.env.fixed_reward(i),
                    next,
                    view.terminated(i),
                    &view.characters[i],
                );
                if let Some(per) = &mut team.per {
                    per.insert(slot);
                }
            }
            at += ad;
        }
        // The updates this transition earns run beside the next step's physics
        // (`step_beside`), or at the end of the episode (`finish`).
        self.pending.clear();
        for t in 0..self.teams.len() {
            if self.teams[t].buffer.len() >= self.config.learning_starts.max(1) {
                self.pending.push(t);
            }
        }
        Ok(())
    }

    fn step_beside(
        &mut self,
        step_env: &mut (dyn FnMut() -> Result<(), EnvError> + Send),
    ) -> Result<(), EnvError> {
        if self.pending.is_empty() {
            return step_env();
        }
        let (stepped, ()) = crate::pair::join_if_parallel(step_env, || self.run_pending());
        stepped
    }

    fn finish(&mut self) -> Result<(), EnvError> {
        self.run_pending();
        Ok(())
    }
}

impl Learner for Td3 {
    fn algo(&self) -> &str {
        &self.policy.algo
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
        let critics: Vec<&Mlp> = self.teams.iter().flat_map(|t| t.critics.iter()).collect();
        serde_json::json!({ "critics": critics })
    }

    fn resumable(&self) -> bool {
        true
    }

    fn save_state(&self, w: &mut StateWriter) -> std::io::Result<()> {
        w.usize(self.count.episodes)?;
        w.usize(self.count.env_steps)?;
        w.usize(self.count.updates)?;
        w.rng(&self.rng)?;
        w.usize(self.teams.len())?;
        for (t, team) in self.teams.iter().enumerate() {
            w.f32s(&self.policy.teams[t].actor.params)?;
            w.f32s(&team.actor_target.params)?;
            for k in 0..2 {
                w.f32s(&team.critics[k].params)?;
                w.f32s(&team.critic_targets[k].params)?;
            }
            team.actor_opt.save_state(w)?;
            for opt in &team.critic_opts {
                opt.save_state(w)?;
            }
            team.buffer.save_state(w)?;
            if let Some(per) = &team.per {
                per.save_state(w)?;
            }
        }
        Ok(())
    }

    fn load_state(&mut self, r: &mut StateReader) -> Result<(), StateError> {
        self.count.episodes = r.usize("episodes")?;
        self.count.env_steps = r.usize("env_steps")?;
        self.count.updates = r.usize("updates")?;
        self.rng = r.rng("random stream")?;
        r.expect_usize("teams", self.teams.len())?;
        for (t, team) in self.teams.iter_mut().enumerate() {
            let f = |what: &str| format!("team {t} {what}");
            r.f32s_exact(&f("actor"), &mut self.policy.teams[t].actor.params)?;
            r.f32s_exact(&f("target actor"), &mut team.actor_target.params)?;
            for k in 0..2 {
                r.f32s_exact(&f(&format!("critic {k}")), &mut team.critics[k].params)?;
                r.f32s_exact(
                    &f(&format!("target critic {k}")),
                    &mut team.critic_targets[k].params,
                )?;
            }
            team.actor_opt.load_state(r, &f("actor optimiser"))?;
            for (k, opt) in team.critic_opts.iter_mut().enumerate() {
                opt.load_state(r, &f(&format!("critic {k} optimiser")))?;
            }
            team.buffer.load_state(r, &f("replay buffer"))?;
            if let Some(per) = &mut team.per {
                per.load_state(r, &f("replay priorities"))?;
            }
        }
        Ok(())
    }

    fn counters(&self) -> Counters {
        self.count
    }
}

/// Roll out `policy` deterministically (no noise) for one episode with the given per-agent
/// characters; returns each agent's return under its own character.
pub fn evaluate_policy(
    policy: &dyn Policy,
    env: &mut dyn Env,
    characters: &[Vec<f32>],
    seed: u64,
    max_steps: usize,
) -> Result<Vec<f32>, EnvError> {
    let mut agent = crate::runner::PolicyAgent::new(policy);
    Ok(run_episode(env, seed, max_steps, characters, &mut agent)?.returns)
}
