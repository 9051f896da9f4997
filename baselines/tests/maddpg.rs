//! MADDPG and IDDPG: the Gumbel-softmax head's gradient, learning on `toy/line` (hybrid
//! actions), determinism, and the errors for what they cannot learn.

mod common;

use common::{line_random_return as random_return, line_return as eval};

use eftb_api::toy::LineWorld;
use eftb_api::{ActionSpace, BoxSpace, Env, EnvSpec};
use eftb_baselines::maddpg::{
    gumbel, gumbel_softmax_backward, gumbel_softmax_forward, Maddpg, MaddpgConfig,
};
use eftb_baselines::registry;
use eftb_baselines::runner::Characters;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// `sum_k w_k soft_k(logits)` for fixed Gumbel noise: the function whose gradient the
/// straight-through estimator passes back.
fn soft_objective(logits: &[f32], noise: &[f32], t: f32, mask: Option<&[bool]>, w: &[f32]) -> f64 {
    let n = logits.len();
    let (mut soft, mut hard) = (vec![0.0; n], vec![0.0; n]);
    gumbel_softmax_forward(logits, noise, t, mask, &mut soft, &mut hard);
    soft.iter()
        .zip(w)
        .map(|(s, w)| (*s as f64) * (*w as f64))
        .sum()
}

#[test]
fn gumbel_softmax_gradient_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for case in 0..40 {
        let n = 2 + case % 5;
        let t = [0.5f32, 1.0, 2.0][case % 3];
        let logits: Vec<f32> = (0..n).map(|_| rng.gen_range(-2.0..2.0)).collect();
        let noise: Vec<f32> = (0..n).map(|_| gumbel(&mut rng)).collect();
        let w: Vec<f32> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mask: Option<Vec<bool>> = (case % 4 == 3).then(|| (0..n).map(|k| k != 1).collect());
        let m = mask.as_deref();
        let (mut soft, mut hard) = (vec![0.0; n], vec![0.0; n]);
        gumbel_softmax_forward(&logits, &noise, t, m, &mut soft, &mut hard);
        // Forward: a one-hot at the arg-max of the soft sample, never on a masked choice.
        assert_eq!(hard.iter().filter(|&&h| h == 1.0).count(), 1);
        let k = hard.iter().position(|&h| h == 1.0).unwrap();
        assert!(soft.iter().all(|&s| s <= soft[k]));
        assert!(m.is_none_or(|m| m[k]) && (soft.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        let mut g = vec![0.0; n];
        gumbel_softmax_backward(&soft, t, &w, &mut g);
        let eps = 1e-2f32;
        for j in 0..n {
            let (mut up, mut dn) = (logits.clone(), logits.clone());
            up[j] += eps;
            dn[j] -= eps;
            let fd = (soft_objective(&up, &noise, t, m, &w)
                - soft_objective(&dn, &noise, t, m, &w))
                / (2.0 * eps as f64);
            assert!(
                (fd - g[j] as f64).abs() < 1e-3 + 1e-2 * fd.abs(),
                "case {case}, logit {j}: analytic {} vs finite difference {fd}",
                g[j]
            );
        }
        if let Some(m) = m {
            assert_eq!(g[1], 0.0, "a masked logit gets no gradient ({m:?})");
        }
    }
}

fn small() -> MaddpgConfig {
    MaddpgConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        learning_starts: 256,
        update_every: 1,
        ..MaddpgConfig::default()
    }
}

fn learns(centralised: bool, episodes: u64) {
    learns_with(small(), centralised, episodes);
}

fn learns_with(cfg: MaddpgConfig, centralised: bool, episodes: u64) {
    for seed in 0..3 {
        learns_from(cfg.clone(), centralised, episodes, seed);
    }
}

/// The share of the gap from random actions to the scripted policy a trained policy must close.
const GAP: f32 = 0.6;

/// `episodes` of training from `seed`: the trained policy closes [`GAP`] of the gap from random
/// actions to the scripted policy (`common::scripted_return`, same episodes, character
/// `[1, 0.1]`) and beats the untrained one.
fn learns_from(cfg: MaddpgConfig, centralised: bool, episodes: u64, seed: u64) {
    let mut env = LineWorld::new(2, 25);
    let mut l = Maddpg::new(env.spec(), Characters::Default, cfg, seed, centralised).unwrap();
    let untrained = eval(&l.policy, &mut env);
    let random = random_return(&mut env);
    for ep in 0..episodes {
        let r = l.train_episode(&mut env, ep, 25).unwrap();
        assert!(r.critic_loss.is_some_and(f32::is_finite) || r.updates == 0);
        assert!(r.extra.iter().all(|(_, v)| v.is_none_or(f32::is_finite)));
    }
    let trained = eval(&l.policy, &mut env);
    let scripted = common::scripted_return(&mut env, &vec![vec![vec![1.0, 0.1]; 2]; 20], 25);
    assert!(
        common::closes_gap(trained, random, scripted, GAP) && trained > untrained + 1.0,
        "seed {seed}: trained {trained}, untrained {untrained}, random {random}, scripted {scripted}"
    );
}

#[test]
fn maddpg_beats_untrained_and_random_on_toy_line() {
    learns(true, 60);
}

#[test]
fn iddpg_beats_untrained_and_random_on_toy_line() {
    learns(false, 60);
}

#[test]
fn maddpg_with_prioritized_replay_learns_too() {
    let cfg = MaddpgConfig {
        replay: eftb_baselines::per::ReplayKind::Prioritized,
        ..small()
    };
    learns_with(cfg, true, 60);
}

#[test]
fn prioritized_maddpg_is_deterministic_and_differs_from_uniform() {
    let run = |replay| {
        let mut env = LineWorld::new(2, 10);
        let cfg = MaddpgConfig {
            replay,
            batch_size: 16,
            learning_starts: 32,
            update_every: 1,
            ..MaddpgConfig::default()
        };
        let mut l = Maddpg::new(env.spec(), Characters::Default, cfg, 3, true).unwrap();
        for ep in 0..6 {
            let r = l.train_episode(&mut env, ep, 10).unwrap();
            assert!(r.critic_loss.is_some_and(f32::is_finite) || r.updates == 0);
        }
        l.policy.units[0].actor.params.clone()
    };
    use eftb_baselines::per::ReplayKind;
    let per = run(ReplayKind::Prioritized);
    assert_eq!(per, run(ReplayKind::Prioritized));
    assert_ne!(per, run(ReplayKind::Uniform));
}

#[test]
fn training_is_deterministic_from_the_seed() {
    let run = |seed: u64, centralised: bool| {
        let mut env = LineWorld::new(2, 10);
        let cfg = MaddpgConfig {
            hidden: vec![16],
            batch_size: 8,
            learning_starts: 16,
            ..MaddpgConfig::default()
        };
        let mut l = Maddpg::new(env.spec(), Characters::Default, cfg, seed, centralised).unwrap();
        let recs: Vec<_> = (0..6)
            .map(|ep| l.train_episode(&mut env, ep, 10).unwrap())
            .collect();
        assert!(recs.last().unwrap().updates > 0);
        (
            l.policy.units[0].actor.params.clone(),
            l.critic(0).params.clone(),
            recs,
        )
    };
    for c in [true, false] {
        assert_eq!(run(7, c), run(7, c));
        assert_ne!(run(7, c).0, run(8, c).0);
    }
}

#[test]
fn parameter_sharing_gives_one_unit_per_team_or_per_agent() {
    let env = LineWorld::new(3, 10);
    let shared = Maddpg::new(
        env.spec(),
        Characters::Default,
        MaddpgConfig::default(),
        0,
        true,
    )
    .unwrap();
    assert_eq!(shared.n_units(), 1);
    // [o (4), id (3)] -> ... -> [u (1), boost one-hot (2)]
    assert_eq!(shared.policy.units[0].actor.input_dim(), 7);
    assert_eq!(shared.policy.units[0].act_dim(), 3);
    // MADDPG's critic: state (3 x 4) + every action (3 x 3) + id (3).
    assert_eq!(shared.critic(0).input_dim(), 12 + 9 + 3);
    let cfg = MaddpgConfig {
        share_params: false,
        agent_id: false,
        ..MaddpgConfig::default()
    };
    let own = Maddpg::new(env.spec(), Characters::Default, cfg, 0, false).unwrap();
    assert_eq!(own.n_units(), 3);
    // IDDPG's critic: own observation and action only.
    assert_eq!(own.critic(2).input_dim(), 4 + 3);
}

fn spec_with(action: ActionSpace) -> EnvSpec {
    let mut spec = LineWorld::new(2, 10).spec().clone();
    spec.agents[1].action = action;
    spec
}

#[test]
fn refuses_what_it_cannot_learn_naming_why() {
    for algo in ["maddpg", "iddpg"] {
        let entry = registry::find(algo).unwrap();
        let empty = spec_with(ActionSpace {
            continuous: None,
            discrete: None,
        });
        let e = entry.check_env(&empty).unwrap_err().to_string();
        assert!(
            e.contains("agent_1") && e.contains("no continuous and no discrete"),
            "{e}"
        );
        let e = Maddpg::new(
            &empty,
            Characters::Default,
            MaddpgConfig::default(),
            0,
            true,
        )
        .err()
        .unwrap()
        .to_string();
        assert!(
            e.contains("agent_1") && e.contains("no continuous and no discrete"),
            "{e}"
        );
        let unbounded = spec_with(ActionSpace::continuous(BoxSpace::unbounded(1)));
        let e = Maddpg::new(
            &unbounded,
            Characters::Default,
            MaddpgConfig::default(),
            0,
            false,
        )
        .err()
        .unwrap()
        .to_string();
        assert!(e.contains("unbounded"), "{e}");
        // An unknown --config key lists the keys; a bad value names its field and range.
        let read = |_: &str| -> Result<String, String> { Err("no files".into()) };
        let default = (entry.default_config)();
        let e =
            eftb_baselines::config::apply_overrides(algo, &default, &["epsilon=0.1".into()], &read)
                .unwrap_err()
                .to_string();
        assert!(
            e.contains("`epsilon`") && e.contains("gumbel_temperature"),
            "{e}"
        );
        let v = eftb_baselines::config::apply_overrides(algo, &default, &["tau=0".into()], &read)
            .unwrap();
        let e = (entry.check_config)(&v).unwrap_err().to_string();
        assert!(
            e.contains(algo) && e.contains("`tau`") && e.contains("(0, 1]"),
            "{e}"
        );
    }
}

#[test]
fn an_exploding_loss_stops_training_naming_the_loss_and_step() {
    use eftb_baselines::learner::{train, Budget, Progress, TrainContext};
    let mut env = LineWorld::new(2, 10);
    let cfg = MaddpgConfig {
        hidden: vec![16],
        batch_size: 8,
        learning_starts: 15,
        actor_lr: 1e38,
        critic_lr: 1e38,
        ..MaddpgConfig::default()
    };
    let mut l = Maddpg::new(env.spec(), Characters::Default, cfg, 0, true).unwrap();
    let ctx = TrainContext {
        seed: 0,
        max_steps: 10,
        characters: Characters::Default,
    };
    let mut seen = Vec::new();
    let budget = Budget {
        episodes: Some(50),
        frames: None,
    };
    let e = train(&mut l, &mut env, &ctx, budget, &mut |_, r| {
        seen.push(r.episode);
        Ok(Progress::Continue)
    })
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("maddpg") && e.contains("not finite") && e.contains("env step"),
        "{e}"
    );
    assert!(e.contains("_loss") || e.contains("grad_norm"), "{e}");
    // The episodes before the bad one reached the callback (the last good checkpoint).
    assert!(!seen.is_empty() && seen.len() < 50, "{seen:?}");
}
