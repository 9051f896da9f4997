//! A uniformly random policy on simple_spread earns the same mean per-agent return as it does
//! in mpe2 (reference recorded by `scripts/record_mpe2_fixtures.py`, 10000 episodes): our 95%
//! interval (10000 episodes, our own random stream and seeds) overlaps mpe2's.

use eftb_api::{conformance::CheckRng, Action, Env};
use eftb_mpe::{Kind, MpeConfig, MpeEnv};

#[test]
fn random_policy_return_matches_mpe2() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/random_policy_spread.json"
    );
    let reference: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let ref_mean = reference["mean"].as_f64().unwrap();
    let ref_se = reference["se"].as_f64().unwrap();
    let episodes = reference["episodes"].as_u64().unwrap() as usize;

    // Our 95% interval overlaps mpe2's: |difference| < 1.96 (se_ours + se_mpe2).
    let gap = |random: bool| {
        let (m, se) = mean_return(episodes, random);
        let gap = (m - ref_mean).abs() / (1.96 * (se + ref_se));
        eprintln!(
            "{} policy: ours {m:.3} +- {:.3}, mpe2 random {ref_mean:.3} +- {:.3} (gap / allowed = {gap:.2})",
            if random { "random" } else { "null" },
            1.96 * se,
            1.96 * ref_se
        );
        gap
    };
    let g = gap(true);
    assert!(g < 1.0, "the random-policy intervals do not overlap: {g}");
    // The comparison has teeth: a policy that never moves is told apart.
    let g = gap(false);
    assert!(g > 3.0, "the null policy was not told apart: {g}");
}

/// Mean over episodes of the per-agent episode return, and its standard error.
fn mean_return(episodes: usize, random: bool) -> (f64, f64) {
    let mut env = MpeEnv::new(MpeConfig::default_for(Kind::Spread));
    let n = env.n_agents();
    let mut rng = CheckRng::new(99);
    let mut per_episode = Vec::with_capacity(episodes);
    let mut actions = vec![Action::discrete(0); n];
    for ep in 0..episodes {
        env.reset(500_000 + ep as u64).unwrap();
        let mut total = 0.0f64;
        while !env.is_finished() {
            for a in actions.iter_mut() {
                a.discrete = Some(if random {
                    (rng.next_u64() % 5) as i32
                } else {
                    0
                });
            }
            env.step(&actions).unwrap();
            total += (0..n).map(|i| env.default_reward(i) as f64).sum::<f64>();
        }
        per_episode.push(total / n as f64);
    }
    let m = per_episode.iter().sum::<f64>() / episodes as f64;
    let var = per_episode.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (episodes - 1) as f64;
    (m, (var / episodes as f64).sqrt())
}
