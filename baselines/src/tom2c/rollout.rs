//! Collecting ToM2C's episodes: [`Collector`] is the [`EpisodeAgent`] of one environment copy.
//! Every `keep` steps the society decides together (ToM step, gates sampled from the Gumbel
//! noise, targets sampled from the policies); each decision's inputs, beliefs, noise and
//! targets are kept for the updates, with its reward: the team's reward (the mean over agents
//! of each agent's reward under its training character) averaged over the decision's steps,
//! as the authors' wrapper averages its low-level rewards (`environment.py:72-77`).

use eftb_api::{Action, EnvError};
use rand_chacha::ChaCha8Rng;

use super::policy::{DecideBufs, Decision, Tom2cPolicy};
use crate::runner::{EpisodeAgent, StepView, TransitionView};

/// One episode's decisions and their rewards.
#[derive(Clone, Debug, Default)]
pub struct EpisodeData {
    /// The society's decisions, in order (rows: the agents).
    pub decisions: Vec<Decision>,
    /// The team reward of each decision (raw).
    pub rewards: Vec<f32>,
}

/// The rollout side of one environment copy.
pub struct Collector<'a> {
    policy: &'a Tom2cPolicy,
    rng: ChaCha8Rng,
    states: Vec<Vec<f32>>,
    bufs: DecideBufs,
    visible: Vec<bool>,
    acc: (f32, usize),
    /// What the episode produced.
    pub data: EpisodeData,
}

impl<'a> Collector<'a> {
    /// A collector acting with `policy`, sampling from `rng`.
    pub fn new(policy: &'a Tom2cPolicy, rng: ChaCha8Rng) -> Self {
        let n = policy.agents();
        Self {
            policy,
            rng,
            states: vec![vec![0.0; policy.state_len()]; n],
            bufs: DecideBufs::default(),
            visible: Vec::new(),
            acc: (0.0, 0),
            data: EpisodeData::default(),
        }
    }

    fn close_decision(&mut self) {
        if self.data.rewards.len() < self.data.decisions.len() {
            let (s, k) = self.acc;
            self.data
                .rewards
                .push(if k > 0 { s / k as f32 } else { 0.0 });
        }
        self.acc = (0.0, 0);
    }
}

impl EpisodeAgent for Collector<'_> {
    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        let n = self.policy.agents();
        if view.step == 0 {
            for s in self.states.iter_mut() {
                s.fill(0.0);
            }
        }
        if self.policy.decides_now(&self.states[0]) {
            self.close_decision();
            self.policy.sensing(view.env, &mut self.visible);
            let agents: Vec<usize> = (0..n).collect();
            let obs: Vec<&[f32]> = view.obs.iter().map(|o| o.as_slice()).collect();
            let mut rows: Vec<&mut [f32]> =
                self.states.iter_mut().map(|s| s.as_mut_slice()).collect();
            let mut d = Decision::default();
            self.policy.decide(
                &agents,
                &obs,
                &self.visible,
                &mut rows,
                Some(&mut self.rng),
                true,
                &mut self.bufs,
                &mut d,
            );
            self.data.decisions.push(d);
        }
        for (i, a) in actions.iter_mut().enumerate() {
            let act = self.policy.execute(&view.obs[i], &mut self.states[i]);
            if view.active[i] {
                *a = act;
            }
        }
        Ok(())
    }

    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        let live: Vec<f32> = (0..view.rewards.len())
            .filter(|&i| view.active[i])
            .map(|i| view.rewards[i])
            .collect();
        if !live.is_empty() {
            self.acc.0 += live.iter().sum::<f32>() / live.len() as f32;
            self.acc.1 += 1;
        }
        if view.last {
            self.close_decision();
        }
        Ok(())
    }
}
