//! The EFT agent on `toy/line`: a briefly trained multi-character policy, character inference
//! (Algorithm 2) recovering held-out characters, and future thinking (Algorithm 3).

use std::sync::OnceLock;

use eftb::eft::infer::{infer_character, l1, InferConfig, Observer};
use eftb::eft::think::{ExactImagination, Method, Society, Thinkers};
use eftb_api::toy::LineWorld;
use eftb_api::Env;
use eftb_baselines::td3::{Td3, Td3Config, Td3Policy};
use eftb_baselines::{CharacterModel, CharacterSpace, DiscreteScore, Policy, Scratch};

fn space() -> CharacterSpace {
    CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 2.0]).unwrap()
}

/// One policy for the whole file, trained once (about 160 short episodes).
fn policy() -> &'static Td3Policy {
    static P: OnceLock<Td3Policy> = OnceLock::new();
    P.get_or_init(|| {
        let mut env = LineWorld::new(2, 25);
        let cfg = Td3Config {
            learning_starts: 256,
            ..Td3Config::default()
        };
        let mut td3 = Td3::new(env.spec(), space(), cfg, 0).unwrap();
        for ep in 0..160 {
            td3.train_episode(&mut env, ep, 25).unwrap();
        }
        td3.policy.clone()
    })
}

/// Observe agent 1 (true character `c`) for `t` steps from agent 0.
fn observe(c: &[f32], t: usize, noise: f32, seed: u64) -> eftb::eft::infer::Trajectory {
    let p = policy();
    let mut env = LineWorld::new(2, t);
    let mut obs_o = Observer::new(0, noise, seed);
    let chars = [vec![0.6, 0.5], c.to_vec()];
    let mut scratch = Scratch::default();
    let mut o = vec![0.0; 3];
    let mut episode = 0;
    let mut total = 0;
    // Several short resets so the trajectory covers many situations.
    while total < t {
        env.reset(seed * 100 + episode).unwrap();
        episode += 1;
        for _ in 0..25 {
            let acts: Vec<_> = (0..2)
                .map(|i| {
                    env.observe(i, &mut o);
                    p.act(i, &o, &chars[i], None, &mut scratch)
                })
                .collect();
            obs_o.record(&env, &acts);
            env.step(&acts).unwrap();
            total += 1;
            if total >= t {
                break;
            }
        }
    }
    obs_o.trajectories.remove(&1).unwrap()
}

#[test]
fn inference_recovers_held_out_characters() {
    let p = policy();
    let cfg = InferConfig {
        iterations: 500,
        lr: 2e-2,
        restarts: 8,
        ..InferConfig::default()
    };
    let mut start_err = 0.0;
    let mut end_err = 0.0;
    for (k, c) in [[0.35, 1.5], [0.9, 0.3], [0.5, 0.7]].iter().enumerate() {
        let traj = observe(c, 300, 0.0, k as u64 + 1);
        assert_eq!(traj.len(), 300);
        let r = infer_character(p, 1, &traj, &space(), &cfg, || {}).unwrap();
        assert_eq!(r.trace.len(), 500);
        let centre = [0.6, 1.0];
        let mut lik = p
            .likelihood(
                1,
                &traj,
                cfg.sigma,
                DiscreteScore::Penalty {
                    weight: cfg.discrete_weight,
                },
            )
            .unwrap();
        let at_truth = lik.eval(c, &mut [0.0; 2]);
        // The optimiser finds at least as good a fit as the truth.
        assert!(
            r.loglik >= at_truth - 1e-3,
            "{c:?}: {} < {at_truth}",
            r.loglik
        );
        start_err += l1(&centre, c);
        end_err += l1(&r.character, c);
        // The objective climbs.
        assert!(r.trace.last().unwrap().loglik >= r.trace[0].loglik);
        // The last row carries the objective at the returned character (what infer prints).
        assert_eq!(r.trace.last().unwrap().loglik, r.loglik);
        assert!(space().contains(&r.character));
    }
    assert!(
        end_err < 0.05 * start_err,
        "mean L1 after inference {} vs from the centre {}",
        end_err / 3.0,
        start_err / 3.0
    );
}

#[test]
fn inference_gradient_matches_finite_differences() {
    let p = policy();
    let traj = observe(&[0.5, 0.8], 100, 0.0, 9);
    let mut lik = p
        .likelihood(1, &traj, 0.4, DiscreteScore::Penalty { weight: 0.0 })
        .unwrap();
    let c = [0.45, 1.1];
    let mut g = [0.0; 2];
    lik.eval(&c, &mut g);
    let mut tmp = [0.0; 2];
    for i in 0..2 {
        let eps = 1e-3;
        let mut a = c;
        a[i] += eps;
        let mut b = c;
        b[i] -= eps;
        let fd = (lik.eval(&a, &mut tmp) - lik.eval(&b, &mut tmp)) / (2.0 * eps);
        assert!(
            (fd - g[i]).abs() < 2e-2 * (1.0 + fd.abs()),
            "{i}: fd {fd} vs {}",
            g[i]
        );
    }
}

/// "Gracefully": more noise on the observed observations gives a steadily worse fit and a
/// steadily farther estimate (both monotone in the noise), always a finite character inside the
/// space, never an error; without noise the character is recovered. (Noise biases the estimate
/// fast on this world: std 0.1 already moves it about 0.8 in L1, toward a lower progress weight,
/// as noisy observations make the actions look less goal-directed.)
#[test]
fn noise_hurts_inference_gracefully() {
    let p = policy();
    let c = [0.8, 0.4];
    let cfg = InferConfig::default();
    let sp = space();
    let fits: Vec<_> = [0.0, 0.1, 0.3, 1.0]
        .iter()
        .map(|&noise| infer_character(p, 1, &observe(&c, 300, noise, 3), &sp, &cfg, || {}).unwrap())
        .collect();
    assert!(l1(&fits[0].character, &c) < 0.05, "{:?}", fits[0].character);
    for w in fits.windows(2) {
        assert!(w[0].loglik > w[1].loglik, "noise should lower the fit");
        assert!(
            l1(&w[0].character, &c) < l1(&w[1].character, &c),
            "more noise, a farther estimate: {:?} then {:?}",
            w[0].character,
            w[1].character
        );
    }
    let (lo, hi) = sp.bounds();
    for f in &fits {
        assert!(f.loglik.is_finite());
        for ((v, l), h) in f.character.iter().zip(&lo).zip(&hi) {
            assert!(v.is_finite() && l <= v && v <= h, "{:?}", f.character);
        }
    }
}

#[test]
fn inference_refuses_plain_td3_and_empty_trajectories() {
    let mut p = policy().clone();
    let traj = eftb::eft::infer::Trajectory::new(3, 1, true);
    let e = infer_character(&p, 1, &traj, &space(), &InferConfig::default(), || {}).unwrap_err();
    assert!(e.contains("empty trajectory"), "{e}");
    // A policy without character input offers no character model at all.
    p.teams[0].char_dim = 0;
    assert!(p.character_model().is_none());
    let e = infer_character(&p, 1, &traj, &space(), &InferConfig::default(), || {}).unwrap_err();
    assert!(e.contains("no character input"), "{e}");
    let bad = InferConfig {
        iterations: 0,
        ..InferConfig::default()
    };
    assert!(bad.validate().unwrap_err().contains("iterations"));
}

#[test]
fn future_thinking_runs_every_method_deterministically() {
    let p = policy();
    let sp = space();
    let mut env2 = LineWorld::new(2, 25);
    let chars = vec![vec![0.9, 0.2], vec![0.3, 1.8]];
    let mut results = Vec::new();
    for method in [
        Method::Without,
        Method::Fce,
        Method::Oracle,
        Method::Proposed,
    ] {
        for thinkers in [Thinkers::One, Thinkers::All] {
            let soc = Society {
                policy: p,
                characters: chars.clone(),
                thinkers,
                method,
                imagination: &ExactImagination,
                space: &sp,
                infer: InferConfig {
                    iterations: 50,
                    ..InferConfig::default()
                },
                observe_steps: 25,
                noise: 0.0,
                without_policy: None,
            };
            let inferred = (method == Method::Proposed)
                .then(|| soc.infer_characters(&mut env2, 77, || {}).unwrap());
            let a = soc
                .run_episode(&mut env2, 5, 25, inferred.as_ref())
                .unwrap();
            let b = soc
                .run_episode(&mut env2, 5, 25, inferred.as_ref())
                .unwrap();
            assert_eq!(a.returns, b.returns);
            assert_eq!(a.thinking[0], method != Method::Without);
            assert_eq!(
                a.thinking[1],
                method != Method::Without && thinkers == Thinkers::All
            );
            if method == Method::Proposed {
                assert_eq!(
                    a.assumed.len(),
                    2.min(if thinkers == Thinkers::All { 2 } else { 1 })
                );
                assert_eq!(a.unseen, 0);
            }
            results.push(a.returns);
        }
    }
    // Thinking ahead changes what the thinker does on this world (its observation depends on
    // where the others will be): `without` differs from `oracle`. That it helps where it must
    // is `thinking_ahead_catches_a_runner_that_without_never_reaches` below.
    assert_ne!(results[0], results[4]);
}

/// `Chase`: a chaser (agent 0, speed 1) and a runner (agent 1, speed 0.5) on a line. Each sees
/// `x_other - x_self`; the chaser's one reward component is `-|gap|` after the step. The policy
/// moves the chaser to where it sees the runner and the runner always forward. Acting on what
/// it sees, the chaser arrives where the runner was and trails it by 0.5 every step; thinking
/// ahead one step (exact imagination: the runner's predicted move) it arrives where the runner
/// will be. So `oracle` must earn 0 and `without` -0.5 per step.
#[derive(Clone)]
struct Chase {
    spec: eftb_api::EnvSpec,
    x: [f32; 2],
    step: usize,
    comps: [f32; 2],
}

const SPEED: [f32; 2] = [1.0, 0.5];

impl Chase {
    fn new(horizon: usize) -> Self {
        use eftb_api::{ActionSpace, AgentSpec, BoxSpace};
        let agent = |name: &str| {
            AgentSpec::new(
                name,
                name,
                BoxSpace::uniform(1, -100.0, 100.0),
                ActionSpace::continuous(BoxSpace::uniform(1, -1.0, 1.0)),
                vec![1.0],
            )
        };
        Self {
            spec: eftb_api::EnvSpec::new(
                "test/chase",
                vec![agent("chaser"), agent("runner")],
                ["gap"],
                horizon,
                0.99,
            ),
            x: [0.0, 0.4],
            step: 0,
            comps: [0.0; 2],
        }
    }
}

impl Env for Chase {
    fn spec(&self) -> &eftb_api::EnvSpec {
        &self.spec
    }
    fn reset(&mut self, _seed: u64) -> Result<(), eftb_api::EnvError> {
        *self = Self::new(self.spec.max_steps);
        Ok(())
    }
    fn set_state(&mut self, _s: &serde_json::Value) -> Result<(), eftb_api::EnvError> {
        Err(eftb_api::EnvError::state(
            "state",
            "not supported by this test world",
        ))
    }
    fn state(&self) -> serde_json::Value {
        serde_json::json!({ "x": self.x, "step": self.step })
    }
    fn step(&mut self, a: &[eftb_api::Action]) -> Result<(), eftb_api::EnvError> {
        for (i, act) in a.iter().enumerate() {
            self.spec.agents[i].action.check(i, act)?;
        }
        for i in 0..2 {
            self.x[i] += SPEED[i] * a[i].continuous[0];
        }
        self.comps = [-(self.x[1] - self.x[0]).abs(), 0.0];
        self.step += 1;
        Ok(())
    }
    fn observe(&self, i: usize, out: &mut [f32]) {
        out[0] = self.x[1 - i] - self.x[i];
    }
    fn reward_components(&self, i: usize) -> &[f32] {
        &self.comps[i..i + 1]
    }
    fn fixed_reward(&self, _i: usize) -> f32 {
        0.0
    }
    fn status(&self, _i: usize) -> eftb_api::AgentStatus {
        eftb_api::AgentStatus {
            terminated: false,
            truncated: self.step >= self.spec.max_steps,
        }
    }
    fn visible_agents(&self, i: usize, out: &mut Vec<usize>) {
        out.clear();
        out.push(1 - i);
    }
    fn null_action(&self, _i: usize) -> eftb_api::Action {
        eftb_api::Action::new(vec![0.0], None)
    }
    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.clone())
    }
    fn step_count(&self) -> usize {
        self.step
    }
}

/// The chaser goes to where it sees the runner (as far as its speed allows); the runner runs.
struct ChasePolicy;

impl Policy for ChasePolicy {
    fn algo(&self) -> &str {
        "chase"
    }
    fn n_agents(&self) -> usize {
        2
    }
    fn obs_dim(&self, _agent: usize) -> usize {
        1
    }
    fn act(
        &self,
        agent: usize,
        obs: &[f32],
        _character: &[f32],
        _explore: Option<&mut dyn rand::RngCore>,
        _scratch: &mut Scratch,
    ) -> eftb_api::Action {
        let v = if agent == 0 {
            (obs[0] / SPEED[0]).clamp(-1.0, 1.0)
        } else {
            1.0
        };
        eftb_api::Action::new(vec![v], None)
    }
    fn to_json(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
}

#[test]
fn thinking_ahead_catches_a_runner_that_without_never_reaches() {
    let sp = CharacterSpace::new_box(vec![0.0], vec![2.0]).unwrap();
    let horizon = 20;
    let run = |method| {
        let soc = Society {
            policy: &ChasePolicy,
            characters: vec![vec![1.0], vec![1.0]],
            thinkers: Thinkers::One,
            method,
            imagination: &ExactImagination,
            space: &sp,
            infer: InferConfig::default(),
            observe_steps: 0,
            noise: 0.0,
            without_policy: None,
        };
        soc.run_episode(&mut Chase::new(horizon), 0, horizon, None)
            .unwrap()
            .returns
    };
    let without = run(Method::Without);
    let oracle = run(Method::Oracle);
    // Without: 0.5 behind after every step.
    assert!(
        (without[0] + 0.5 * horizon as f32).abs() < 1e-4,
        "{without:?}"
    );
    // Thinking ahead: caught on the first step and never behind again.
    assert!(oracle[0].abs() < 1e-4, "{oracle:?}");
    // The margin is the whole gap: 0.5 per step (asserted at half of it).
    assert!(oracle[0] > without[0] + 0.25 * horizon as f32);
    // The runner's behaviour (and return) is the same either way.
    assert_eq!(without[1], oracle[1]);
}

#[test]
fn without_can_use_a_plain_td3_policy_for_the_focal_agent() {
    let p = policy();
    let sp = space();
    let mut env = LineWorld::new(2, 25);
    let cfg = Td3Config {
        character_input: false,
        ..Td3Config::default()
    };
    let plain = Td3::new(env.spec(), sp.clone(), cfg, 5).unwrap().policy;
    let chars = vec![vec![0.9, 0.2], vec![0.3, 1.8]];
    let run = |wp: Option<&dyn Policy>, env: &mut LineWorld| {
        let soc = Society {
            policy: p,
            characters: chars.clone(),
            thinkers: Thinkers::One,
            method: Method::Without,
            imagination: &ExactImagination,
            space: &sp,
            infer: InferConfig::default(),
            observe_steps: 0,
            noise: 0.0,
            without_policy: wp,
        };
        soc.run_episode(env, 4, 25, None).unwrap().returns
    };
    let shared = run(None, &mut env);
    let own = run(Some(&plain), &mut env);
    // Agent 0 acts with the plain policy and agent 1 with the shared one: the returns are those
    // of running exactly that pair directly.
    let mut scratch = Scratch::default();
    let mut direct = eftb_baselines::runner::ActWith(
        |view: &eftb_baselines::runner::StepView, actions: &mut [eftb_api::Action]| {
            actions[0] = plain.act(0, &view.obs[0], &chars[0], None, &mut scratch);
            actions[1] = p.act(1, &view.obs[1], &chars[1], None, &mut scratch);
            Ok(())
        },
    );
    let expect = eftb_baselines::runner::run_episode(&mut env, 4, 25, &chars, &mut direct)
        .unwrap()
        .returns;
    assert_eq!(own, expect);
    // Without `without_policy` agent 0 acts with the shared policy, and the plain policy acts
    // differently, so agent 0's return is another one.
    let mut both_shared = eftb_baselines::runner::PolicyAgent::new(p);
    let expect = eftb_baselines::runner::run_episode(&mut env, 4, 25, &chars, &mut both_shared)
        .unwrap()
        .returns;
    assert_eq!(shared, expect);
    assert_ne!(shared[0], own[0]);
}

/// On a union of boxes inference starts in every box by default (`restarts = 1`): a single start
/// at the centre of the bounding box projects into the first box and stays there, since the gap
/// between the boxes is outside the space and a projected step never crosses it.
#[test]
fn inference_on_a_union_starts_in_every_box() {
    let p = policy();
    let union = CharacterSpace::from_json(
        r#"{"kind":"union","boxes":[{"low":[0.2,0.0],"high":[1.0,0.7]},{"low":[0.2,1.3],"high":[1.0,2.0]}]}"#,
        2,
    )
    .unwrap();
    assert_eq!(union.starts(), [vec![0.6, 0.35], vec![0.6, 1.65]]);
    let cfg = InferConfig {
        iterations: 300,
        lr: 2e-2,
        restarts: 1,
        ..InferConfig::default()
    };
    assert_eq!(cfg.starts(&union), 2);
    assert_eq!(
        InferConfig {
            restarts: 3,
            ..cfg.clone()
        }
        .starts(&union),
        4
    );
    for (k, c) in [[0.35, 1.5], [0.9, 1.8]].iter().enumerate() {
        let traj = observe(c, 300, 0.0, k as u64 + 11);
        let r = infer_character(p, 1, &traj, &union, &cfg, || {}).unwrap();
        assert!(union.contains(&r.character));
        assert_eq!(
            r.start, 1,
            "{c:?}: the second box's start wins ({:?})",
            r.character
        );
        assert!(
            r.character[1] >= 1.3,
            "{c:?} inferred in the wrong box: {:?}",
            r.character
        );
        // What the old single start found: the best fit inside the first box alone.
        let first = CharacterSpace::new_box(vec![0.2, 0.0], vec![1.0, 0.7]).unwrap();
        let r1 = infer_character(p, 1, &traj, &first, &cfg, || {}).unwrap();
        assert!(r.loglik > r1.loglik, "{c:?}: {} <= {}", r.loglik, r1.loglik);
        assert!(l1(&r.character, c) < l1(&r1.character, c));
    }
}

/// The errors-in-variables likelihood through `infer_character`: at noise 0 it gives the
/// default's result bit for bit on held-out characters; under noise it ascends another objective
/// (another estimate and log-likelihood) and stays in the space. (Whether it recovers characters
/// better is measured on driving in `results/eiv/`; on this toy neither likelihood does well
/// under noise, so no ordering is asserted.)
#[test]
fn eiv_through_inference_is_the_default_at_noise_0_and_differs_under_noise() {
    use eftb::eft::infer::LikelihoodKind;
    let p = policy();
    let sp = space();
    let chars = [[0.35, 1.5], [0.9, 0.3], [0.5, 0.7]];
    let fit = |c: &[f32], noise: f32, kind: LikelihoodKind, seed: u64| {
        let cfg = InferConfig {
            likelihood: kind,
            obs_noise: noise,
            ..InferConfig::default()
        };
        infer_character(p, 1, &observe(c, 300, noise, seed), &sp, &cfg, || {}).unwrap()
    };
    for (k, c) in chars.iter().enumerate() {
        let seed = 20 + k as u64;
        let a = fit(c, 0.0, LikelihoodKind::Default, seed);
        let b = fit(c, 0.0, LikelihoodKind::Eiv, seed);
        assert_eq!(a, b, "noise 0: eiv must be the default");
        let d = fit(c, 0.2, LikelihoodKind::Default, seed);
        let e = fit(c, 0.2, LikelihoodKind::Eiv, seed);
        assert!(sp.contains(&e.character), "{:?}", e.character);
        assert!(
            e.loglik != d.loglik && e.character != d.character,
            "noise 0.2: eiv {:?} {} vs default {:?} {}",
            e.character,
            e.loglik,
            d.character,
            d.loglik
        );
    }
}

/// A trajectory that says nothing of the character (a likelihood flat everywhere) is marked
/// `flat`, with the start point as its estimate, never passed off as an inference.
#[test]
fn a_flat_likelihood_is_marked_not_passed_off() {
    struct Flat;
    struct Zero;
    impl eftb_baselines::Likelihood for Zero {
        fn eval(&mut self, _: &[f32], grad: &mut [f32]) -> f32 {
            grad.fill(0.0);
            -1.0
        }
    }
    impl CharacterModel for Flat {
        fn character_dim(&self) -> usize {
            2
        }
        fn likelihood<'a>(
            &'a self,
            _: usize,
            _: &'a eftb_baselines::Trajectory,
            _: f32,
            _: DiscreteScore,
        ) -> Result<Box<dyn eftb_baselines::Likelihood + 'a>, String> {
            Ok(Box::new(Zero))
        }
    }
    let traj = observe(&[0.5, 0.8], 20, 0.0, 4);
    let r = infer_character(&Flat, 1, &traj, &space(), &InferConfig::default(), || {}).unwrap();
    assert!(r.flat);
    assert_eq!(r.character, space().starts()[0]);
    // A real policy's likelihood moves.
    let r = infer_character(policy(), 1, &traj, &space(), &InferConfig::default(), || {}).unwrap();
    assert!(!r.flat);
}

/// [`ChasePolicy`] with a one-value hidden state that counts the agent's real steps; it logs
/// every state it is handed, by agent.
struct CountingChase {
    seen: std::sync::Mutex<Vec<(usize, f32)>>,
}

impl Policy for CountingChase {
    fn algo(&self) -> &str {
        "counting-chase"
    }
    fn n_agents(&self) -> usize {
        2
    }
    fn obs_dim(&self, _agent: usize) -> usize {
        1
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
    ) -> eftb_api::Action {
        self.act_with_hidden(agent, obs, character, &mut [0.0], explore, scratch)
    }
    fn act_with_hidden(
        &self,
        agent: usize,
        obs: &[f32],
        character: &[f32],
        hidden: &mut [f32],
        _explore: Option<&mut dyn rand::RngCore>,
        scratch: &mut Scratch,
    ) -> eftb_api::Action {
        self.seen.lock().unwrap().push((agent, hidden[0]));
        hidden[0] += 1.0;
        ChasePolicy.act(agent, obs, character, None, scratch)
    }
    fn to_json(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
}

#[test]
fn future_thinking_imagines_from_a_fork_of_the_hidden_state() {
    // `fce`: the thinker (agent 0) assumes its own character [1] for agent 1, whose true one is
    // [0.5], so agent 1's action is predicted (from a fork) and agent 0 acts on the imagined
    // observation (from a fork). Only the real steps advance the states: every state a call
    // is handed on step t is t, twice a step for each agent (the real call, the imagined one).
    let sp = CharacterSpace::new_box(vec![0.0], vec![2.0]).unwrap();
    let policy = CountingChase {
        seen: Default::default(),
    };
    let horizon = 6;
    let soc = Society {
        policy: &policy,
        characters: vec![vec![1.0], vec![0.5]],
        thinkers: Thinkers::One,
        method: Method::Fce,
        imagination: &ExactImagination,
        space: &sp,
        infer: InferConfig::default(),
        observe_steps: 0,
        noise: 0.0,
        without_policy: None,
    };
    let plain = soc
        .run_episode(&mut Chase::new(horizon), 0, horizon, None)
        .unwrap();
    let seen = policy.seen.lock().unwrap();
    let expect: Vec<f32> = (0..horizon).flat_map(|t| [t as f32; 2]).collect();
    for a in 0..2 {
        let states: Vec<f32> = seen.iter().filter(|s| s.0 == a).map(|s| s.1).collect();
        assert_eq!(states, expect, "agent {a}");
    }
    drop(seen);
    // The memoryless chase policy thinks the same way: the hidden state changed nothing else.
    let memoryless = Society {
        policy: &ChasePolicy,
        ..soc
    };
    let same = memoryless
        .run_episode(&mut Chase::new(horizon), 0, horizon, None)
        .unwrap();
    assert_eq!(plain.returns, same.returns);
}
