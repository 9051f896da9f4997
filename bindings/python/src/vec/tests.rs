//! The copies' stepping on a backend whose agents finish at different times.

use super::*;
use eftb_api::{ActionSpace, AgentSpec, AgentStatus, BoxSpace, DiscreteSpace, EnvSpec};

/// Two agents: agent 0 is terminated after 2 steps, agent 1 truncated after 4; a step that
/// gives a done agent anything but its null action (0) is refused.
#[derive(Clone)]
struct Staggered {
    spec: EnvSpec,
    t: usize,
    comps: [f32; 2],
}

impl Staggered {
    fn new() -> Self {
        let agent = |name: &str| {
            AgentSpec::new(
                name,
                "a",
                BoxSpace::uniform(1, 0.0, 10.0),
                ActionSpace::discrete(DiscreteSpace::new(2)),
                vec![1.0],
            )
        };
        Self {
            spec: EnvSpec::new(
                "test/staggered",
                vec![agent("a0"), agent("a1")],
                ["r"],
                4,
                0.9,
            ),
            t: 0,
            comps: [0.0; 2],
        }
    }
}

impl Env for Staggered {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, _seed: u64) -> Result<(), EnvError> {
        self.t = 0;
        Ok(())
    }
    fn set_state(&mut self, _: &serde_json::Value) -> Result<(), EnvError> {
        Err(EnvError::Backend("no state".into()))
    }
    fn state(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        self.check_actions(actions)?;
        for (i, a) in actions.iter().enumerate() {
            if self.status(i).done() && a.discrete != Some(0) {
                return Err(EnvError::Backend(format!("done agent {i} got {a:?}")));
            }
            self.comps[i] = a.discrete.unwrap_or(0) as f32;
        }
        self.t += 1;
        Ok(())
    }
    fn observe(&self, _agent: usize, out: &mut [f32]) {
        out[0] = self.t as f32;
    }
    fn reward_components(&self, agent: usize) -> &[f32] {
        &self.comps[agent..agent + 1]
    }
    fn fixed_reward(&self, _agent: usize) -> f32 {
        0.0
    }
    fn status(&self, agent: usize) -> AgentStatus {
        AgentStatus {
            terminated: agent == 0 && self.t >= 2,
            truncated: agent == 1 && self.t >= 4,
        }
    }
    fn visible_agents(&self, _agent: usize, out: &mut Vec<usize>) {
        out.clear();
    }
    fn null_action(&self, _agent: usize) -> Action {
        Action::discrete(0)
    }
    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.clone())
    }
    fn step_count(&self) -> usize {
        self.t
    }
}

#[test]
fn agents_done_before_the_others_get_their_null_action() {
    let e = 3;
    let dims = Dims {
        e,
        n: 2,
        d: 1,
        a: 0,
        k: 1,
        s: 2,
    };
    let env = Staggered::new();
    let nulls = vec![Action::discrete(0); 2];
    let mut inner = Inner {
        slots: (0..e)
            .map(|_| Slot::new(env.fork(), nulls.clone()))
            .collect(),
        pool: None,
        seed: 0,
        characters: vec![1.0; e * 2],
        components: vec![0.0; e * 2],
        fixed: vec![0.0; e * 2],
        final_obs: vec![0.0; e * 2],
        ready: true,
    };
    inner.reset(dims, 5).unwrap();
    // Every agent always asks for action 1: agent 0's is replaced by 0 once it is done.
    let ones = vec![1i64; e * 2];
    for t in 1..=8 {
        assert!(inner
            .load_actions(dims, &nulls, None, Some(&ones))
            .is_none());
        let out = inner
            .step(dims)
            .expect("no done agent is given a non-null action");
        let episode_step = (t - 1) % 4 + 1;
        let a0 = if episode_step > 2 { 0.0 } else { 1.0 };
        assert_eq!(out.rewards, [a0, 1.0].repeat(e), "step {t}");
        assert_eq!(out.done, vec![episode_step == 4; e], "step {t}");
    }
}
