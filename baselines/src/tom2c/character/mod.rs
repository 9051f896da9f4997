//! ToM2C's character variant, for environments with characters and no targets (the driving
//! ring, the toy worlds, MPE scenarios other than simple_spread): the ToM net infers each sensed
//! agent's **character** from what it does, in the place of CN's goal inference, as the issue
//! asks and `docs/tom2c_reference.md` §8 plans.
//!
//! * **Agents and sensing**: one team of `n` agents with one observation length and one action
//!   space (all the learner drives; on the ring the 21 policy vehicles, the humans being part of
//!   the environment). Agent `i` senses the agents of `Env::visible_agents(i)` (the ring's
//!   leaders and followers within sensing range), the first `max_pairs` in agent order; a pair,
//!   a message and a belief exist only there (the authors' `comm_domain`, `model.py:762-763`).
//! * **ToM net** (`net.rs`): a GRU per sensed pair over `[o_j, a_j]` (what the MA-POMDP lets
//!   `i` see of `j`: `j`'s observation and its last action), a character head (regression onto
//!   the character, squared error against the society's true characters) and an
//!   action-estimation head (`j`'s action now), on their own optimiser.
//! * **Sender and messages** (`pass.rs`): the graph network and the hard Gumbel gate per sensed
//!   receiver, as on simple_spread; a message is the sender's estimate of the receiver's
//!   character, summed and counted at the receiver (CN's belief about the receiver's goal, the
//!   character in the goal's place). A learner here does not see its own character (baselines
//!   are retrained per society, `BASELINES.md`): a message tells it what its neighbours think it
//!   is.
//! * **Actor and critic**: the hybrid product head of MAPPO here (Gaussian means with a
//!   state-independent log-std, categorical logits) on `[o_i, reduce(f_i), mean and max of the
//!   beliefs over the sensed agents, msg_i, cnt_i]`, every step (no executor: there are no
//!   targets); the centralised attention critic over the `n` agents, one team value; the team
//!   reward the mean of the agents' rewards, each under its own character.
//! * **Updates** (`update.rs`): A2C on segments of `a2c_steps` steps, one update per segment
//!   index over the batch's whole episodes, and the ToM update every `tom_frozen` segments on
//!   those segments (the code's ratio of ToM to policy steps).

mod net;
mod pass;
mod policy;
mod rollout;
mod update;

pub use net::{CharNet, CharShape, CharTomStep};
pub use pass::{CharInputs, CharPass, NONE};
pub use policy::{gumbel, CharPolicy, StepBufs, StepRecord};
pub use rollout::{Collector, EpisodeData, Script};
pub use update::{policy_update, tom_loss, tom_update, CharTomStats};

use eftb_api::{Env, EnvError, EnvSpec};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::update::PolicyStats;
use super::Tom2cConfig;
use crate::adam::Adam;
use crate::learner::{Counters, EpisodeRecord, Learner, LearnerError, TrainContext};
use crate::policy::Policy;
use crate::runner::{run_episode, Characters, EpisodeOutcome};
use crate::team::ActionLayout;

/// The variant's name in a policy's `variant` field.
pub const VARIANT: &str = "character";

/// The shapes of `spec` for the character variant, or why it has none.
pub fn shape_of(
    spec: &EnvSpec,
    max_pairs: usize,
    agent_id: bool,
) -> Result<(CharShape, ActionLayout), String> {
    let a0 = spec.agents.first().ok_or("an environment with no agents")?;
    if a0.default_character.is_empty() {
        return Err("it has no character (and no targets): ToM2C infers either".into());
    }
    for a in &spec.agents {
        if a.observation.dim() != a0.observation.dim()
            || a.action != a0.action
            || a.default_character.len() != a0.default_character.len()
        {
            return Err(format!(
                "agents `{}` and `{}` differ in observation, action or character shape; the character variant shares one network across all agents",
                a0.name, a.name
            ));
        }
    }
    let action = ActionLayout::of(&a0.action);
    let n = spec.agents.len();
    let shape = CharShape {
        agents: n,
        obs: a0.observation.dim(),
        cont: action.cont_dim(),
        choices: action.n_choices(),
        character: a0.default_character.len(),
        pairs: max_pairs.min(n - 1),
        agent_id,
    };
    Ok((shape, action))
}

/// The learner's `train.csv` columns.
const EXTRA: [&str; 9] = [
    "entropy",
    "gamma",
    "send_rate",
    "grad_norm",
    "tom_char_loss",
    "tom_obs_loss",
    "tom_char_l1",
    "tom_char_l1_mean",
    "tom_grad_norm",
];

/// The learner.
pub struct Tom2cChar {
    /// The configuration (validated).
    pub config: Tom2cConfig,
    /// The network and what acting needs; what checkpoints save.
    pub policy: CharPolicy,
    opt_policy: Vec<Adam>,
    opt_tom: Vec<Adam>,
    /// The discount now (the curriculum moves it).
    pub gamma: f32,
    reward_stats: Vec<(f64, f64, f64)>,
    /// Where the agents' characters come from during training.
    pub characters: Characters,
    envs: Vec<Box<dyn Env>>,
    count: Counters,
    iterations: usize,
    decisions: usize,
    batch_limit: usize,
    pass: CharPass,
}

impl Tom2cChar {
    /// A learner for `spec`.
    pub fn build(
        spec: &EnvSpec,
        characters: Characters,
        config: Tom2cConfig,
        seed: u64,
    ) -> Result<Self, LearnerError> {
        config.validate()?;
        let (shape, action) =
            shape_of(spec, config.max_pairs, config.agent_id).map_err(|reason| {
                LearnerError::Unsupported {
                    algo: "tom2c".into(),
                    env: spec.id.clone(),
                    reason,
                }
            })?;
        let prop_hidden = config.prop_hidden_for(config.hidden + shape.character);
        let net = CharNet::new(
            shape,
            config.hidden,
            prop_hidden,
            config.pstep,
            crate::seed_for(seed, 0),
        );
        let mut policy = CharPolicy {
            algo: "tom2c".into(),
            variant: VARIANT.into(),
            net,
            action,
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
            reward_stats: vec![(0.0, 0.0, 0.0); config.n_envs],
            characters,
            envs: Vec::new(),
            count: Counters::default(),
            iterations: 0,
            decisions: 0,
            batch_limit: usize::MAX,
            pass: CharPass::default(),
            config,
        })
    }

    /// Collect one episode per environment copy (seeded as the target variant's
    /// [`super::Tom2c::collect`]: the same on any number of threads).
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
        let segment = self.config.a2c_steps;
        self.envs[..batch]
            .par_iter_mut()
            .enumerate()
            .map(|(k, e)| {
                let seed = eftb_api::seed::derive(ctx.seed, first + k as u64);
                let mut rng = ChaCha8Rng::seed_from_u64(crate::seed_for(seed, 0));
                let chars = ctx.characters.draw(e.spec(), &mut rng);
                let mut c = Collector::new(policy, rng, segment);
                let out = run_episode(e.as_mut(), seed, ctx.max_steps, &chars, &mut c)?;
                Ok((out, c.data))
            })
            .collect()
    }

    /// The policy updates and ToM updates of one batch (see `update.rs`): the mean statistics of
    /// each kind and the number of updates.
    fn update(
        &mut self,
        live: &[(&EpisodeData, Vec<f32>)],
    ) -> (Option<PolicyStats>, Option<CharTomStats>, usize) {
        let seg_len = self.config.a2c_steps;
        let segments = live
            .iter()
            .map(|(e, _)| e.steps.len().div_ceil(seg_len))
            .max()
            .unwrap_or(0);
        let (mut ps, mut np) = (PolicyStats::default(), 0usize);
        let (mut ts, mut nt) = (CharTomStats::default(), 0usize);
        let eps: Vec<&EpisodeData> = live.iter().map(|(e, _)| *e).collect();
        let frozen = self.config.tom_frozen;
        for seg in 0..segments {
            let nan = self.config.fault_nan_at_update == Some(self.count.updates);
            if let Some(s) = policy_update(
                &mut self.pass,
                &mut self.policy,
                &mut self.opt_policy,
                &self.config,
                live,
                seg,
                self.gamma,
                nan,
            ) {
                self.count.updates += 1;
                np += 1;
                ps.actor_loss += s.actor_loss;
                ps.value_loss += s.value_loss;
                ps.entropy += s.entropy;
                ps.grad_norm += s.grad_norm;
                if !s.actor_loss.is_finite() {
                    break;
                }
            }

            if (seg + 1) % frozen == 0 || seg + 1 == segments {
                let seg0 = seg / frozen * frozen;
                if let Some(s) = tom_update(
                    &mut self.policy,
                    &mut self.opt_tom,
                    &self.config,
                    &eps,
                    seg0,
                    seg + 1,
                ) {
                    self.count.updates += 1;
                    nt += 1;
                    ts.char_loss += s.char_loss;
                    ts.act_loss += s.act_loss;
                    ts.char_l1 += s.char_l1;
                    ts.char_l1_mean += s.char_l1_mean;
                    ts.grad_norm += s.grad_norm;
                }
            }
        }
        let pm = (np > 0).then(|| {
            let k = np as f32;
            PolicyStats {
                actor_loss: ps.actor_loss / k,
                value_loss: ps.value_loss / k,
                entropy: ps.entropy / k,
                grad_norm: ps.grad_norm / k,
            }
        });
        let tm = (nt > 0).then(|| {
            let k = nt as f32;
            CharTomStats {
                char_loss: ts.char_loss / k,
                act_loss: ts.act_loss / k,
                char_l1: ts.char_l1 / k,
                char_l1_mean: ts.char_l1_mean / k,
                grad_norm: ts.grad_norm / k,
            }
        });
        (pm, tm, np + nt)
    }
}

impl Learner for Tom2cChar {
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
            self.decisions += d.steps.len();
            for st in &d.steps {
                for (g, &j) in st.gates.iter().zip(&st.inputs.sensed) {
                    if j != NONE {
                        sent += *g as f64;
                        pairs += 1;
                    }
                }
            }
            normed.push(super::normalise(
                &mut self.reward_stats[slot],
                self.config.reward_norm,
                &d.rewards,
            ));
            data.push(d);
        }
        let live: Vec<(&EpisodeData, Vec<f32>)> = data
            .iter()
            .zip(normed)
            .filter(|(d, _)| !d.steps.is_empty())
            .collect();
        let (stats, tom, updates) = self.update(&live);
        drop(live);
        self.iterations += 1;
        self.gamma =
            super::advance_gamma(&self.config, self.gamma, self.decisions, self.iterations);
        for r in records.iter_mut() {
            r.extra = EXTRA.iter().map(|n| (n.to_string(), None)).collect();
        }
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
                    tom.map(|t| t.char_loss),
                    tom.map(|t| t.act_loss),
                    tom.map(|t| t.char_l1),
                    tom.map(|t| t.char_l1_mean),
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

#[cfg(test)]
mod tests;
