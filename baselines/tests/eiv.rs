//! The errors-in-variables character likelihood of the TD3 actor: its gradient with respect to
//! the character against central differences (smooth and ReLU actors, several characters and
//! noise levels), and bit-for-bit the plain likelihood at noise 0; the categorical score of the
//! discrete part ([`DiscreteScore::Categorical`]) against central differences too.

use eftb_api::{Action, BoxSpace, DiscreteSpace};
use eftb_baselines::nn::{Activation, Mlp, MlpCache};
use eftb_baselines::policy::{CharacterModel, Likelihood, Trajectory};
use eftb_baselines::td3::{Exploration, Td3Policy, TeamActor};
use eftb_baselines::team::{ActionLayout, InputLayout, Teams};
use eftb_baselines::DiscreteScore;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const OBS: usize = 5;
const K: usize = 3;

/// A random two-agent policy (one team) with two continuous outputs and a discrete part, and a
/// trajectory of `t` steps of random observations with actions near the policy's own at `truth`.
fn fixture(hidden: Activation, seed: u64, t: usize) -> (Td3Policy, Trajectory) {
    let actor = Mlp::new(&[OBS + K, 12, 10, 3], hidden, Activation::Tanh, seed);
    let team = TeamActor {
        actor,
        input: InputLayout {
            obs_dim: OBS,
            id_dim: 0,
        },
        char_dim: K,
        action: ActionLayout {
            continuous: Some(BoxSpace::new(vec![-2.0, -1.0], vec![2.0, 1.0])),
            discrete: Some(DiscreteSpace::symmetric(1)),
        },
    };
    let policy = Td3Policy {
        algo: "eft".into(),
        teams: Teams {
            teams: vec![team],
            team_of: vec![0, 0],
        },
        exploration: Exploration {
            continuous: 0.1,
            proto: 0.6,
        },
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 50);
    let mut traj = Trajectory::new(OBS, 2, true);
    let truth = [0.4, 0.6, 0.5];
    let mut cache = MlpCache::default();
    for _ in 0..t {
        let o: Vec<f32> = (0..OBS).map(|_| rng.gen_range(-1.0..1.0)).collect();
        let mut a = policy.teams[0].act(&o, &truth, &mut cache);
        for v in a.continuous.iter_mut() {
            *v += rng.gen_range(-0.3..0.3);
        }
        traj.push(&o, &Action::new(a.continuous, a.discrete));
    }
    (policy, traj)
}

/// The paper's discrete penalty with weight `w`.
fn pen(w: f32) -> DiscreteScore {
    DiscreteScore::Penalty { weight: w }
}

/// Which ReLU units are on at character `c` over the whole trajectory (a central difference
/// across a kink is not a derivative: the Jacobian of a ReLU network jumps there).
fn pattern(p: &Td3Policy, traj: &Trajectory, c: &[f32]) -> Vec<bool> {
    let net = &p.teams[0].actor;
    let mut x = Vec::new();
    for r in 0..traj.len() {
        x.extend_from_slice(&traj.obs[r * OBS..(r + 1) * OBS]);
        x.extend_from_slice(c);
    }
    let mut cache = MlpCache::default();
    net.forward(&x, traj.len(), &mut cache);
    (1..net.n_layers())
        .flat_map(|l| {
            cache
                .activations(l)
                .iter()
                .map(|v| *v > 0.0)
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn eiv_gradient_matches_finite_differences() {
    // Checked and skipped comparisons per hidden activation (tanh, ReLU).
    let mut checked = [0; 2];
    let mut skipped = 0;
    for (hidden, seed) in [
        (Activation::Tanh, 1u64),
        (Activation::Relu, 2),
        (Activation::Relu, 3),
    ] {
        let (p, traj) = fixture(hidden, seed, 12);
        for s in [0.01f32, 0.1, 0.3, 1.0] {
            // The discrete penalty is piecewise linear in the proto-action: weight 0 here (its
            // gradient is the plain likelihood's, checked elsewhere).
            let mut lik = p.likelihood_eiv(1, &traj, 0.4, pen(0.0), s).unwrap();
            for c in [[0.2f32, 0.5, 0.8], [0.9, 0.1, 0.4], [0.5, 0.5, 0.5]] {
                let mut g = [0.0; K];
                lik.eval(&c, &mut g);
                let mut tmp = [0.0; K];
                for i in 0..K {
                    let eps = 2e-3f32;
                    let mut a = c;
                    a[i] += eps;
                    let mut b = c;
                    b[i] -= eps;
                    if hidden == Activation::Relu
                        && pattern(&p, &traj, &a) != pattern(&p, &traj, &b)
                    {
                        skipped += 1;
                        continue;
                    }
                    let fd = (lik.eval(&a, &mut tmp) as f64 - lik.eval(&b, &mut tmp) as f64)
                        / (2.0 * eps as f64);
                    let got = g[i] as f64;
                    assert!(
                        (fd - got).abs() < 2e-3 + 1e-2 * fd.abs(),
                        "{hidden:?} seed {seed} s {s} c {c:?} component {i}: fd {fd} vs {got}"
                    );
                    checked[usize::from(hidden == Activation::Relu)] += 1;
                }
            }
        }
    }
    // Every tanh comparison (1 actor x 4 noises x 3 characters x 3 components), and at least
    // half of the 72 ReLU ones (a pattern change over the 12 steps skips the rest).
    assert!(
        checked[0] == 36 && checked[1] >= 36 && checked[1] + skipped == 72,
        "checked {checked:?} (tanh, ReLU), {skipped} skipped"
    );
}

/// The categorical score of the discrete part is smooth in the proto-action: with it the
/// likelihood's gradient matches central differences, plain and errors-in-variables, at several
/// temperatures, where the penalty's is piecewise constant.
#[test]
fn categorical_gradient_matches_finite_differences() {
    let mut checked = 0;
    for seed in [5u64, 6] {
        let (p, traj) = fixture(Activation::Tanh, seed, 20);
        for sigma in [0.1f32, 0.4] {
            let cat = DiscreteScore::Categorical { sigma, weight: 1.0 };
            for noise in [0.0f32, 0.1] {
                let mut lik = p.likelihood_eiv(1, &traj, sigma, cat, noise).unwrap();
                for c in [[0.2f32, 0.5, 0.8], [0.9, 0.1, 0.4]] {
                    let mut g = [0.0; K];
                    lik.eval(&c, &mut g);
                    let mut tmp = [0.0; K];
                    for i in 0..K {
                        let eps = 1e-3f32;
                        let (mut a, mut b) = (c, c);
                        a[i] += eps;
                        b[i] -= eps;
                        let fd = (lik.eval(&a, &mut tmp) as f64 - lik.eval(&b, &mut tmp) as f64)
                            / (2.0 * eps as f64);
                        let got = g[i] as f64;
                        assert!(
                            (fd - got).abs() < 2e-3 + 1e-2 * fd.abs(),
                            "seed {seed} sigma {sigma} noise {noise} c {c:?} component {i}: fd {fd} vs {got}"
                        );
                        checked += 1;
                    }
                }
            }
        }
    }
    assert_eq!(checked, 2 * 2 * 2 * 2 * K);
    // The discrete term is there: the categorical changes the objective from the penalty's.
    let (p, traj) = fixture(Activation::Tanh, 5, 20);
    let mut a = p.likelihood(1, &traj, 0.4, pen(1.0)).unwrap();
    let mut b = p
        .likelihood(
            1,
            &traj,
            0.4,
            DiscreteScore::Categorical {
                sigma: 0.4,
                weight: 1.0,
            },
        )
        .unwrap();
    let c = [0.3f32, 0.3, 0.3];
    assert_ne!(a.eval(&c, &mut [0.0; K]), b.eval(&c, &mut [0.0; K]));
}

/// The variance term matters: with noise the EIV gradient differs from the one that keeps the
/// variance fixed at its current value (the part of d q / d c is not negligible here).
#[test]
fn eiv_moves_the_objective_and_its_gradient() {
    let (p, traj) = fixture(Activation::Tanh, 4, 30);
    let c = [0.3f32, 0.7, 0.2];
    let mut plain = p.likelihood(1, &traj, 0.4, pen(1.0)).unwrap();
    let mut eiv = p.likelihood_eiv(1, &traj, 0.4, pen(1.0), 0.2).unwrap();
    let (mut g0, mut g1) = ([0.0; K], [0.0; K]);
    let (f0, f1) = (plain.eval(&c, &mut g0), eiv.eval(&c, &mut g1));
    assert!(f1.is_finite() && f0 != f1, "{f0} vs {f1}");
    assert!(g0 != g1, "{g0:?} vs {g1:?}");
}

#[test]
fn eiv_at_zero_noise_is_the_plain_likelihood_bit_for_bit() {
    for (hidden, seed) in [(Activation::Relu, 5u64), (Activation::Tanh, 6)] {
        let (p, traj) = fixture(hidden, seed, 40);
        let mut plain = p.likelihood(1, &traj, 0.4, pen(1.0)).unwrap();
        let mut eiv = p.likelihood_eiv(1, &traj, 0.4, pen(1.0), 0.0).unwrap();
        for c in [[0.2f32, 0.5, 0.8], [0.9, 0.1, 0.4], [0.0, 1.0, 0.3]] {
            let (mut g0, mut g1) = ([0.0; K], [0.0; K]);
            let f0 = plain.eval(&c, &mut g0);
            let f1 = eiv.eval(&c, &mut g1);
            assert_eq!(f0.to_bits(), f1.to_bits());
            assert_eq!(g0.map(f32::to_bits), g1.map(f32::to_bits));
        }
    }
}

#[test]
fn eiv_refuses_a_bad_noise_and_a_model_without_a_jacobian() {
    let (p, traj) = fixture(Activation::Relu, 7, 3);
    for bad in [-0.1f32, f32::NAN, f32::INFINITY] {
        let err = p
            .likelihood_eiv(1, &traj, 0.4, pen(1.0), bad)
            .err()
            .unwrap();
        assert!(err.contains("finite std >= 0"), "{err}");
    }
    /// A character model that only scores actions.
    struct NoJacobian;
    impl CharacterModel for NoJacobian {
        fn character_dim(&self) -> usize {
            K
        }
        fn likelihood<'a>(
            &'a self,
            _: usize,
            _: &'a Trajectory,
            _: f32,
            _: DiscreteScore,
        ) -> Result<Box<dyn Likelihood + 'a>, String> {
            Err("unused".into())
        }
    }
    let err = NoJacobian
        .likelihood_eiv(1, &traj, 0.4, pen(1.0), 0.1)
        .err()
        .unwrap();
    assert!(err.contains("Jacobian") && err.contains("default"), "{err}");
}
