//! ToM2C (Wang et al. 2022, "ToM2C: Target-oriented Multi-agent Communication and Cooperation
//! with Theory of Mind", ICLR), on the learner seam; facts from the authors' code
//! (`UnrealTracking/ToM2C` at `a0bdb5c`, digested with file and line in
//! `docs/tom2c_reference.md`), the code written here.
//!
//! Each agent perceives its targets (`net.rs`), infers with its **ToM net** which target each
//! other agent goes to (a GRU over what it sees of that agent, a goal head and an
//! observation-estimation head, trained by their own supervised loss), decides **whom to send
//! to** with a graph network and a hard Gumbel-softmax gate per receiver, sends each chosen
//! receiver its belief about the receiver's goal for the target it covers itself, and picks
//! **one target** with a per-target actor that reads its own features, the others' positions,
//! its strongest belief per target and the messages it received (`pass.rs`); a scripted
//! executor moves it toward the target for `keep` steps (`targets.rs`). A centralised
//! attention critic gives one team value; A2C trains the policy side, the ToM loss the ToM
//! side, every `tom_frozen` iterations (`update.rs`).
//!
//! # How each environment is mapped
//!
//! * **`mpe/simple_spread`** (and mpe2's own through the bridge, `pz/mpe2.simple_spread_v3`),
//!   discrete actions: the targets are the landmarks, as the authors' cooperative navigation
//!   (CN, their `CN.py`; its observation holds simple_spread's entries). A decision picks a
//!   landmark; the executor moves along the axis of the larger distance, standing still within
//!   0.05 (`environment.py:38-78`), for `keep = 5` of the episode's 25 steps (theirs: 10 of 100).
//!   The team reward is the mean of the agents' rewards (each under its training character; the
//!   authors' CN reward is one global value, `CN.py:95-112`).
//! * **Pair inputs of the ToM net**: the authors feed `[pos_j - pos_i, vel_j]` (`model.py:
//!   813-820`), and `vel_j` is not in agent `i`'s observation there (privileged). Here the second
//!   half is what `i` can see: `j`'s displacement since `i`'s last decision, the change of `j`'s
//!   relative position plus `i`'s own displacement (simple_spread observes both positions;
//!   zero at the first decision).
//! * **Sensing range**: a pair, a message and a belief exist only where `j` is among
//!   `Env::visible_agents(i)` (the authors' `comm_domain`, `model.py:762-763`); on
//!   simple_spread every agent senses every other, as in CN (`CN.py:126`). An agent acting alone
//!   (`Policy::act_with_hidden`, no society around it) receives no messages and senses all.
//! * **Other backends** (the driving ring, the toy worlds, the other MPE scenarios, the Python
//!   ones): no targets, so the ToM net infers the sensed agents' **characters** instead, in
//!   [`character`] (its module docs give the mapping). An environment with neither targets nor
//!   characters is refused naming both reasons.
//!
//! # Where this follows the code, and where it departs
//!
//! The network, losses, optimisers (`SharedAdam`: AMSGrad, eps 1e-3, `shared_optim.py`), the
//! two parameter groups and their clips, the reward normalisation and the gamma curriculum are
//! the code's. Departures, each a fix of a quirk `docs/tom2c_reference.md` §6 lists: the ToM
//! hidden state is carried in the policy update (the code's typo `hToM = hn_ToM` resets it,
//! `train.py:200`; here the update reads the acting-time beliefs, which the carried state
//! made); the Gumbel noise of acting time is reused to recompute the log-probabilities (the
//! code re-samples, `train.py:192-207`); the ToM labels are the recorded targets (the code
//! draws fresh ones, `train.py:94-99`). The unused self GRU of CN (`model.py:788-807`) is left
//! out. Communication reduction (`--train-comm`, a separate supervised phase after training,
//! `train.py:271-382`) and the disabled sparsity prior (`train.py:254`) are not built.

pub mod character;
mod config;
mod net;
mod norm_gru;
mod pass;
mod policy;
mod propnet;
mod rollout;
mod targets;
mod update;

pub use config::Tom2cConfig;
pub use net::{Perception, Tom2cNet, TomStep, PAIR_INPUT};
pub use pass::{straight_through, PolicyPass, StepInputs};
pub use policy::{DecideBufs, Decision, Tom2cPolicy};
pub use propnet::{PropCache, PropNet};
pub use rollout::{Collector, EpisodeData};
pub use targets::{TargetLayout, ARRIVED, MAPPED};
pub use update::{policy_update, step_group, tom_loss, tom_update, PolicyStats, TomStats};

use std::collections::VecDeque;

use eftb_api::{Env, EnvError, EnvSpec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::Value;

use crate::adam::Adam;
use crate::learner::{
    AlgoEntry, Counters, EpisodeRecord, Learner, LearnerError, LearnerSetup, Supports, TrainContext,
};
use crate::policy::Policy;
use crate::runner::{run_episode, Characters, EpisodeOutcome};

/// The learner.
pub struct Tom2c {
    /// The configuration (validated).
    pub config: Tom2cConfig,
    /// The network and what acting needs; what checkpoints save.
    pub policy: Tom2cPolicy,
    opt_policy: Vec<Adam>,
    opt_tom: Vec<Adam>,
    /// The discount now (the curriculum moves it).
    pub gamma: f32,
    history: VecDeque<Vec<EpisodeData>>,
    /// Running reward statistics per environment copy (count, mean, M2: Welford).
    reward_stats: Vec<(f64, f64, f64)>,
    /// Where the agents' characters come from during training.
    pub characters: Characters,
    envs: Vec<Box<dyn Env>>,
    count: Counters,
    iterations: usize,
    decisions: usize,
    batch_limit: usize,
    pass: PolicyPass,
}

const EXTRA: [&str; 8] = [
    "entropy",
    "gamma",
    "send_rate",
    "grad_norm",
    "tom_goal_loss",
    "tom_obs_loss",
    "tom_accuracy",
    "tom_grad_norm",
];

impl Tom2c {
    /// A learner for `spec`.
    pub fn build(
        spec: &EnvSpec,
        characters: Characters,
        config: Tom2cConfig,
        seed: u64,
    ) -> Result<Self, LearnerError> {
        config.validate()?;
        let layout = TargetLayout::of(spec)?;
        let net = Tom2cNet::new(
            layout.agents,
            layout.targets,
            config.hidden,
            config.prop_hidden_for(2 * config.hidden),
            config.pstep,
            crate::seed_for(seed, 0),
        );
        let mut policy = Tom2cPolicy {
            algo: "tom2c".into(),
            net,
            layout,
            keep: config.keep,
            gumbel_tau: config.gumbel_tau,
        };
        let opt_policy = policy
            .net
            .policy_params_mut()
            .iter()
            .map(|p| Adam::amsgrad(p.len(), config.lr, config.adam_eps))
            .collect();
        let opt_tom = policy
            .net
            .tom_params_mut()
            .iter()
            .map(|p| Adam::amsgrad(p.len(), config.tom_lr, config.adam_eps))
            .collect();
        Ok(Self {
            gamma: config.gamma,
            policy,
            opt_policy,
            opt_tom,
            history: VecDeque::new(),
            reward_stats: vec![(0.0, 0.0, 0.0); config.n_envs],
            characters,
            envs: Vec::new(),
            count: Counters::default(),
            iterations: 0,
            decisions: 0,
            batch_limit: usize::MAX,
            pass: PolicyPass::default(),
            config,
        })
    }

    /// Collect one episode per environment copy from episode `self.count.episodes` on: copy
    /// `k`'s episode `e` is reset with `seed::derive(ctx.seed, e)` and samples from its own
    /// stream derived from that seed, so a run is the same on any number of threads.
    pub fn collect(
        &mut self,
        env: &dyn Env,
        ctx: &TrainContext,
    ) -> Result<Vec<(EpisodeOutcome, EpisodeData)>, EnvError> {
        if self.envs.len() != self.config.n_envs {
            self.envs = (0..self.config.n_envs).map(|_| env.fork()).collect();
        }
        let policy = &self.policy;
        let first = self.count.episodes as u64;
        let batch = self.config.n_envs.min(self.batch_limit);
        self.envs[..batch]
            .par_iter_mut()
            .enumerate()
            .map(|(k, e)| {
                let seed = eftb_api::seed::derive(ctx.seed, first + k as u64);
                let mut rng = ChaCha8Rng::seed_from_u64(crate::seed_for(seed, 0));
                let chars = ctx.characters.draw(e.spec(), &mut rng);
                let mut c = Collector::new(policy, rng);
                let out = run_episode(e.as_mut(), seed, ctx.max_steps, &chars, &mut c)?;
                Ok((out, c.data))
            })
            .collect()
    }

    /// One ToM update (the learner's own, on its ToM optimisers) on `episodes`.
    pub fn tom_update_on(&mut self, episodes: &[&EpisodeData]) -> TomStats {
        tom_update(
            &mut self.policy.net,
            &mut self.opt_tom,
            &self.config,
            episodes,
        )
    }
}

/// `rewards` standardised by a copy's running statistics `st` (count, mean, M2: Welford; each
/// reward joins them before it is standardised, `player_util.py:106-107, 200-213`); unchanged
/// with `on` false.
pub fn normalise(st: &mut (f64, f64, f64), on: bool, rewards: &[f32]) -> Vec<f32> {
    if !on {
        return rewards.to_vec();
    }
    rewards
        .iter()
        .map(|&r| {
            let r64 = r as f64;
            st.0 += 1.0;
            let d = r64 - st.1;
            st.1 += d / st.0;
            st.2 += d * (r64 - st.1);
            let std = if st.0 > 1.0 {
                (st.2 / (st.0 - 1.0)).sqrt()
            } else {
                0.0
            };
            ((r64 - st.1) / (std + 1e-8)) as f32
        })
        .collect()
}

/// The discount after an iteration on the code's curriculum (`train.py:515-529`), from
/// `gamma` after `decisions` decisions over all copies and `iterations` iterations.
pub fn advance_gamma(c: &Tom2cConfig, gamma: f32, decisions: usize, iterations: usize) -> f32 {
    let start = c.start_eps * 20 * c.n_envs;
    if c.gamma_rate > 0.0
        && decisions >= start
        && iterations.is_multiple_of(c.tom_frozen)
        && gamma < c.gamma_final
    {
        let rate = if gamma <= 0.4 {
            c.gamma_rate
        } else {
            c.gamma_rate / 2.0
        };
        (gamma * (1.0 + rate)).min(c.gamma_final)
    } else {
        gamma
    }
}

impl Learner for Tom2c {
    fn algo(&self) -> &str {
        "tom2c"
    }

    fn extra_columns(&self) -> Vec<String> {
        EXTRA.iter().map(|s| s.to_string()).collect()
    }

    fn limit_next_iteration(&mut self, episodes: usize) {
        self.batch_limit = episodes.max(1);
    }

    fn train_iteration(
        &mut self,
        env: &mut dyn Env,
        ctx: &TrainContext,
    ) -> Result<Vec<EpisodeRecord>, LearnerError> {
        let batch = self.collect(&*env, ctx)?;
        let mut records = Vec::with_capacity(batch.len());
        let mut data = Vec::with_capacity(batch.len());
        let mut normed = Vec::with_capacity(batch.len());
        let (mut sent, mut pairs) = (0.0f64, 0usize);
        for (slot, (out, d)) in batch.into_iter().enumerate() {
            self.count.env_steps += out.steps;
            records.push(EpisodeRecord::from_outcome(
                self.count.episodes,
                self.count.env_steps,
                &out,
            ));
            self.count.episodes += 1;
            self.decisions += d.decisions.len();
            for dec in &d.decisions {
                for (g, &v) in dec.gates.iter().zip(&dec.inputs.visible) {
                    if v {
                        sent += *g as f64;
                        pairs += 1;
                    }
                }
            }
            normed.push(normalise(
                &mut self.reward_stats[slot],
                self.config.reward_norm,
                &d.rewards,
            ));
            data.push(d);
        }
        let live: Vec<(&EpisodeData, Vec<f32>)> = data
            .iter()
            .zip(normed)
            .filter(|(d, _)| !d.decisions.is_empty())
            .collect();
        let nan = self.config.fault_nan_at_update == Some(self.count.updates);
        let stats = (!live.is_empty()).then(|| {
            policy_update(
                &mut self.pass,
                &mut self.policy.net,
                &mut self.opt_policy,
                &self.config,
                &live,
                self.gamma,
                nan,
            )
        });
        drop(live);
        let mut updates = usize::from(stats.is_some());
        self.iterations += 1;
        self.history.push_back(data);
        while self.history.len() > self.config.tom_frozen {
            self.history.pop_front();
        }
        let mut tom = None;
        if self.iterations.is_multiple_of(self.config.tom_frozen) {
            let history = std::mem::take(&mut self.history);
            let eps: Vec<&EpisodeData> = history.iter().flatten().collect();
            if !eps.is_empty() {
                tom = Some(self.tom_update_on(&eps));
                updates += 1;
            }
        }
        self.gamma = advance_gamma(&self.config, self.gamma, self.decisions, self.iterations);
        self.count.updates += updates;
        for r in records.iter_mut() {
            r.extra = EXTRA.iter().map(|n| (n.to_string(), None)).collect();
        }
        // The batch's updates happen after its last episode: that row carries them.
        if let Some(r) = records.last_mut() {
            r.actor_loss = stats.map(|s| s.actor_loss);
            r.critic_loss = stats.map(|s| s.value_loss);
            r.updates = updates;
            r.extra = EXTRA
                .iter()
                .zip([
                    stats.map(|s| s.entropy),
                    Some(self.gamma),
                    (pairs > 0).then(|| (sent / pairs as f64) as f32),
                    stats.map(|s| s.grad_norm),
                    tom.map(|t| t.goal_loss),
                    tom.map(|t| t.obs_loss),
                    tom.map(|t| t.accuracy),
                    tom.map(|t| t.grad_norm),
                ])
                .map(|(n, v)| (n.to_string(), v))
                .collect();
        }
        Ok(records)
    }

    fn policy(&self) -> Box<dyn Policy> {
        Box::new(self.policy.clone())
    }

    fn counters(&self) -> Counters {
        self.count
    }
}

fn check_config(v: &Value) -> Result<Value, LearnerError> {
    let c: Tom2cConfig = crate::config::parse("tom2c", v)?;
    c.validate()?;
    Ok(crate::config::to_value(&c))
}

fn new_learner(spec: &EnvSpec, setup: &LearnerSetup) -> Result<Box<dyn Learner>, LearnerError> {
    let config: Tom2cConfig = crate::config::parse("tom2c", &setup.config)?;
    if !MAPPED.contains(&spec.id.as_str()) {
        // No targets: the character variant, where the environment has characters.
        let targets = TargetLayout::of(spec).expect_err("not mapped");
        return match character::shape_of(spec, config.max_pairs, config.agent_id) {
            Ok(_) => Ok(Box::new(character::Tom2cChar::build(
                spec,
                setup.characters.clone(),
                config,
                setup.seed,
            )?)),
            Err(why) => Err(LearnerError::Unsupported {
                algo: "tom2c".into(),
                env: spec.id.clone(),
                reason: format!("{targets}; and for the character variant: {why}"),
            }),
        };
    }
    Ok(Box::new(Tom2c::build(
        spec,
        setup.characters.clone(),
        config,
        setup.seed,
    )?))
}

fn load_policy(v: &Value) -> Result<Box<dyn Policy>, LearnerError> {
    if v.get("variant").and_then(Value::as_str) == Some(character::VARIANT) {
        let p: character::CharPolicy = serde_json::from_value(v.clone())
            .map_err(|e| LearnerError::Checkpoint(format!("ToM2C policy: {e}")))?;
        p.net
            .validate()
            .map_err(|e| LearnerError::Checkpoint(format!("ToM2C policy: {e}")))?;
        if p.gumbel_tau.is_nan() || p.gumbel_tau <= 0.0 {
            return Err(LearnerError::Checkpoint(
                "ToM2C policy: gumbel_tau out of range".into(),
            ));
        }
        return Ok(Box::new(p));
    }
    let p: Tom2cPolicy = serde_json::from_value(v.clone())
        .map_err(|e| LearnerError::Checkpoint(format!("ToM2C policy: {e}")))?;
    p.net
        .validate()
        .map_err(|e| LearnerError::Checkpoint(format!("ToM2C policy: {e}")))?;
    if p.keep == 0
        || p.gumbel_tau.is_nan()
        || p.gumbel_tau <= 0.0
        || p.layout.agents != p.net.agents
    {
        return Err(LearnerError::Checkpoint(
            "ToM2C policy: keep, gumbel_tau or the target layout out of range".into(),
        ));
    }
    Ok(Box::new(p))
}

/// `tom2c`: ToM net over the others' behaviour, Gumbel-gated messages, per-target actor.
pub fn entry() -> AlgoEntry {
    AlgoEntry {
        name: "tom2c",
        summary: "ToM2C (Wang et al. 2022): target perception + attention, ToM GRU inferring each sensed agent's target (goal and observation-estimation heads, own loss), graph-network sender with hard Gumbel gates per receiver, messages = beliefs about the receiver's goal, per-target actor + scripted executor, centralised attention critic, A2C; defaults: UnrealTracking/ToM2C README CN run. Mapped environments: mpe/simple_spread and pz/mpe2.simple_spread_v3 with discrete actions (targets = landmarks as the authors' CN; a decision picks one, the executor moves toward it for `keep` steps; ToM pair input = the other's relative position and displacement as observed); messages and beliefs only toward agents in Env::visible_agents (all, on simple_spread). Every other environment with characters (driving/ring and its variants, toy worlds, other MPE scenarios, the Python backends): the character variant (ToM GRU per sensed pair over [o_j, a_j], character head regressed on the society's true characters + action-estimation head; message = the sender's estimate of the receiver's character, summed and counted; hybrid Gaussian x categorical actor every step on [o, reduce(f), mean/max of the beliefs, msg, cnt]; A2C on a2c_steps segments; ToM update every tom_frozen segments; sensing = Env::visible_agents, at most max_pairs per agent: the ring's leaders and followers within sensing range). An environment with neither targets nor characters is refused",
        supports: Supports {
            continuous: true,
            discrete: true,
            hybrid: true,
        },
        character_conditioned: false,
        family: "on-policy",
        centralised: true,
        default_config: || crate::config::to_value(&Tom2cConfig::default()),
        config_help: config::help,
        check_config,
        new: new_learner,
        load_policy,
        upgrade_v1: None,
        recurrent: true,
    }
}

#[cfg(test)]
mod tests;
