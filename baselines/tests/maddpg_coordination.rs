//! What MADDPG's centralised critic buys: a cooperative-communication game (after Lowe et al.
//! 2017, Sec. 5, where DDPG's speaker never learns to talk) as a small test-local backend, on
//! which MADDPG learns to pass the goal and independent DDPG (`iddpg`, the same learner with
//! each critic over its own observation and action) does not.

use eftb_api::{Action, ActionSpace, AgentSpec, AgentStatus, BoxSpace, Env, EnvError, EnvSpec};
use eftb_baselines::learner::{train, Budget, Progress};
use eftb_baselines::maddpg::{Maddpg, MaddpgConfig};
use eftb_baselines::runner::{run_episode, ActWith, Characters, PolicyAgent, StepView};
use eftb_baselines::{Policy, Scratch, TrainContext};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------- the game

/// What speaking costs: `COST * m^2` off both agents' rewards at step 0.
const COST: f32 = 0.1;

/// The best return per agent: the speaker sends `m = g` (paying `COST`), the listener guesses
/// the sign of what it hears (always right, paid 1). See [`Communication`].
const OPTIMUM: f32 = 1.0 - COST;

/// Two steps of cooperative communication through a noisy channel.
///
/// At reset a goal `g` is drawn from `{-1, +1}` and a channel noise `e` uniformly from
/// `[-1, 1]`. The speaker (agent 0) observes `[g, t]`; its action `m` in `[-1, 1]` at step 0
/// is a message, and both agents pay `COST * m^2` for it. The listener (agent 1) observes
/// `[0, 0]` at step 0 and `[m + e, 1]` at step 1; its action there, in `[-1, 1]`, is a guess,
/// and both agents are paid `1 - (guess - g)^2`. Then the episode ends (the speaker's action at
/// step 1 and the listener's at step 0 change nothing).
///
/// The optimum, [`OPTIMUM`], is `1 - COST`: with messages `m(+1) - m(-1) = d`, what the
/// listener hears for the two goals overlaps with probability `1 - d / 2`, where its best
/// guess is 0 (paid 0), and nowhere else (paid 1): `d / 2` at a cost of at least
/// `COST * d^2 / 4`, which grows with `d` up to the largest, `d = 2` (for `COST < 1/2`). A
/// silent speaker (`d = 0`) leaves the team 0.
///
/// Why the critic's inputs matter: a message pays one step later. MADDPG's critic reads the
/// global state (both observations) and every agent's action, so its step-0 target
/// `gamma Q'(s', a')` reads the message in `s'` (the listener's next observation) and in `a'`
/// (the listener's target action on it): the speaker is taught what its message is worth. An
/// independent critic reads `[g, t]` and the speaker's own message; its step-0 target reads
/// `o' = [g, 1]` and the speaker's own next action, which the message does not change, so all
/// that critic can learn about the message is its cost, and the speaker falls silent. (The cost
/// is what makes the failure robust: without it the independent speaker keeps whatever its
/// random initial actor happens to say, and on some seeds that is a usable code.)
#[derive(Clone)]
struct Communication {
    spec: EnvSpec,
    goal: f32,
    noise: f32,
    message: f32,
    steps: usize,
    payoff: f32,
}

impl Communication {
    fn new() -> Self {
        let agent = |name: &str| {
            AgentSpec::new(
                name,
                name,
                BoxSpace::uniform(2, -2.0, 2.0),
                ActionSpace::continuous(BoxSpace::uniform(1, -1.0, 1.0)),
                vec![1.0],
            )
        };
        Self {
            spec: EnvSpec::new(
                "test/communication",
                vec![agent("speaker"), agent("listener")],
                ["payoff"],
                2,
                0.99,
            ),
            goal: 1.0,
            noise: 0.0,
            message: 0.0,
            steps: 0,
            payoff: 0.0,
        }
    }
}

impl Env for Communication {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        self.goal = if rng.gen::<bool>() { 1.0 } else { -1.0 };
        self.noise = rng.gen_range(-1.0..=1.0);
        (self.message, self.steps, self.payoff) = (0.0, 0, 0.0);
        Ok(())
    }
    fn set_state(&mut self, state: &serde_json::Value) -> Result<(), EnvError> {
        let f = |k: &str| state[k].as_f64().map(|v| v as f32);
        let (Some(goal), Some(noise), Some(message), Some(steps)) =
            (f("goal"), f("noise"), f("message"), state["steps"].as_u64())
        else {
            return Err(EnvError::state(
                "state",
                "needs numbers `goal`, `noise`, `message` and `steps`",
            ));
        };
        (self.goal, self.noise, self.message) = (goal, noise, message);
        (self.steps, self.payoff) = (steps as usize, 0.0);
        Ok(())
    }
    fn state(&self) -> serde_json::Value {
        serde_json::json!({
            "goal": self.goal,
            "noise": self.noise,
            "message": self.message,
            "steps": self.steps,
        })
    }
    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        if self.steps >= 2 {
            return Err(EnvError::EpisodeFinished);
        }
        self.check_actions(actions)?;
        if self.steps == 0 {
            self.message = actions[0].continuous[0];
            self.payoff = -COST * self.message * self.message;
        } else {
            self.payoff = 1.0 - (actions[1].continuous[0] - self.goal).powi(2);
        }
        self.steps += 1;
        Ok(())
    }
    fn observe(&self, agent: usize, out: &mut [f32]) {
        out[0] = match (agent, self.steps) {
            (0, _) => self.goal,
            (_, 0) => 0.0,
            _ => self.message + self.noise,
        };
        out[1] = self.steps.min(1) as f32;
    }
    fn reward_components(&self, _agent: usize) -> &[f32] {
        std::slice::from_ref(&self.payoff)
    }
    fn fixed_reward(&self, _agent: usize) -> f32 {
        0.0
    }
    fn status(&self, _agent: usize) -> AgentStatus {
        AgentStatus {
            terminated: self.steps >= 2,
            truncated: false,
        }
    }
    fn visible_agents(&self, agent: usize, out: &mut Vec<usize>) {
        out.clear();
        out.push(1 - agent);
    }
    fn null_action(&self, _agent: usize) -> Action {
        Action::continuous(vec![0.0])
    }
    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.clone())
    }
    fn step_count(&self) -> usize {
        self.steps
    }
}

#[test]
fn the_game_conforms_to_the_contract() {
    eftb_api::conformance::check_all(&mut Communication::new(), 3);
}

// ---------------------------------------------------------------- evaluation

/// Episodes of an evaluation, reset from `EVAL_SEED + k`.
const EVAL_EPISODES: u64 = 200;
const EVAL_SEED: u64 = 50_000;

/// Mean return per agent of `agent` over the evaluation episodes.
fn mean_return(agent: &mut dyn eftb_baselines::runner::EpisodeAgent) -> f32 {
    let mut env = Communication::new();
    let chars = vec![vec![1.0]; 2];
    (0..EVAL_EPISODES)
        .map(|k| {
            run_episode(&mut env, EVAL_SEED + k, 2, &chars, agent)
                .unwrap()
                .mean_return()
        })
        .sum::<f32>()
        / EVAL_EPISODES as f32
}

/// A scripted team with the code `m = scale * g`: the listener guesses the goal when what it
/// hears can only come from one goal (`|m + e| > 1 - scale`) and 0 when it could be either.
fn scripted_return(scale: f32) -> f32 {
    mean_return(&mut ActWith(|view: &StepView, acts: &mut [Action]| {
        acts[0] = Action::continuous(vec![scale * view.obs[0][0]]);
        let heard = view.obs[1][0];
        let sure = heard.abs() > 1.0 - scale;
        acts[1] = Action::continuous(vec![if sure { heard.signum() } else { 0.0 }]);
        Ok(())
    }))
}

#[test]
fn the_optimum_is_one_minus_the_cost_and_silence_pays_nothing() {
    assert!((scripted_return(1.0) - OPTIMUM).abs() < 1e-5);
    assert_eq!(scripted_return(0.0), 0.0);
    // Half as loud (d = 1): heard right half the time, for a quarter of the cost, d / 2 -
    // COST d^2 / 4 = 0.475 in expectation (200 episodes: within about 0.035).
    let half = scripted_return(0.5);
    assert!((half - 0.475).abs() < 0.1, "{half}");
}

// ---------------------------------------------------------------- MADDPG against IDDPG

/// Small networks, a higher learning rate than the default and an update every frame, so
/// that MADDPG learns the code in a test's budget.
fn config() -> MaddpgConfig {
    MaddpgConfig {
        hidden: vec![32, 32],
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        batch_size: 32,
        learning_starts: 256,
        update_every: 1,
        ..MaddpgConfig::default()
    }
}

/// Training episodes (two frames each).
const EPISODES: usize = 2000;

/// What a learner must reach, and the independent one stays below, as a share of [`OPTIMUM`].
const SHARE: f32 = 2.0 / 3.0;

/// The learner trained for [`EPISODES`] from `seed` (`centralised`: MADDPG, else IDDPG).
fn trained(centralised: bool, seed: u64) -> Maddpg {
    let mut env = Communication::new();
    let mut l = Maddpg::new(env.spec(), Characters::Default, config(), seed, centralised).unwrap();
    let ctx = TrainContext {
        seed,
        max_steps: 2,
        characters: Characters::Default,
    };
    let budget = Budget {
        episodes: Some(EPISODES),
        frames: None,
    };
    train(&mut l, &mut env, &ctx, budget, &mut |_, _| {
        Ok(Progress::Continue)
    })
    .unwrap();
    l
}

/// The trained speaker's messages for the goals -1 and +1 (deterministic).
fn messages(policy: &dyn Policy) -> [f32; 2] {
    let mut scratch = Scratch::default();
    [-1.0, 1.0].map(|g| {
        policy
            .act(0, &[g, 0.0], &[1.0], None, &mut scratch)
            .continuous[0]
    })
}

/// MADDPG reaches [`SHARE`] of the optimum on every seed and IDDPG stays below it. Seeds 0 to
/// 20 of this configuration gave MADDPG 0.81 to 0.88 (its speaker's messages at +-1) and IDDPG
/// -0.34 to 0.32 (its speaker near silent on most seeds; the 0.32 from a message its actor
/// saturated early, which the listener half decodes).
#[test]
fn maddpg_learns_to_communicate_and_independent_ddpg_does_not() {
    let seeds = [0u64, 1, 2];
    // Six independent trainings, on as many threads as the machine gives.
    let runs: Vec<(u64, bool, f32, [f32; 2])> = std::thread::scope(|s| {
        let handles: Vec<_> = seeds
            .iter()
            .flat_map(|&seed| [true, false].map(|c| (seed, c)))
            .map(|(seed, centralised)| {
                s.spawn(move || {
                    let l = trained(centralised, seed);
                    let ret = mean_return(&mut PolicyAgent::new(&l.policy));
                    (seed, centralised, ret, messages(&l.policy))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let threshold = SHARE * OPTIMUM;
    let report: Vec<String> = runs
        .iter()
        .map(|(seed, c, ret, m)| {
            let algo = if *c { "maddpg" } else { "iddpg" };
            format!(
                "seed {seed} {algo}: {ret:.3} (messages {:.2}, {:.2})",
                m[0], m[1]
            )
        })
        .collect();
    let report = report.join("; ");
    for (_, centralised, ret, _) in &runs {
        if *centralised {
            assert!(*ret >= threshold, "below {threshold}: {report}");
        } else {
            assert!(*ret < threshold, "iddpg reached {threshold}: {report}");
        }
    }
    eprintln!("optimum {OPTIMUM}, threshold {threshold}: {report}");
}
