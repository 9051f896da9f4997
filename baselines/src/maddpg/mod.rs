//! MADDPG (Lowe et al. 2017) and independent DDPG, on any action space of the contract.
//!
//! * **Actors** are decentralised and deterministic: one per *unit* — a team whose agents share
//!   it (parameter sharing with a one-hot agent id, EPyMARL's and BenchMARL's default) or, with
//!   `share_params = false`, one agent. An actor maps `[o, id]` to raw outputs: the continuous
//!   part goes through `tanh` and is scaled onto the action box; the discrete part (MPE's five
//!   moves, the lane change of a hybrid driving action) is a straight-through Gumbel-softmax head
//!   (EPyMARL's choice; `policy.rs`). Exploration: Gaussian noise on the continuous part, Gumbel
//!   sampling of the discrete part; evaluation is deterministic (`tanh`, arg-max).
//! * **Critics**, one per unit: `maddpg` reads `[s, a_1..a_N, id]` — the global state
//!   (`Env::global_state`) and every agent's action vector, all teams included; `iddpg` reads
//!   `[o_i, id, a_i]`, its own observation and action only.
//! * **Replay** of joint transitions (`buffer.rs`); **target networks** with Polyak averaging; the
//!   update (`update.rs`) is Lowe et al.'s: critic by TD(0) against the target actors' greedy joint
//!   action, then each agent's actor by `-Q_i(s, a_1..pi_i(o_i)..a_N)` (the other agents'
//!   actions from the replay) plus EPyMARL's regulariser on the squared pre-activations.
//! * **Construction** (`build.rs`): the action spaces refused, the agents grouped into units,
//!   each unit's actor, critic, targets and optimisers.
//!
//! Agents never see characters: rewards are each agent's own under its training character (the
//! n-group society of `eftb train --groups n`). Defaults and their sources: [`MaddpgConfig`].

mod buffer;
mod build;
mod config;
mod policy;
mod update;

pub use buffer::{JointBuffer, JointStep, Widths};
pub use config::MaddpgConfig;
pub use policy::{
    argmax_masked, gumbel, gumbel_softmax_backward, gumbel_softmax_forward, MaddpgPolicy, UnitActor,
};
pub use update::UpdateStats;

pub(crate) use build::check_actions;
use build::{build_units, unit_groups};
use eftb_api::{Action, Env, EnvError, EnvSpec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use crate::adam::Adam;
use crate::learner::{
    AlgoEntry, Counters, EpisodeRecord, Learner, LearnerError, LearnerSetup, Supports, TrainContext,
};
use crate::nn::{Mlp, MlpCache};
use crate::per::{Prioritized, ReplayKind};
use crate::policy::Policy;
use crate::runner::{run_episode, Characters, EpisodeAgent, StepView, TransitionView};
use crate::team::Teams;

/// One unit's critic, target networks, optimisers and caches (its actor lives in the policy).
struct Unit {
    agents: Vec<usize>,
    actor_target: Mlp,
    critic: Mlp,
    critic_target: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    cache_a: MlpCache,
    cache_q: MlpCache,
    cache_t: MlpCache,
    grad_a: Vec<f32>,
    grad_q: Vec<f32>,
}

/// Where each agent's parts sit in a joint row.
pub(crate) struct Layout {
    pub(crate) obs_off: Vec<usize>,
    pub(crate) obs_dim: Vec<usize>,
    pub(crate) act_off: Vec<usize>,
    pub(crate) act_dim: Vec<usize>,
    pub(crate) mask_off: Vec<usize>,
    pub(crate) n_choices: Vec<usize>,
    pub(crate) total_obs: usize,
    pub(crate) total_act: usize,
    pub(crate) total_mask: usize,
    /// The critic's state width (`spec.state_dim()`).
    pub(crate) state_dim: usize,
    /// Whether the backend has a global state of its own (else it is the observations).
    pub(crate) own_state: bool,
}

impl Layout {
    pub(crate) fn obs<'a>(&self, joint: &'a [f32], i: usize) -> &'a [f32] {
        &joint[self.obs_off[i]..self.obs_off[i] + self.obs_dim[i]]
    }

    pub(crate) fn mask<'a>(&self, joint: &'a [bool], i: usize) -> Option<&'a [bool]> {
        (self.n_choices[i] > 0)
            .then(|| &joint[self.mask_off[i]..self.mask_off[i] + self.n_choices[i]])
    }
}

impl Layout {
    /// Every agent's discrete-action mask now (`env.action_mask`), concatenated into `mask`
    /// (`total_mask` values; all allowed where the backend masks nothing).
    pub(crate) fn fill_masks(&self, env: &dyn Env, mask: &mut Vec<bool>) {
        mask.clear();
        mask.resize(self.total_mask, true);
        for i in 0..self.n_choices.len() {
            if self.n_choices[i] > 0 {
                let m = self.mask_off[i];
                env.action_mask(i, &mut mask[m..m + self.n_choices[i]]);
            }
        }
    }
}

/// Reusable buffers of [`store_step`].
#[derive(Default)]
pub(crate) struct StepScratch {
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    next_mask: Vec<bool>,
    terminal: Vec<bool>,
    next_active: Vec<bool>,
}

/// Store the joint step `view` in `buf`: every agent's observations before and after, the
/// joint action vector `act` and the masks `mask` it was taken under, the masks after it, the
/// rewards and flags (an agent terminated by the task does not act after the step), and with
/// `own_state` the backend's global states. Returns the row it went to.
pub(crate) fn store_step(
    buf: &mut JointBuffer,
    lay: &Layout,
    own_state: bool,
    view: &TransitionView,
    act: &[f32],
    mask: &[bool],
    s: &mut StepScratch,
) -> usize {
    s.obs.clear();
    s.next_obs.clear();
    for (o, no) in view.obs.iter().zip(view.next_obs) {
        s.obs.extend_from_slice(o);
        s.next_obs.extend_from_slice(no);
    }
    lay.fill_masks(view.env, &mut s.next_mask);
    s.terminal.clear();
    s.next_active.clear();
    for i in 0..view.obs.len() {
        let t = view.terminated(i);
        s.terminal.push(t);
        s.next_active.push(view.active[i] && !t);
    }
    buf.push(&JointStep {
        state: if own_state { view.state } else { &[] },
        next_state: if own_state { view.next_state } else { &[] },
        obs: &s.obs,
        next_obs: &s.next_obs,
        act,
        reward: view.rewards,
        terminal: &s.terminal,
        active: view.active,
        next_active: &s.next_active,
        mask,
        next_mask: &s.next_mask,
    })
}

/// Per-episode sums of the update statistics.
#[derive(Default)]
struct Sums {
    n: usize,
    critic: f64,
    actor: f64,
    reg: f64,
    q: f64,
    critic_norm: f64,
    actor_norm: f64,
    /// Whether an update of this episode gave a non-finite value.
    non_finite: bool,
}

/// Reusable buffers of acting and updating.
#[derive(Default)]
struct Work {
    step: StepScratch,
    acts: Vec<f32>,
    mask: Vec<bool>,
    cache: MlpCache,
    idx: Vec<usize>,
    next_act: Vec<f32>,
    x: Vec<f32>,
    y: Vec<f32>,
    w: Vec<f32>,
    dq: Vec<f32>,
    dx: Vec<f32>,
    z: Vec<f32>,
    a: Vec<f32>,
    soft: Vec<f32>,
    noise: Vec<f32>,
    dz: Vec<f32>,
    slots: Vec<usize>,
    /// Prioritized replay: each sampled row's importance weight, and the sum and count of
    /// its agents' `|TD error|`s over the units.
    iw: Vec<f32>,
    td_sum: Vec<f32>,
    td_n: Vec<f32>,
}

/// The learner (`maddpg` with centralised critics, `iddpg` with independent ones).
pub struct Maddpg {
    /// The configuration the learner was built with (validated).
    pub config: MaddpgConfig,
    /// The actors being trained, one per unit; what checkpoints save and `eval` runs.
    pub policy: MaddpgPolicy,
    centralised: bool,
    units: Vec<Unit>,
    layout: Layout,
    buffer: JointBuffer,
    /// The buffer's priorities under `replay = "prioritized"`.
    per: Option<Prioritized>,
    /// Where the agents' characters (their rewards) come from.
    pub characters: Characters,
    gamma: f32,
    rng: ChaCha8Rng,
    count: Counters,
    sums: Sums,
    work: Work,
}

fn algo_name(centralised: bool) -> &'static str {
    if centralised {
        "maddpg"
    } else {
        "iddpg"
    }
}

impl Maddpg {
    /// A learner for `spec`: `centralised` gives MADDPG, else IDDPG.
    pub fn new(
        spec: &EnvSpec,
        characters: Characters,
        config: MaddpgConfig,
        seed: u64,
        centralised: bool,
    ) -> Result<Self, LearnerError> {
        let algo = algo_name(centralised);
        config.validate(algo)?;
        let k = spec.n_components();
        if let Characters::Space { space } = &characters {
            space.validate(Some(k))?;
        }
        let n = spec.n_agents();
        check_actions(spec, algo)?;
        let groups = unit_groups(spec, &config, algo)?;
        let id_dim = if config.agent_id { n } else { 0 };
        let lay = Layout::of(spec);
        let (actors, units) = build_units(spec, &config, &lay, &groups, id_dim, seed, centralised);
        let widths = Widths {
            agents: n,
            state: if centralised && lay.own_state {
                lay.state_dim
            } else {
                0
            },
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
            policy: MaddpgPolicy {
                algo: algo.into(),
                units: Teams::new(actors, &groups, n),
                explore_noise: config.explore_noise,
            },
            centralised,
            units,
            layout: lay,
            buffer: JointBuffer::new(config.buffer_size, widths),
            per: (config.replay == ReplayKind::Prioritized)
                .then(|| Prioritized::new(config.buffer_size, config.per())),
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

    /// The critic of unit `u`.
    pub fn critic(&self, u: usize) -> &Mlp {
        &self.units[u].critic
    }

    /// Number of units (actor-critic pairs).
    pub fn n_units(&self) -> usize {
        self.units.len()
    }

    /// One training episode of at most `max_steps` steps, reset with `seed`: every agent acts
    /// with its unit's actor plus exploration, every joint transition is stored, and the
    /// learner updates every `update_every` frames once `learning_starts` are stored.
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
        let s = &self.sums;
        let mean = |v: f64| (s.n > 0).then(|| (v / s.n as f64) as f32);
        let mut rec = EpisodeRecord::from_outcome(ep, self.count.env_steps, &out);
        rec.critic_loss = mean(s.critic);
        rec.actor_loss = mean(s.actor);
        rec.updates = s.n;
        rec.extra = vec![
            ("reg_loss".into(), mean(s.reg)),
            ("q_mean".into(), mean(s.q)),
            ("critic_grad_norm".into(), mean(s.critic_norm)),
            ("actor_grad_norm".into(), mean(s.actor_norm)),
        ];
        Ok(rec)
    }
}

impl EpisodeAgent for Maddpg {
    fn wants_global_state(&self) -> bool {
        // The default global state is the observations, which the buffer already holds.
        self.centralised && self.layout.own_state
    }

    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        let lay = &self.layout;
        let wk = &mut self.work;
        wk.acts.clear();
        wk.acts.resize(lay.total_act, 0.0);
        lay.fill_masks(view.env, &mut wk.mask);
        for (u, unit) in self.units.iter().enumerate() {
            let actor = &self.policy.units[u];
            let ad = actor.act_dim();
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
                let mask = lay.mask(&wk.mask, i);
                actor.explore(
                    &z[r * ad..(r + 1) * ad],
                    mask,
                    self.config.explore_noise,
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
        let own = self.centralised && self.layout.own_state;
        let wk = &mut self.work;
        let row = store_step(
            &mut self.buffer,
            &self.layout,
            own,
            view,
            &wk.acts,
            &wk.mask,
            &mut wk.step,
        );
        if let Some(per) = &mut self.per {
            per.insert(row);
        }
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
            t.critic += s.critic as f64;
            t.actor += s.actor as f64;
            t.reg += s.reg as f64;
            t.q += s.q as f64;
            t.critic_norm += s.critic_norm as f64;
            t.actor_norm += s.actor_norm as f64;
            t.non_finite |= ![s.critic, s.actor, s.reg, s.q, s.critic_norm, s.actor_norm]
                .iter()
                .all(|v| v.is_finite());
        }
        Ok(())
    }

    /// A non-finite update ends the episode at once, so its record carries the bad loss to the
    /// training loop's guard (which stops the run) before a poisoned actor acts again.
    fn wants_stop(&self) -> bool {
        self.sums.non_finite
    }
}

impl Learner for Maddpg {
    fn algo(&self) -> &str {
        &self.policy.algo
    }

    fn extra_columns(&self) -> Vec<String> {
        ["reg_loss", "q_mean", "critic_grad_norm", "actor_grad_norm"]
            .iter()
            .map(|s| s.to_string())
            .collect()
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
        let critics: Vec<&Mlp> = self.units.iter().map(|u| &u.critic).collect();
        serde_json::json!({ "critics": critics })
    }

    fn counters(&self) -> Counters {
        self.count
    }
}

fn check_config(v: &Value, centralised: bool) -> Result<Value, LearnerError> {
    let algo = algo_name(centralised);
    let c: MaddpgConfig = crate::config::parse(algo, v)?;
    c.validate(algo)?;
    Ok(crate::config::to_value(&c))
}

fn new_learner(
    spec: &EnvSpec,
    setup: &LearnerSetup,
    centralised: bool,
) -> Result<Box<dyn Learner>, LearnerError> {
    let c: MaddpgConfig = crate::config::parse(algo_name(centralised), &setup.config)?;
    Ok(Box::new(Maddpg::new(
        spec,
        setup.characters.clone(),
        c,
        setup.seed,
        centralised,
    )?))
}

fn load_policy(v: &Value) -> Result<Box<dyn Policy>, LearnerError> {
    let p: MaddpgPolicy = serde_json::from_value(v.clone())
        .map_err(|e| LearnerError::Checkpoint(format!("MADDPG policy: {e}")))?;
    p.units.check(
        "MADDPG policy: ",
        "actor",
        "unit",
        |a| (&a.actor, a.input_dim(), a.act_dim()),
        |_, _| Ok(()),
    )?;
    Ok(Box::new(p))
}

fn entry(centralised: bool) -> AlgoEntry {
    AlgoEntry {
        name: algo_name(centralised),
        summary: if centralised {
            "MADDPG (Lowe et al. 2017): deterministic actors, a critic per team over the global state and every agent's action; Gumbel-softmax for discrete parts"
        } else {
            "independent DDPG: MADDPG with critics over each agent's own observation and action"
        },
        supports: Supports::ALL,
        character_conditioned: false,
        family: "off-policy",
        centralised,
        default_config: || crate::config::to_value(&MaddpgConfig::default()),
        config_help: config::help,
        check_config: if centralised {
            |v| check_config(v, true)
        } else {
            |v| check_config(v, false)
        },
        new: if centralised {
            |s, setup| new_learner(s, setup, true)
        } else {
            |s, setup| new_learner(s, setup, false)
        },
        load_policy,
        upgrade_v1: None,
        recurrent: false,
    }
}

/// `maddpg`: centralised critics.
pub fn entry_maddpg() -> AlgoEntry {
    entry(true)
}

/// `iddpg`: independent critics.
pub fn entry_iddpg() -> AlgoEntry {
    entry(false)
}
