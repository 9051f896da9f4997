//! The one episode loop. Every command and learner steps environments through
//! [`run_episode`]: it resets with a seed, observes every agent, asks an [`EpisodeAgent`] for the
//! active agents' actions (finished agents get their null action), steps, hands each transition
//! back, and sums each agent's return under its own character and under its default character.
//!
//! Characters come from a [`Characters`] source: each agent's default character (the original
//! environment's reward), a draw per agent and episode from a character space (Algorithm 1), or
//! the fixed characters of an n-group society (the paper's diversity study, [`group_characters`];
//! both in `society.rs`, re-exported here).

use eftb_api::{reward, Action, Env, EnvError, EnvSpec};

pub use crate::society::{group_characters, Characters, Society};

/// What the agent sees before a step.
pub struct StepView<'a> {
    /// The environment before the step (for action masks).
    pub env: &'a dyn Env,
    /// Steps taken in this episode so far.
    pub step: usize,
    /// Every agent's observation now (rows of each agent's own length).
    pub obs: &'a [Vec<f32>],
    /// The global state now (empty unless [`EpisodeAgent::wants_global_state`]).
    pub state: &'a [f32],
    /// Which agents still act (not terminated or truncated).
    pub active: &'a [bool],
    /// Each agent's character for this episode, in agent order.
    pub characters: &'a [Vec<f32>],
}

/// One step's transitions, after the step.
pub struct TransitionView<'a> {
    /// The environment after the step (rewards, status, visibility).
    pub env: &'a dyn Env,
    /// Steps taken in this episode, this one included.
    pub step: usize,
    /// Every agent's observation before the step.
    pub obs: &'a [Vec<f32>],
    /// The actions taken on this step, one per agent.
    pub actions: &'a [Action],
    /// Every agent's observation after the step.
    pub next_obs: &'a [Vec<f32>],
    /// Global state before and after (empty unless requested).
    pub state: &'a [f32],
    /// The global state after the step (empty unless requested).
    pub next_state: &'a [f32],
    /// Which agents acted on this step.
    pub active: &'a [bool],
    /// Each agent's character for this episode.
    pub characters: &'a [Vec<f32>],
    /// Each agent's reward under its own character on this step (0 for agents that did not act).
    pub rewards: &'a [f32],
    /// Whether the episode ended with this step (every agent done, or the step cap reached).
    pub last: bool,
}

impl TransitionView<'_> {
    /// Whether agent `i` was terminated by the task on this step (no bootstrap).
    pub fn terminated(&self, i: usize) -> bool {
        self.env.status(i).terminated
    }

    /// Whether agent `i`'s trajectory stops here for any reason (terminated, truncated, or
    /// the step cap): the end of its part of the episode.
    pub fn done(&self, i: usize) -> bool {
        self.last || self.env.status(i).done()
    }
}

/// The learner's (or evaluator's) side of the loop.
pub trait EpisodeAgent {
    /// Whether the views should carry the global state.
    fn wants_global_state(&self) -> bool {
        false
    }

    /// Fill `actions[i]` for every active agent `i` (the others hold their null action; leave
    /// them).
    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError>;

    /// Called after every step with its transitions.
    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        let _ = view;
        Ok(())
    }

    /// Whether to end the episode before the next step (e.g. enough has been observed).
    fn wants_stop(&self) -> bool {
        false
    }

    /// Step the environment (`step_env`) and, beside it, any work this agent deferred from its
    /// last [`EpisodeAgent::transition`] (a learner's updates: they then run beside the next
    /// step's physics, on a second core where there is one). The default defers nothing.
    fn step_beside(
        &mut self,
        step_env: &mut (dyn FnMut() -> Result<(), EnvError> + Send),
    ) -> Result<(), EnvError> {
        step_env()
    }

    /// Finish deferred work at the end of the episode, after its last transition.
    fn finish(&mut self) -> Result<(), EnvError> {
        Ok(())
    }
}

/// What one episode produced.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeOutcome {
    /// The seed the environment was reset with.
    pub seed: u64,
    /// Steps taken (at most the episode's `max_steps`).
    pub steps: usize,
    /// Each agent's return under its own character (the sum over the steps it acted).
    pub returns: Vec<f32>,
    /// Each agent's return under its default character (the original environment's reward).
    pub default_returns: Vec<f32>,
    /// The backend's episode metrics at the end.
    pub metrics: Vec<(String, f64)>,
}

impl EpisodeOutcome {
    /// Mean over agents of [`EpisodeOutcome::returns`].
    pub fn mean_return(&self) -> f32 {
        self.returns.iter().sum::<f32>() / self.returns.len().max(1) as f32
    }

    /// Mean over agents of [`EpisodeOutcome::default_returns`].
    pub fn mean_default_return(&self) -> f32 {
        self.default_returns.iter().sum::<f32>() / self.default_returns.len().max(1) as f32
    }
}

/// A non-finite observation value stops the episode, naming the step, the agent and the index
/// (a policy fed NaN would act NaN, and a learner would learn from it silently).
fn check_observation(step: usize, agent: usize, obs: &[f32]) -> Result<(), EnvError> {
    match obs.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) => Err(EnvError::NonFiniteOutput {
            step,
            agent,
            quantity: format!("observation[{k}] from the environment"),
            value: obs[k],
        }),
    }
}

/// A non-finite action of an active agent (a policy that output NaN) stops the episode before
/// the environment sees it, naming the step and the agent.
fn check_actions(step: usize, active: &[bool], actions: &[Action]) -> Result<(), EnvError> {
    for (agent, a) in actions.iter().enumerate() {
        if !active.get(agent).copied().unwrap_or(false) {
            continue;
        }
        if let Some(k) = a.continuous.iter().position(|v| !v.is_finite()) {
            return Err(EnvError::NonFiniteOutput {
                step,
                agent,
                quantity: format!("action[{k}] from the policy"),
                value: a.continuous[k],
            });
        }
    }
    Ok(())
}

/// A non-finite reward component or fixed reward stops the episode, named as above.
fn check_rewards(
    spec: &EnvSpec,
    step: usize,
    agent: usize,
    comps: &[f32],
    fixed: f32,
) -> Result<(), EnvError> {
    if let Some(k) = comps.iter().position(|v| !v.is_finite()) {
        return Err(EnvError::NonFiniteOutput {
            step,
            agent,
            quantity: format!(
                "reward component '{}'",
                spec.reward_components.get(k).map_or("?", String::as_str)
            ),
            value: comps[k],
        });
    }
    if !fixed.is_finite() {
        return Err(EnvError::NonFiniteOutput {
            step,
            agent,
            quantity: "fixed reward".into(),
            value: fixed,
        });
    }
    Ok(())
}

/// Run one episode of at most `max_steps` steps on `env`, reset with `seed`, with the given
/// per-agent characters. A non-finite observation or reward from the environment ends it with
/// [`EnvError::NonFiniteOutput`].
pub fn run_episode(
    env: &mut dyn Env,
    seed: u64,
    max_steps: usize,
    characters: &[Vec<f32>],
    agent: &mut dyn EpisodeAgent,
) -> Result<EpisodeOutcome, EnvError> {
    env.reset(seed)?;
    let spec = env.spec().clone();
    let n = spec.n_agents();
    if characters.len() != n {
        return Err(EnvError::InvalidParameter {
            name: "characters".into(),
            value: format!("{} characters", characters.len()),
            allowed: format!("one per agent ({n})"),
        });
    }
    let k = spec.n_components();
    if let Some((i, c)) = characters.iter().enumerate().find(|(_, c)| c.len() != k) {
        return Err(EnvError::InvalidParameter {
            name: format!("character of agent {i}"),
            value: format!("{c:?}"),
            allowed: format!(
                "{k} values, one per reward component ({})",
                spec.reward_components.join(", ")
            ),
        });
    }
    let want_state = agent.wants_global_state();
    let sd = if want_state { spec.state_dim() } else { 0 };
    let mut obs: Vec<Vec<f32>> = spec
        .agents
        .iter()
        .map(|a| vec![0.0; a.observation.dim()])
        .collect();
    let mut next = obs.clone();
    let mut state = vec![0.0; sd];
    let mut next_state = vec![0.0; sd];
    for (i, o) in obs.iter_mut().enumerate() {
        env.observe(i, o);
        check_observation(0, i, o)?;
    }
    if want_state {
        env.global_state(&mut state);
    }
    let mut returns = vec![0.0f32; n];
    let mut default_returns = vec![0.0f32; n];
    let mut rewards = vec![0.0f32; n];
    let mut active = vec![false; n];
    let mut actions: Vec<Action> = (0..n).map(|i| env.null_action(i)).collect();
    let mut steps = 0;
    while !env.is_finished() && steps < max_steps && !agent.wants_stop() {
        for (i, a) in active.iter_mut().enumerate() {
            *a = !env.status(i).done();
        }
        for (i, a) in actions.iter_mut().enumerate() {
            if !active[i] {
                *a = env.null_action(i);
            }
        }
        agent.act(
            &StepView {
                env: &*env,
                step: steps,
                obs: &obs,
                state: &state,
                active: &active,
                characters,
            },
            &mut actions,
        )?;
        check_actions(steps, &active, &actions)?;
        {
            let env = &mut *env;
            let actions = &actions;
            agent.step_beside(&mut || env.step(actions))?;
        }
        steps += 1;
        for i in 0..n {
            env.observe(i, &mut next[i]);
            check_observation(steps, i, &next[i])?;
            rewards[i] = 0.0;
            if active[i] {
                let comps = env.reward_components(i);
                let fixed = env.fixed_reward(i);
                check_rewards(&spec, steps, i, comps, fixed)?;
                rewards[i] = reward(&characters[i], comps, fixed);
                returns[i] += rewards[i];
                default_returns[i] += reward(&spec.agents[i].default_character, comps, fixed);
            }
        }
        if want_state {
            env.global_state(&mut next_state);
        }
        let last = env.is_finished() || steps >= max_steps;
        agent.transition(&TransitionView {
            env: &*env,
            step: steps,
            obs: &obs,
            actions: &actions,
            next_obs: &next,
            state: &state,
            next_state: &next_state,
            active: &active,
            characters,
            rewards: &rewards,
            last,
        })?;
        std::mem::swap(&mut obs, &mut next);
        std::mem::swap(&mut state, &mut next_state);
    }
    agent.finish()?;
    Ok(EpisodeOutcome {
        seed,
        steps,
        returns,
        default_returns,
        metrics: env.episode_metrics(),
    })
}

/// An [`EpisodeAgent`] from a closure that picks the active agents' actions.
pub struct ActWith<F>(pub F);

impl<F> EpisodeAgent for ActWith<F>
where
    F: FnMut(&StepView, &mut [Action]) -> Result<(), EnvError>,
{
    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        (self.0)(view, actions)
    }
}

/// The hook of [`Hooked`]: called with the environment after the reset and after every step.
pub type OnState<'a> = &'a mut dyn FnMut(&dyn Env) -> Result<(), EnvError>;

/// An agent that acts as `inner` and calls `on_state` with the environment after the reset
/// (before the first action) and after every step (after `inner` has seen the transition): to
/// draw or record an episode without changing it.
pub struct Hooked<'a, A> {
    /// The agent that acts.
    pub inner: A,
    on_state: OnState<'a>,
}

impl<'a, A> Hooked<'a, A> {
    /// `inner`, with `on_state` called on every state of the episode.
    pub fn new(inner: A, on_state: OnState<'a>) -> Self {
        Self { inner, on_state }
    }
}

impl<A: EpisodeAgent> EpisodeAgent for Hooked<'_, A> {
    fn wants_global_state(&self) -> bool {
        self.inner.wants_global_state()
    }

    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        if view.step == 0 {
            (self.on_state)(view.env)?;
        }
        self.inner.act(view, actions)
    }

    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        self.inner.transition(view)?;
        (self.on_state)(view.env)
    }

    fn wants_stop(&self) -> bool {
        self.inner.wants_stop()
    }

    fn step_beside(
        &mut self,
        step_env: &mut (dyn FnMut() -> Result<(), EnvError> + Send),
    ) -> Result<(), EnvError> {
        self.inner.step_beside(step_env)
    }

    fn finish(&mut self) -> Result<(), EnvError> {
        self.inner.finish()
    }
}

/// Deterministic actions of `policy` for every active agent, each with its own character,
/// among the choices the environment's action mask allows ([`crate::Policy::act_masked`]).
/// A recurrent policy's hidden states are carried from step to step and reset to zero at each
/// episode's first step ([`crate::policy::Memory`]); a memoryless policy's are empty.
pub struct PolicyAgent<'a> {
    /// The policy that acts (deterministically, without exploration).
    pub policy: &'a dyn crate::policy::Policy,
    /// Its reusable acting buffers.
    pub scratch: crate::policy::Scratch,
    /// Every agent's hidden state (empty for a memoryless policy).
    pub memory: crate::policy::Memory,
    mask: Vec<bool>,
}

impl<'a> PolicyAgent<'a> {
    /// An agent acting with `policy`, its buffers empty and its hidden states zero.
    pub fn new(policy: &'a dyn crate::policy::Policy) -> Self {
        Self {
            policy,
            scratch: Default::default(),
            memory: crate::policy::Memory::for_policy(policy),
            mask: Vec::new(),
        }
    }
}

impl EpisodeAgent for PolicyAgent<'_> {
    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        if view.step == 0 {
            self.memory.reset_all();
        }
        if self.policy.acts_jointly() {
            self.policy.act_joint(
                view.env,
                view.obs,
                view.characters,
                view.active,
                &mut self.memory,
                None,
                &mut self.scratch,
                actions,
            );
            return Ok(());
        }
        let spec = view.env.spec();
        for (i, a) in actions.iter_mut().enumerate() {
            if !view.active[i] {
                continue;
            }
            let hidden = self.memory.agent_mut(i);
            *a = match spec.agents[i].action.discrete {
                Some(d) => {
                    self.mask.clear();
                    self.mask.resize(d.n as usize, true);
                    view.env.action_mask(i, &mut self.mask);
                    self.policy.act_masked_with_hidden(
                        i,
                        &view.obs[i],
                        &view.characters[i],
                        &self.mask,
                        hidden,
                        &mut self.scratch,
                    )
                }
                None => self.policy.act_with_hidden(
                    i,
                    &view.obs[i],
                    &view.characters[i],
                    hidden,
                    None,
                    &mut self.scratch,
                ),
            };
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;

    use eftb_api::toy::LineWorld;
    use eftb_api::Env;

    use super::*;
    use crate::policy::{Policy, Scratch};

    /// A recurrent policy whose one-value hidden state counts its steps; it logs the state it
    /// was handed, by agent.
    struct Counting {
        n: usize,
        seen: Mutex<Vec<(usize, f32)>>,
    }

    impl Policy for Counting {
        fn algo(&self) -> &str {
            "counting"
        }
        fn n_agents(&self) -> usize {
            self.n
        }
        fn obs_dim(&self, _agent: usize) -> usize {
            2
        }
        fn hidden_dim(&self, _agent: usize) -> usize {
            1
        }
        fn act(
            &self,
            agent: usize,
            obs: &[f32],
            character: &[f32],
            explore: Option<&mut dyn rand::RngCore>,
            scratch: &mut Scratch,
        ) -> Action {
            let mut h = [0.0];
            self.act_with_hidden(agent, obs, character, &mut h, explore, scratch)
        }
        fn act_with_hidden(
            &self,
            agent: usize,
            _obs: &[f32],
            _character: &[f32],
            hidden: &mut [f32],
            _explore: Option<&mut dyn rand::RngCore>,
            _scratch: &mut Scratch,
        ) -> Action {
            self.seen.lock().unwrap().push((agent, hidden[0]));
            hidden[0] += 1.0;
            Action::new(vec![0.0], Some(0))
        }
        fn to_json(&self) -> serde_json::Value {
            serde_json::Value::Null
        }
    }

    #[test]
    fn the_runner_carries_hidden_states_and_resets_them_at_each_episode_start() {
        let policy = Counting {
            n: 2,
            seen: Mutex::new(Vec::new()),
        };
        let mut env = LineWorld::new(2, 5);
        let chars = vec![env.spec().agents[0].default_character.clone(); 2];
        let mut agent = PolicyAgent::new(&policy);
        for seed in 0..2 {
            run_episode(&mut env, seed, 4, &chars, &mut agent).unwrap();
        }
        let seen = policy.seen.lock().unwrap();
        for a in 0..2 {
            let states: Vec<f32> = seen.iter().filter(|s| s.0 == a).map(|s| s.1).collect();
            assert_eq!(
                states,
                [0.0, 1.0, 2.0, 3.0, 0.0, 1.0, 2.0, 3.0],
                "agent {a}"
            );
        }
        assert_eq!(agent.memory.agent(1), &[4.0]);
    }
}
