//! Numeric faults (issue 17): a NaN or infinite observation, reward, action, imagined
//! observation, log-likelihood or weight stops the run with an error naming the step (or
//! iteration), the agent and the quantity, instead of silently producing NaN. Each fault is
//! injected: `Faulty` wraps `toy/line` and turns one agent's observation or reward NaN from a
//! chosen episode and step on; a copy of a policy gets one NaN weight.

use eftb::checkpoint::Checkpoint;
use eftb::eft::infer::{infer_character, InferConfig, Trajectory};
use eftb::eft::think::{ExactImagination, Imagination, Method, Society, Thinkers};
use eftb_api::toy::LineWorld;
use eftb_api::{Action, AgentStatus, Env, EnvError, EnvSpec};
use eftb_baselines::learner::{train, Budget, Progress, TrainContext};
use eftb_baselines::runner::{run_episode, ActWith, Characters, PolicyAgent, StepView};
use eftb_baselines::td3::{Td3, Td3Config, Td3Policy};
use eftb_baselines::{CharacterSpace, LearnerError};

#[derive(Clone, Copy, PartialEq)]
enum Fault {
    Observation,
    Reward,
}

/// `toy/line` whose agent 1 observes (or is rewarded) NaN from step `step` of the episode
/// after `episode` resets on.
#[derive(Clone)]
struct Faulty {
    inner: LineWorld,
    fault: Fault,
    episode: usize,
    step: usize,
    resets: usize,
    nan: Vec<f32>,
}

impl Faulty {
    fn new(fault: Fault, episode: usize, step: usize) -> Self {
        Self {
            inner: LineWorld::new(2, 25),
            fault,
            episode,
            step,
            resets: 0,
            nan: vec![f32::NAN; 2],
        }
    }

    fn broken(&self, i: usize, fault: Fault) -> bool {
        self.fault == fault
            && i == 1
            && self.resets > self.episode
            && self.inner.step_count() >= self.step
    }
}

impl Env for Faulty {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        self.resets += 1;
        self.inner.reset(seed)
    }
    fn set_state(&mut self, s: &serde_json::Value) -> Result<(), EnvError> {
        self.inner.set_state(s)
    }
    fn state(&self) -> serde_json::Value {
        self.inner.state()
    }
    fn step(&mut self, a: &[Action]) -> Result<(), EnvError> {
        self.inner.step(a)
    }
    fn observe(&self, i: usize, out: &mut [f32]) {
        self.inner.observe(i, out);
        if self.broken(i, Fault::Observation) {
            out[2] = f32::NAN;
        }
    }
    fn reward_components(&self, i: usize) -> &[f32] {
        if self.broken(i, Fault::Reward) {
            &self.nan
        } else {
            self.inner.reward_components(i)
        }
    }
    fn fixed_reward(&self, i: usize) -> f32 {
        self.inner.fixed_reward(i)
    }
    fn status(&self, i: usize) -> AgentStatus {
        self.inner.status(i)
    }
    fn visible_agents(&self, i: usize, out: &mut Vec<usize>) {
        self.inner.visible_agents(i, out)
    }
    fn null_action(&self, i: usize) -> Action {
        self.inner.null_action(i)
    }
    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.clone())
    }
    fn step_count(&self) -> usize {
        self.inner.step_count()
    }
}

fn space() -> CharacterSpace {
    CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap()
}

fn td3(seed: u64) -> Td3 {
    let env = LineWorld::new(2, 25);
    let cfg = Td3Config {
        learning_starts: 64,
        ..Td3Config::default()
    };
    Td3::new(env.spec(), space(), cfg, seed).unwrap()
}

/// The untrained EFT policy with one NaN weight in its actor (the last output bias, so no
/// ReLU can hide it).
fn nan_policy() -> Td3Policy {
    let mut p = td3(0).policy;
    let last = p.teams[0].actor.params.len() - 1;
    p.teams[0].actor.params[last] = f32::NAN;
    p
}

const CHARS: [[f32; 2]; 2] = [[0.6, 0.5], [0.4, 1.2]];

fn chars() -> Vec<Vec<f32>> {
    CHARS.iter().map(|c| c.to_vec()).collect()
}

#[test]
fn rollouts_stop_at_a_nan_observation_reward_or_action_naming_step_and_agent() {
    let p = td3(0).policy;
    // Without a fault the episode runs to its horizon.
    let mut env = Faulty::new(Fault::Observation, 5, 0);
    let ok = run_episode(&mut env, 1, 25, &chars(), &mut PolicyAgent::new(&p)).unwrap();
    assert_eq!(ok.steps, 25);
    assert!(ok.returns.iter().all(|r| r.is_finite()));
    // Observation of agent 1 NaN from step 7 of the first episode.
    let mut env = Faulty::new(Fault::Observation, 0, 7);
    let e = run_episode(&mut env, 1, 25, &chars(), &mut PolicyAgent::new(&p)).unwrap_err();
    assert!(
        matches!(&e, EnvError::NonFiniteOutput { step: 7, agent: 1, value, .. } if value.is_nan()),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.starts_with("step 7: agent 1's observation[2] from the environment is NaN"),
        "{text}"
    );
    // A NaN reward component, named.
    let mut env = Faulty::new(Fault::Reward, 0, 4);
    let e = run_episode(&mut env, 1, 25, &chars(), &mut PolicyAgent::new(&p))
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("step 4: agent 1's reward component 'progress' is NaN"),
        "{e}"
    );
    // A policy whose output is NaN at step 2: stopped before the environment sees it.
    let mut env = LineWorld::new(2, 25);
    let mut agent = ActWith(|view: &StepView, actions: &mut [Action]| {
        actions[0] = Action::new(vec![if view.step == 2 { f32::NAN } else { 0.5 }], Some(0));
        actions[1] = Action::new(vec![0.5], Some(0));
        Ok(())
    });
    let e = run_episode(&mut env, 1, 25, &chars(), &mut agent)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("step 2: agent 0's action[0] from the policy is NaN"),
        "{e}"
    );
    assert_eq!(
        env.step_count(),
        2,
        "the NaN action reached the environment"
    );
}

#[test]
fn training_stops_at_a_nan_observation_after_the_good_episodes() {
    let mut l = td3(1);
    // Episodes 0..=2 are clean; the fourth (after 4 resets) observes NaN at step 3.
    let mut env = Faulty::new(Fault::Observation, 3, 3);
    let ctx = TrainContext {
        seed: 0,
        max_steps: 25,
        characters: Characters::Space { space: space() },
    };
    let mut seen = Vec::new();
    let err = train(
        &mut l,
        &mut env,
        &ctx,
        Budget {
            episodes: Some(10),
            frames: None,
        },
        &mut |_, r| {
            seen.push(r.episode);
            Ok(Progress::Continue)
        },
    )
    .unwrap_err();
    assert!(
        matches!(err, LearnerError::Env(EnvError::NonFiniteOutput { .. })),
        "{err}"
    );
    let e = err.to_string();
    assert!(
        e.contains("step 3: agent 1's observation[2]") && e.contains("NaN"),
        "{e}"
    );
    // The good episodes reached the callback (which writes the checkpoints); the bad one did not.
    assert_eq!(seen, vec![0, 1, 2]);
    // Weights that went NaN (losses finite or not) make a checkpoint that does not load, so
    // `eftb train` refuses to write it over the last good one.
    l.policy.teams[0].actor.params[3] = f32::INFINITY;
    let ck = Checkpoint::of_learner(
        &l,
        env.spec(),
        serde_json::json!({}),
        0,
        Characters::Space { space: space() },
        Some(space()),
        None,
    );
    let e = ck
        .load_policy()
        .err()
        .expect("a non-finite weight is refused")
        .to_string();
    assert!(
        e.contains("policy.teams[0].actor.params[3] is null: a non-finite weight"),
        "{e}"
    );
}

#[test]
fn inference_stops_at_nan_data_or_a_nan_likelihood_naming_the_iteration() {
    let p = td3(0).policy;
    let cfg = InferConfig {
        iterations: 20,
        ..InferConfig::default()
    };
    // A trajectory of agent 1 whose step 4 observation holds an infinity.
    let mut traj = Trajectory::new(3, 1, true);
    for t in 0..10 {
        let v = if t == 4 {
            f32::INFINITY
        } else {
            0.1 * t as f32
        };
        traj.push(&[0.0, v, 0.5], &Action::new(vec![0.2], Some(0)));
    }
    let e = infer_character(&p, 1, &traj, &space(), &cfg, || {}).unwrap_err();
    assert_eq!(
        e,
        "inference of agent 1: the observed observation[1] at step 4 is inf, which is not finite; nothing can be inferred from it"
    );
    // The same trajectory made finite infers a finite character...
    traj.obs[4 * 3 + 1] = 0.4;
    let r = infer_character(&p, 1, &traj, &space(), &cfg, || {}).unwrap();
    assert!(r.character.iter().all(|v| v.is_finite()) && r.loglik.is_finite());
    // ...but a policy with a NaN weight gives a NaN log-likelihood: stopped at iteration 1.
    let bad = nan_policy();
    let e = infer_character(&bad, 1, &traj, &space(), &cfg, || {}).unwrap_err();
    assert!(
        e.starts_with("inference of agent 1, start 0, iteration 1: the ")
            && e.contains("is NaN, which is not finite; stopped"),
        "{e}"
    );
}

/// The EFT agent's own inference (`proposed`) and thinking ahead stop at the fault too.
#[test]
fn the_eft_agent_stops_at_a_nan_observation_or_imagination() {
    let p = td3(0).policy;
    let sp = space();
    let soc = |method| Society {
        policy: &p,
        characters: chars(),
        thinkers: Thinkers::One,
        method,
        imagination: &ExactImagination,
        space: &sp,
        infer: InferConfig {
            iterations: 10,
            ..InferConfig::default()
        },
        observe_steps: 25,
        noise: 0.0,
        without_policy: None,
    };
    // Observation episode: agent 1's observation NaN at step 5.
    let mut env = Faulty::new(Fault::Observation, 0, 5);
    let e = soc(Method::Proposed)
        .infer_characters(&mut env, 3, || {})
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("step 5: agent 1's observation[2]"), "{e}");
    // Thinking ahead: agent 0's imagined observation (a fork of the world) is NaN when the
    // world's agent 0 sees NaN one step later; the real observation is fine until then.
    struct NanImagination;
    impl Imagination for NanImagination {
        fn imagine(
            &self,
            env: &dyn Env,
            me: usize,
            predicted: &[(usize, Action)],
            out: &mut [f32],
        ) -> Result<(), EnvError> {
            ExactImagination.imagine(env, me, predicted, out)?;
            if env.step_count() == 6 {
                out[1] = f32::NEG_INFINITY;
            }
            Ok(())
        }
        fn name(&self) -> &'static str {
            "test"
        }
    }
    let mut s = soc(Method::Oracle);
    s.imagination = &NanImagination;
    let mut env = LineWorld::new(2, 25);
    let e = s
        .run_episode(&mut env, 3, 25, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("step 6: agent 0's imagined next observation[1] (test imagination) is -inf"),
        "{e}"
    );
}
