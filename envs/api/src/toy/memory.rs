//! `toy/memory`: a memory task that no memoryless agent can solve (issue 26).
//!
//! Each of `n` agents is shown its own cue, one of `cues` values, at the first step only; after
//! `delay` more steps, on the episode's last step, it must name the cue. An episode is `delay +
//! 1` steps. Agent `i` observes `[cue one-hot (cues values, all zero after step 0), t / delay,
//! 1 on the answer step]`: it always knows when to answer, and never what, unless it remembers.
//! Its action is discrete, one of `cues` values; only the answer step's counts. The one reward
//! component, `recall`, is 1 on the answer step when the answer is the cue, else 0; the default
//! character is `[1]`. The episode terminates after the answer step.
//!
//! So an agent with memory can score 1 per episode, and a memoryless one at most `1 / cues` in
//! expectation (its last observation is the same whatever the cue, and cues are uniform): the
//! gap is what a recurrent learner must show over its MLP variant. Cues are drawn from the reset
//! seed, independently per agent.

use serde::{Deserialize, Serialize};

use super::splitmix;
use crate::{
    Action, ActionSpace, AgentSpec, AgentStatus, BoxSpace, DiscreteSpace, Env, EnvError, EnvSpec,
};

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
struct MemoryState {
    cue: Vec<u32>,
    step: usize,
}

/// See the [module docs](self).
#[derive(Clone)]
pub struct MemoryWorld {
    spec: EnvSpec,
    cues: usize,
    delay: usize,
    state: Option<MemoryState>,
    components: Vec<f32>,
}

impl MemoryWorld {
    /// `n` agents (at least one), `cues` cue values (at least 2), the answer `delay` steps (at
    /// least 1) after the cue.
    pub fn new(n: usize, cues: usize, delay: usize) -> Self {
        assert!(n >= 1 && cues >= 2 && delay >= 1);
        let agents = (0..n)
            .map(|i| {
                AgentSpec::new(
                    format!("agent_{i}"),
                    "agent",
                    BoxSpace::uniform(cues + 2, 0.0, 1.0),
                    ActionSpace::discrete(DiscreteSpace::new(cues as u32)),
                    vec![1.0],
                )
            })
            .collect();
        Self {
            spec: EnvSpec::new("toy/memory", agents, ["recall"], delay + 1, 0.99).with_params(
                vec![
                    ("n".into(), n.to_string()),
                    ("cues".into(), cues.to_string()),
                    ("delay".into(), delay.to_string()),
                ],
            ),
            cues,
            delay,
            state: None,
            components: vec![0.0; n],
        }
    }

    /// Agent `agent`'s cue in this episode.
    pub fn cue(&self, agent: usize) -> Option<u32> {
        self.state.as_ref().map(|s| s.cue[agent])
    }

    /// The most a memoryless agent can expect per episode: `1 / cues`.
    pub fn memoryless_optimum(&self) -> f32 {
        1.0 / self.cues as f32
    }

    fn st(&self) -> &MemoryState {
        self.state.as_ref().expect("MemoryWorld used before reset")
    }
}

impl Env for MemoryWorld {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        let mut s = seed;
        let cues = self.cues;
        let cue = (0..self.spec.agents.len())
            .map(|_| ((splitmix(&mut s) * cues as f32) as usize).min(cues - 1) as u32)
            .collect();
        self.state = Some(MemoryState { cue, step: 0 });
        self.components.fill(0.0);
        Ok(())
    }

    fn set_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let s: MemoryState = serde_json::from_value(state.clone())
            .map_err(|e| EnvError::state("state", e.to_string()))?;
        let n = self.spec.agents.len();
        if s.cue.len() != n {
            return Err(EnvError::state("cue", format!("need {n} values")));
        }
        if let Some(c) = s.cue.iter().find(|&&c| c as usize >= self.cues) {
            return Err(EnvError::state(
                "cue",
                format!("{c} is not a cue (0..{})", self.cues),
            ));
        }
        if s.step > self.delay + 1 {
            return Err(EnvError::state(
                "step",
                format!("{} is past the episode (0..={})", s.step, self.delay + 1),
            ));
        }
        self.state = Some(s);
        Ok(())
    }

    fn state(&self) -> serde_json::Value {
        serde_json::to_value(self.st()).expect("state serialises")
    }

    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        let st = self.state.as_ref().ok_or(EnvError::NotReset)?;
        if st.step > self.delay {
            return Err(EnvError::EpisodeFinished);
        }
        self.check_actions(actions)?;
        let st = self.state.as_mut().expect("checked");
        let answer = st.step == self.delay;
        for (i, a) in actions.iter().enumerate() {
            let right = a.discrete == Some(st.cue[i] as i32);
            self.components[i] = if answer && right { 1.0 } else { 0.0 };
        }
        st.step += 1;
        Ok(())
    }

    fn observe(&self, agent: usize, out: &mut [f32]) {
        let st = self.st();
        out.fill(0.0);
        if st.step == 0 {
            out[st.cue[agent] as usize] = 1.0;
        }
        out[self.cues] = st.step.min(self.delay) as f32 / self.delay as f32;
        out[self.cues + 1] = if st.step == self.delay { 1.0 } else { 0.0 };
    }

    fn reward_components(&self, agent: usize) -> &[f32] {
        &self.components[agent..agent + 1]
    }

    fn fixed_reward(&self, _agent: usize) -> f32 {
        0.0
    }

    fn status(&self, _agent: usize) -> AgentStatus {
        AgentStatus {
            terminated: self.state.as_ref().is_some_and(|s| s.step > self.delay),
            truncated: false,
        }
    }

    fn visible_agents(&self, agent: usize, out: &mut Vec<usize>) {
        out.clear();
        out.extend((0..self.spec.agents.len()).filter(|&j| j != agent));
    }

    fn null_action(&self, _agent: usize) -> Action {
        Action::discrete(0)
    }

    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.clone())
    }

    fn step_count(&self) -> usize {
        self.state.as_ref().map_or(0, |s| s.step)
    }
}

/// The `toy/memory` scenario entry.
pub fn scenario() -> crate::Scenario {
    crate::Scenario {
        id: "toy/memory".into(),
        description: "each agent names, at the last step, a cue shown only at the first \
                      (needs memory: a memoryless agent scores at most 1/cues)"
            .into(),
        params: params(),
        make: |p| {
            let specs = params();
            let mut r = crate::ParamReader::new(p, &specs)?;
            let n = r.usize("n", 1, 16)?;
            let cues = r.usize("cues", 2, 16)?;
            let delay = r.usize("delay", 1, 10_000)?;
            Ok(Box::new(MemoryWorld::new(n, cues, delay)))
        },
    }
}

fn params() -> Vec<crate::ParamSpec> {
    vec![
        crate::ParamSpec::new("n", 2, "integer in 1..=16", "number of agents"),
        crate::ParamSpec::new("cues", 2, "integer in 2..=16", "cue values (and actions)"),
        crate::ParamSpec::new(
            "delay",
            4,
            "integer in 1..=10000",
            "steps from the cue to the answer (an episode is delay + 1 steps)",
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    // The contract's conformance checks on this world are in `conformance`'s tests (a test
    // here would make `toy` and `conformance` import each other).

    /// Plays `answer(agent, cue)` on the answer step; returns the mean recall over episodes.
    fn play(env: &mut MemoryWorld, episodes: u64, answer: impl Fn(usize, u32) -> i32) -> f32 {
        let n = env.spec().n_agents();
        let mut total = 0.0;
        for seed in 0..episodes {
            env.reset(seed).unwrap();
            let mut obs = vec![0.0; env.spec().agents[0].observation.dim()];
            let mut seen = vec![0u32; n];
            for (i, c) in seen.iter_mut().enumerate() {
                env.observe(i, &mut obs);
                *c = obs.iter().position(|&v| v == 1.0).unwrap() as u32;
                assert_eq!(Some(*c), env.cue(i));
            }
            while !env.is_finished() {
                let acts: Vec<Action> = (0..n)
                    .map(|i| Action::discrete(answer(i, seen[i])))
                    .collect();
                env.step(&acts).unwrap();
                total += (0..n).map(|i| env.reward_components(i)[0]).sum::<f32>();
            }
        }
        total / (episodes as f32 * n as f32)
    }

    #[test]
    fn remembering_scores_one_and_a_fixed_answer_one_over_cues() {
        let mut env = MemoryWorld::new(2, 4, 3);
        assert_eq!(play(&mut env, 400, |_, cue| cue as i32), 1.0);
        let fixed = play(&mut env, 400, |_, _| 1);
        assert!((fixed - 0.25).abs() < 0.06, "{fixed}");
        assert_eq!(env.memoryless_optimum(), 0.25);
        // The cue shows at step 0 only; the answer step is flagged; the episode ends after it.
        env.reset(5).unwrap();
        let mut o = vec![0.0; 6];
        let null = vec![Action::discrete(0); 2];
        for t in 0..4 {
            env.observe(0, &mut o);
            assert_eq!(o[..4].iter().sum::<f32>(), if t == 0 { 1.0 } else { 0.0 });
            assert_eq!(o[4], t as f32 / 3.0);
            assert_eq!(o[5], if t == 3 { 1.0 } else { 0.0 });
            assert!(!env.status(0).terminated);
            env.step(&null).unwrap();
        }
        assert!(env.status(0).terminated && env.is_finished());
        assert_eq!(env.step(&null), Err(EnvError::EpisodeFinished));
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        let sc = scenario();
        let mut p = crate::Params::new();
        p.insert("cues".into(), "1".into());
        let err = sc.build(&p).err().unwrap().to_string();
        assert!(err.contains("cues") && err.contains("2"), "{err}");
    }
}
