//! QMIX, VDN and IQL: the two-step game of Rashid et al. (2018, Fig. 1) as a small backend
//! (QMIX finds 8, VDN settles for 7), action masks, the mixer's monotonicity and its gradients
//! by finite differences, learning on mpe/simple_spread, determinism from the seed and
//! clear errors on bad input.

use eftb_api::{Action, ActionSpace, AgentSpec, AgentStatus, BoxSpace, DiscreteSpace, Env};
use eftb_api::{EnvError, EnvSpec};
use eftb_baselines::learner::{train, Budget, Progress};
use eftb_baselines::qmix::{greedy, Mixer, MixerCache, MixerKind, Qmix, QmixConfig, QmixPolicy};
use eftb_baselines::runner::{run_episode, ActWith, PolicyAgent};
use eftb_baselines::{Characters, EpisodeRecord, Learner, LearnerError, Policy, TrainContext};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------- the two-step game backend

/// Two agents, two actions each. State 0: agent 0's action picks state 1 (matrix A: every joint
/// action pays 7) or state 2 (matrix B: [[0, 1], [1, 8]]); the second step pays and ends the
/// episode. Observations and the global state are the one-hot state; each agent is paid half
/// of the payoff, so the team return is the payoff. With `masked`, agent 1 may only take
/// action 0 in state 0 (its action there changes nothing) and in state 2 (then B's best is 1
/// and the optimum is A's 7); `step` refuses a masked action.
#[derive(Clone)]
struct TwoStep {
    spec: EnvSpec,
    masked: bool,
    state: usize,
    steps: usize,
    payoff: f32,
}

impl TwoStep {
    fn new(masked: bool) -> Self {
        let agent = |k: usize| {
            AgentSpec::new(
                format!("agent_{k}"),
                "agent",
                BoxSpace::uniform(3, 0.0, 1.0),
                ActionSpace::discrete(DiscreteSpace::new(2)),
                vec![1.0],
            )
        };
        Self {
            spec: EnvSpec::new(
                "test/two_step",
                vec![agent(0), agent(1)],
                ["payoff"],
                2,
                0.99,
            )
            .with_global_state_dim(3),
            masked,
            state: 0,
            steps: 0,
            payoff: 0.0,
        }
    }
}

impl Env for TwoStep {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    fn reset(&mut self, _seed: u64) -> Result<(), EnvError> {
        (self.state, self.steps, self.payoff) = (0, 0, 0.0);
        Ok(())
    }
    fn set_state(&mut self, _state: &serde_json::Value) -> Result<(), EnvError> {
        Ok(())
    }
    fn state(&self) -> serde_json::Value {
        serde_json::json!({ "state": self.state, "steps": self.steps })
    }
    fn step(&mut self, actions: &[Action]) -> Result<(), EnvError> {
        if self.steps >= 2 {
            return Err(EnvError::EpisodeFinished);
        }
        self.check_actions(actions)?;
        self.check_mask(actions)?;
        let a: Vec<usize> = actions
            .iter()
            .map(|x| x.discrete.unwrap() as usize)
            .collect();
        if self.steps == 0 {
            self.state = 1 + a[0];
            self.payoff = 0.0;
        } else {
            self.payoff = if self.state == 1 {
                7.0
            } else {
                [[0.0, 1.0], [1.0, 8.0]][a[0]][a[1]]
            };
        }
        self.steps += 1;
        Ok(())
    }
    fn observe(&self, _agent: usize, out: &mut [f32]) {
        eftb_api::one_hot(self.state, 3, out);
    }
    fn global_state(&self, out: &mut [f32]) {
        eftb_api::one_hot(self.state, 3, out);
    }
    fn action_mask(&self, agent: usize, out: &mut [bool]) {
        out.fill(true);
        if self.masked && agent == 1 && self.state != 1 {
            out[1] = false;
        }
    }
    fn reward_components(&self, _agent: usize) -> &[f32] {
        std::slice::from_ref(&self.payoff)
    }
    fn fixed_reward(&self, _agent: usize) -> f32 {
        // Each agent gets half: reward = c . (payoff) + fixed with c = 1 is the payoff, so
        // take the other half back here.
        -0.5 * self.payoff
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
        Action::discrete(0)
    }
    fn fork(&self) -> Box<dyn Env> {
        Box::new(self.clone())
    }
    fn step_count(&self) -> usize {
        self.steps
    }
}

/// The team return of one greedy episode of `policy`, choosing among the allowed actions.
fn greedy_team_return(policy: &QmixPolicy, env: &mut TwoStep) -> f32 {
    let mut scratch = eftb_baselines::Scratch::default();
    let mut agent = ActWith(
        |view: &eftb_baselines::runner::StepView, acts: &mut [Action]| {
            for (i, a) in acts.iter_mut().enumerate() {
                let t = policy.team_q(i);
                scratch.input.clear();
                t.input(&view.obs[i], i, &mut scratch.input);
                let q = t.net.forward(&scratch.input, 1, &mut scratch.cache);
                let mut mask = vec![true; 2];
                view.env.action_mask(i, &mut mask);
                *a = t.grid.action(greedy(q, &t.grid, &mask));
            }
            Ok(())
        },
    );
    let chars = vec![vec![1.0]; 2];
    let out = run_episode(env, 0, 2, &chars, &mut agent).unwrap();
    out.returns.iter().sum()
}

/// Uniform exploration throughout (as in the paper's two-step experiment), no reward
/// standardisation, fast target updates.
fn two_step_config(mixer: MixerKind) -> QmixConfig {
    QmixConfig {
        epsilon_start: 1.0,
        epsilon_finish: 1.0,
        standardise_rewards: false,
        target_update_interval: 10,
        hidden: vec![32],
        lr: 2e-3,
        ..QmixConfig::for_mixer(mixer)
    }
}

fn train_two_step(mixer: MixerKind, masked: bool, episodes: usize, seed: u64) -> Qmix {
    let mut env = TwoStep::new(masked);
    let mut learner = Qmix::build(
        env.spec(),
        Characters::Default,
        two_step_config(mixer),
        seed,
    )
    .unwrap();
    let ctx = TrainContext {
        seed,
        max_steps: 2,
        characters: Characters::Default,
    };
    let budget = Budget {
        episodes: Some(episodes),
        frames: None,
    };
    train(&mut learner, &mut env, &ctx, budget, &mut |_, _| {
        Ok(Progress::Continue)
    })
    .unwrap();
    learner
}

#[test]
fn two_step_game_qmix_finds_8_vdn_settles_for_7() {
    for seed in [1, 2] {
        let qmix = train_two_step(MixerKind::Qmix, false, 700, seed);
        let vdn = train_two_step(MixerKind::Vdn, false, 700, seed);
        let mut env = TwoStep::new(false);
        assert_eq!(
            greedy_team_return(&qmix.policy, &mut env),
            8.0,
            "qmix seed {seed}"
        );
        assert_eq!(
            greedy_team_return(&vdn.policy, &mut env),
            7.0,
            "vdn seed {seed}"
        );
    }
}

#[test]
fn masked_actions_are_never_taken_and_leave_the_max() {
    // `step` refuses a masked action, so training itself checks that none is chosen; with the
    // masked 8 out of the max, state 2 is worth 1 and QMIX must go for A's 7.
    let qmix = train_two_step(MixerKind::Qmix, true, 700, 3);
    let mut env = TwoStep::new(true);
    assert_eq!(greedy_team_return(&qmix.policy, &mut env), 7.0);
    // The harness's evaluator asks the policy for masked choices (`act_masked`): the same.
    let mut agent = PolicyAgent::new(&qmix.policy);
    let out = run_episode(&mut env, 0, 2, &[vec![1.0], vec![1.0]], &mut agent).unwrap();
    assert_eq!(out.returns.iter().sum::<f32>(), 7.0);
}

// ---------------------------------------------------------------- the mixer

fn random_mixer(seed: u64) -> (Mixer, Vec<f32>, Vec<f32>, usize) {
    let (m, sd, batch) = (3, 5, 4);
    let mixer = Mixer::new(MixerKind::Qmix, m, sd, 8, 16, seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q: Vec<f32> = (0..batch * m).map(|_| rng.gen_range(-3.0..3.0)).collect();
    let s: Vec<f32> = (0..batch * sd).map(|_| rng.gen_range(-1.0..1.0)).collect();
    (mixer, q, s, batch)
}

#[test]
fn mixer_is_monotonic_in_every_agent_utility() {
    for seed in 0..20 {
        let (mixer, q, s, batch) = random_mixer(seed);
        let mut cache = MixerCache::default();
        let mut out = Vec::new();
        mixer.forward(&q, &s, batch, &mut cache, &mut out);
        let mut grad = vec![0.0; mixer.n_params()];
        let mut dq = vec![0.0; q.len()];
        mixer.backward(&mut cache, &vec![1.0; batch], &mut grad, &mut dq);
        assert!(dq.iter().all(|&d| d >= 0.0), "seed {seed}: {dq:?}");
        // And directly: raising one utility never lowers Q_tot.
        for k in 0..q.len() {
            let mut q2 = q.clone();
            q2[k] += 0.5;
            let mut out2 = Vec::new();
            mixer.forward(&q2, &s, batch, &mut cache, &mut out2);
            assert!(out2[k / 3] >= out[k / 3] - 1e-5, "seed {seed} k {k}");
        }
    }
}

#[test]
fn mixer_backward_matches_finite_differences() {
    let (mut mixer, q, s, batch) = random_mixer(7);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let w: Vec<f32> = (0..batch).map(|_| rng.gen_range(-1.0..1.0)).collect();
    // L = sum_b w_b Q_tot_b
    let loss = |mx: &Mixer, q: &[f32]| -> f64 {
        let mut c = MixerCache::default();
        let mut out = Vec::new();
        mx.forward(q, &s, batch, &mut c, &mut out);
        out.iter().zip(&w).map(|(a, b)| (a * b) as f64).sum()
    };
    let mut cache = MixerCache::default();
    let mut out = Vec::new();
    mixer.forward(&q, &s, batch, &mut cache, &mut out);
    let mut grad = vec![0.0; mixer.n_params()];
    let mut dq = vec![0.0; q.len()];
    mixer.backward(&mut cache, &w, &mut grad, &mut dq);
    let h = 1e-2f32;
    let close = |a: f64, n: f64, what: &str| {
        assert!(
            (a - n).abs() <= 2e-2 * n.abs().max(a.abs()) + 2e-3,
            "{what}: analytic {a}, numeric {n}"
        );
    };
    for k in 0..q.len() {
        let (mut qp, mut qm) = (q.clone(), q.clone());
        qp[k] += h;
        qm[k] -= h;
        let n = (loss(&mixer, &qp) - loss(&mixer, &qm)) / (2.0 * h as f64);
        close(dq[k] as f64, n, &format!("dq[{k}]"));
    }
    // Every parameter of every hypernetwork (the four nets, in gradient order).
    let mut at = 0;
    let mut checked = 0;
    for net in 0..4 {
        let np = mixer.mlps()[net].n_params();
        for p in (0..np).step_by(7) {
            let orig = mixer.mlps()[net].params[p];
            mixer.mlps_mut()[net].params[p] = orig + h;
            let lp = loss(&mixer, &q);
            mixer.mlps_mut()[net].params[p] = orig - h;
            let lm = loss(&mixer, &q);
            mixer.mlps_mut()[net].params[p] = orig;
            let n = (lp - lm) / (2.0 * h as f64);
            close(grad[at + p] as f64, n, &format!("net {net} param {p}"));
            checked += 1;
        }
        at += np;
    }
    assert!(checked > 50);
    // VDN: the sum, dQ/dq = 1.
    let vdn = Mixer::new(MixerKind::Vdn, 3, 0, 8, 16, 0);
    let mut out = Vec::new();
    vdn.forward(&q, &[], batch, &mut cache, &mut out);
    assert!((out[0] - (q[0] + q[1] + q[2])).abs() < 1e-6);
}

// ---------------------------------------------------------------- simple_spread

fn spread() -> eftb_mpe::MpeEnv {
    eftb_mpe::make(eftb_mpe::Kind::Spread, &Default::default()).unwrap()
}

/// Mean per-agent return of `policy` (deterministic) over `n` evaluation episodes.
fn eval(policy: &dyn Policy, n: u64) -> f32 {
    let mut env = spread();
    let chars: Vec<Vec<f32>> = env
        .spec()
        .agents
        .iter()
        .map(|a| a.default_character.clone())
        .collect();
    let mut tot = 0.0;
    for k in 0..n {
        let mut agent = PolicyAgent::new(policy);
        tot += run_episode(&mut env, 1_000_000 + k, 25, &chars, &mut agent)
            .unwrap()
            .mean_return();
    }
    tot / n as f32
}

fn random_return(n: u64) -> f32 {
    let mut env = spread();
    let chars: Vec<Vec<f32>> = vec![env.spec().agents[0].default_character.clone(); 3];
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut tot = 0.0;
    for k in 0..n {
        let mut agent = ActWith(
            |view: &eftb_baselines::runner::StepView, acts: &mut [Action]| {
                for (i, a) in acts.iter_mut().enumerate() {
                    if view.active[i] {
                        *a = Action::discrete(rng.gen_range(0..5));
                    }
                }
                Ok(())
            },
        );
        tot += run_episode(&mut env, 1_000_000 + k, 25, &chars, &mut agent)
            .unwrap()
            .mean_return();
    }
    tot / n as f32
}

/// A CI-sized QMIX on simple_spread: short epsilon schedule, transitions batches, frequent
/// updates (the EPyMARL defaults need far more frames).
fn spread_config() -> QmixConfig {
    QmixConfig {
        epsilon_anneal_frames: 2500,
        batch_unit: eftb_baselines::qmix::BatchUnit::Transitions,
        batch_size: 32,
        update_interval: 2,
        target_update_interval: 100,
        lr: 1e-3,
        ..QmixConfig::for_mixer(MixerKind::Qmix)
    }
}

fn train_spread(config: QmixConfig, episodes: usize, seed: u64) -> (Qmix, Vec<EpisodeRecord>) {
    let mut env = spread();
    let mut learner = Qmix::build(env.spec(), Characters::Default, config, seed).unwrap();
    let ctx = TrainContext {
        seed,
        max_steps: 25,
        characters: Characters::Default,
    };
    let budget = Budget {
        episodes: Some(episodes),
        frames: None,
    };
    let mut recs = Vec::new();
    train(&mut learner, &mut env, &ctx, budget, &mut |_, r| {
        recs.push(r.clone());
        Ok(Progress::Continue)
    })
    .unwrap();
    (learner, recs)
}

/// A scripted simple_spread team that knows the task: agent `i` covers landmark `i`, steering
/// (discrete moves) toward where the landmark is relative to where its velocity carries it
/// half a second on, and holding still within 0.05 of it. Its mean per-agent return over the
/// evaluation episodes.
fn scripted_return(n: u64) -> f32 {
    let mut env = spread();
    let chars: Vec<Vec<f32>> = vec![env.spec().agents[0].default_character.clone(); 3];
    let mut tot = 0.0;
    for k in 0..n {
        let mut agent = ActWith(
            |view: &eftb_baselines::runner::StepView, acts: &mut [Action]| {
                for (i, a) in acts.iter_mut().enumerate() {
                    if !view.active[i] {
                        continue;
                    }
                    // [vel (2), pos (2), landmark - pos (3 x 2), ...]
                    let o = &view.obs[i];
                    let dx = o[4 + 2 * i] - 0.5 * o[0];
                    let dy = o[5 + 2 * i] - 0.5 * o[1];
                    *a = Action::discrete(if dx.abs().max(dy.abs()) < 0.05 {
                        0
                    } else if dx.abs() >= dy.abs() {
                        if dx < 0.0 {
                            1
                        } else {
                            2
                        }
                    } else if dy < 0.0 {
                        3
                    } else {
                        4
                    });
                }
                Ok(())
            },
        );
        tot += run_episode(&mut env, 1_000_000 + k, 25, &chars, &mut agent)
            .unwrap()
            .mean_return();
    }
    tot / n as f32
}

/// The share of the gap from random actions to the scripted team a trained QMIX must close.
const GAP: f32 = 0.2;

/// Three training seeds: each trained QMIX closes [`GAP`] of the gap from random actions to
/// the scripted team ([`scripted_return`], the same episodes) and beats its untrained self.
/// At this CI budget (300 episodes, 7,500 frames) QMIX closes 0.39, 0.39 and 0.23 of it
/// (seeds 0, 1, 2; random -27.2, scripted -13.2 per agent).
#[test]
fn qmix_learns_simple_spread_beyond_random_and_its_untrained_self() {
    let random = random_return(20);
    let scripted = scripted_return(20);
    for seed in 0..3 {
        let untrained =
            Qmix::build(spread().spec(), Characters::Default, spread_config(), seed).unwrap();
        let before = eval(&untrained.policy, 20);
        let (learner, _) = train_spread(spread_config(), 300, seed);
        let after = eval(&learner.policy, 20);
        assert!(
            after - random >= GAP * (scripted - random),
            "seed {seed}: trained {after}, random {random}, scripted {scripted}"
        );
        // (An untrained seed may already beat random by chance: seed 1 starts at -23.4.)
        assert!(
            after > before,
            "seed {seed}: trained {after} vs untrained {before}"
        );
    }
}

/// QMIX's update runs on one thread (no rayon in it): what must hold is that the seed alone
/// decides the run, and that another seed gives another run.
#[test]
fn the_seed_alone_decides_the_run() {
    let run = |seed: u64| {
        let (l, recs) = train_spread(spread_config(), 40, seed);
        (recs, l.policy.to_json().to_string())
    };
    let (r1, p1) = run(5);
    let (r2, p2) = run(5);
    assert!(r1.iter().any(|r| r.updates > 0));
    assert_eq!(r1, r2);
    assert_eq!(p1, p2);
    let (r3, p3) = run(6);
    assert_ne!(p1, p3, "another seed, other weights");
    assert_ne!(r1, r3, "another seed, other episodes");
}

// ---------------------------------------------------------------- bad input

fn config_error(r: Result<Qmix, LearnerError>) -> String {
    match r {
        Err(e @ LearnerError::Config { .. }) => e.to_string(),
        Err(e) => panic!("expected a config error, got {e}"),
        Ok(_) => panic!("expected a config error"),
    }
}

#[test]
fn bad_input_is_a_clear_error() {
    let ring = eftb_driving::build("ring", &Default::default()).unwrap();
    let spec = spread().spec().clone();
    let c = |f: fn(&mut QmixConfig)| {
        let mut c = QmixConfig::default();
        f(&mut c);
        c
    };
    let e = config_error(Qmix::build(
        ring.spec(),
        Characters::Default,
        c(|c| c.levels = Some(0)),
        0,
    ));
    assert!(e.contains("`levels`") && e.contains(">= 1"), "{e}");
    let e = config_error(Qmix::build(
        &spec,
        Characters::Default,
        c(|c| c.levels = Some(7)),
        0,
    ));
    assert!(e.contains("`levels`") && e.contains("no continuous"), "{e}");
    for f in [
        (|c: &mut QmixConfig| c.epsilon_start = 1.5) as fn(&mut QmixConfig),
        |c| c.epsilon_finish = -0.1,
    ] {
        let e = config_error(Qmix::build(&spec, Characters::Default, c(f), 0));
        assert!(e.contains("epsilon_") && e.contains("[0, 1]"), "{e}");
    }
    let e = config_error(Qmix::build(
        ring.spec(),
        Characters::Default,
        c(|c| c.levels = Some(400)),
        0,
    ));
    assert!(e.contains("max_actions"), "{e}");
    // The registry's check names the algorithm and the field too.
    let entry = eftb_baselines::registry::find("vdn").unwrap();
    let mut v = (entry.default_config)();
    v["epsilon_start"] = serde_json::json!(2.0);
    let e = (entry.check_config)(&v).unwrap_err().to_string();
    assert!(e.starts_with("vdn config `epsilon_start`"), "{e}");
}

#[test]
fn ring_grid_is_7_levels_by_3_lanes() {
    let ring = eftb_driving::build("ring", &Default::default()).unwrap();
    let l = Qmix::build(ring.spec(), Characters::Default, QmixConfig::default(), 0).unwrap();
    let g = &l.policy.teams[0].grid;
    assert_eq!(g.n_actions(), 21);
    let b = ring.spec().agents[0].action.continuous.clone().unwrap();
    let acts: Vec<Action> = (0..21).map(|a| g.action(a)).collect();
    assert_eq!(acts[0], Action::new(vec![b.low[0]], Some(-1)));
    assert_eq!(acts[2], Action::new(vec![b.low[0]], Some(1)));
    assert_eq!(acts[20], Action::new(vec![b.high[0]], Some(1)));
    for a in &acts {
        ring.spec().agents[0].action.check(0, a).unwrap();
    }
}

#[test]
fn a_non_finite_td_loss_stops_training_naming_it() {
    // An absurd learning rate blows the Q values up within a few updates.
    let cfg = QmixConfig {
        lr: 1e30,
        ..spread_config()
    };
    let mut env = spread();
    let mut learner = Qmix::build(env.spec(), Characters::Default, cfg, 0).unwrap();
    let ctx = TrainContext {
        seed: 0,
        max_steps: 25,
        characters: Characters::Default,
    };
    let mut good = 0;
    let err = train(
        &mut learner,
        &mut env,
        &ctx,
        Budget {
            episodes: Some(200),
            frames: None,
        },
        &mut |_, _| {
            good += 1;
            Ok(Progress::Continue)
        },
    )
    .unwrap_err();
    let e = err.to_string();
    assert!(matches!(err, LearnerError::NonFinite { .. }), "{e}");
    assert!(e.contains("critic_loss") && e.contains("qmix"), "{e}");
    assert!(good < 200, "{e}");
    assert!(learner.updates() > 0);
}

#[test]
fn greedy_and_random_choices_skip_masked_actions() {
    let grid = eftb_baselines::qmix::ActionGrid {
        action: eftb_baselines::team::ActionLayout {
            continuous: None,
            discrete: Some(DiscreteSpace::new(3)),
        },
        levels: 0,
    };
    let mask = [true, false, true];
    assert_eq!(greedy(&[1.0, 9.0, 3.0], &grid, &mask), 2);
    assert_eq!(greedy(&[1.0, 9.0, 3.0], &grid, &[]), 1);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let picks: Vec<usize> = (0..200)
        .map(|_| eftb_baselines::qmix::random_action(&grid, &mask, &mut rng))
        .collect();
    assert!(picks.iter().all(|&a| a != 1));
    assert!(picks.contains(&0) && picks.contains(&2));
}

#[test]
fn prioritized_replay_trains_over_episodes_and_transitions() {
    use eftb_baselines::per::ReplayKind;
    use eftb_baselines::qmix::BatchUnit;
    for (mixer, unit) in [
        (MixerKind::Qmix, BatchUnit::Episodes),
        (MixerKind::Qmix, BatchUnit::Transitions),
        (MixerKind::None, BatchUnit::Transitions),
    ] {
        let run = |replay| {
            let mut env = spread();
            let cfg = QmixConfig {
                replay,
                batch_unit: unit,
                batch_size: 4,
                update_interval: 5,
                buffer_episodes: 6,
                // Holds 4 episodes of 25 steps (the batch) but not 5: it wraps.
                buffer_transitions: 120,
                ..QmixConfig::for_mixer(mixer)
            };
            let mut l = Qmix::build(env.spec(), Characters::Default, cfg, 5).unwrap();
            let mut losses = Vec::new();
            for ep in 0..10 {
                let r = l.train_episode(&mut env, ep, 25).unwrap();
                assert!(r.critic_loss.is_some_and(f32::is_finite) || r.updates == 0);
                losses.extend(r.critic_loss);
            }
            assert!(!losses.is_empty(), "{mixer:?} {unit:?}: no update");
            l.policy.teams[0].net.params.clone()
        };
        // The FIFO wraps (6 episodes, 120 transitions) and stays drawable; same seed, same bits.
        let per = run(ReplayKind::Prioritized);
        assert_eq!(per, run(ReplayKind::Prioritized), "{mixer:?} {unit:?}");
        assert_ne!(per, run(ReplayKind::Uniform), "{mixer:?} {unit:?}");
    }
}

#[test]
fn two_step_game_qmix_with_prioritized_replay_still_finds_8() {
    let mut env = TwoStep::new(false);
    let cfg = QmixConfig {
        replay: eftb_baselines::per::ReplayKind::Prioritized,
        ..two_step_config(MixerKind::Qmix)
    };
    let mut learner = Qmix::build(env.spec(), Characters::Default, cfg, 1).unwrap();
    let ctx = TrainContext {
        seed: 1,
        max_steps: 2,
        characters: Characters::Default,
    };
    let budget = Budget {
        episodes: Some(700),
        frames: None,
    };
    train(&mut learner, &mut env, &ctx, budget, &mut |_, _| {
        Ok(Progress::Continue)
    })
    .unwrap();
    assert_eq!(greedy_team_return(&learner.policy, &mut env), 8.0);
}
