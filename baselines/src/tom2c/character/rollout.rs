//! Collecting the character variant's episodes: [`Collector`] is the [`EpisodeAgent`] of one
//! environment copy. Every step the society acts together ([`CharPolicy::step`], gates and
//! actions sampled); each step's record is kept with the team reward (the mean over the active
//! agents of each one's reward under its own character), the agents' states at the start of
//! every `segment` steps (where the updates unroll from), and the episode's characters (the
//! ToM loss's labels).

use eftb_api::{Action, EnvError};
use rand_chacha::ChaCha8Rng;

use super::policy::{CharPolicy, StepBufs, StepRecord};
use crate::runner::{EpisodeAgent, StepView, TransitionView};

/// One episode of one society.
#[derive(Clone, Debug, Default)]
pub struct EpisodeData {
    /// The steps, in order.
    pub steps: Vec<StepRecord>,
    /// The team reward of each step (raw).
    pub rewards: Vec<f32>,
    /// Every agent's hidden state at the start of each segment (`n x state_len`).
    pub snapshots: Vec<Vec<f32>>,
    /// Each agent's character in this episode.
    pub characters: Vec<Vec<f32>>,
}

/// A scripted society, for measuring the ToM net alone: agent `i`'s action (the continuous
/// part in the normalised space, the choice index) from its character, its observation and the
/// collector's stream. Its actions replace the policy's (executed and recorded).
pub type Script = fn(&[f32], &[f32], &mut ChaCha8Rng) -> (Vec<f32>, Option<u32>);

/// The rollout side of one environment copy.
pub struct Collector<'a> {
    policy: &'a CharPolicy,
    rng: ChaCha8Rng,
    script: Option<Script>,
    segment: usize,
    states: Vec<Vec<f32>>,
    bufs: StepBufs,
    /// What the episode produced.
    pub data: EpisodeData,
}

impl<'a> Collector<'a> {
    /// A collector acting with `policy`, sampling from `rng`, snapshotting every `segment` steps.
    pub fn new(policy: &'a CharPolicy, rng: ChaCha8Rng, segment: usize) -> Self {
        let n = policy.agents();
        Self {
            policy,
            rng,
            script: None,
            segment,
            states: vec![vec![0.0; policy.state_len()]; n],
            bufs: StepBufs::default(),
            data: EpisodeData::default(),
        }
    }
}

impl Collector<'_> {
    /// The same collector whose agents act by `script` (see [`Script`]).
    pub fn scripted(mut self, script: Script) -> Self {
        self.script = Some(script);
        self
    }
}

impl EpisodeAgent for Collector<'_> {
    fn act(&mut self, view: &StepView, actions: &mut [Action]) -> Result<(), EnvError> {
        if view.step == 0 {
            for s in self.states.iter_mut() {
                s.fill(0.0);
            }
            self.data.characters = view.characters.to_vec();
        }
        if view.step.is_multiple_of(self.segment) {
            self.data.snapshots.push(self.states.concat());
        }
        let mut rows: Vec<&mut [f32]> = self.states.iter_mut().map(|s| s.as_mut_slice()).collect();
        let mut rec = StepRecord::default();
        self.policy.step(
            view.env,
            view.obs,
            view.active,
            &mut rows,
            Some(&mut self.rng),
            &mut self.bufs,
            &mut rec,
            actions,
        );
        if let Some(script) = self.script {
            let cd = self.policy.net.shape.cont;
            for (i, action) in actions.iter_mut().enumerate().take(self.policy.agents()) {
                let (u, k) = script(&view.characters[i], &view.obs[i], &mut self.rng);
                rec.u[i * cd..(i + 1) * cd].copy_from_slice(&u[..cd]);
                rec.k[i] = k.unwrap_or(0);
                self.policy.remember_action(&mut self.states[i], &u, k);
                if view.active[i] {
                    *action = self.policy.to_action(&u, k.map(|k| k as usize));
                }
            }
        }
        self.data.steps.push(rec);
        Ok(())
    }

    fn transition(&mut self, view: &TransitionView) -> Result<(), EnvError> {
        let live: Vec<f32> = (0..view.rewards.len())
            .filter(|&i| view.active[i])
            .map(|i| view.rewards[i])
            .collect();
        self.data.rewards.push(if live.is_empty() {
            0.0
        } else {
            live.iter().sum::<f32>() / live.len() as f32
        });
        Ok(())
    }
}
