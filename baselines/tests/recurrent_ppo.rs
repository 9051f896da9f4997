//! MAPPO's and IPPO's recurrent actor and critic (`agent = "rnn"`, issue 26) on `toy/memory`,
//! the task no memoryless agent can solve: each agent must name at the last step a cue it saw
//! only at the first. The recurrent variant learns it; the MLP variant, trained the same way,
//! stays at the memoryless ceiling `1 / cues`. Fixed seeds, three per learner. Also: a loaded
//! recurrent policy acts as the trained one, and bad recurrent settings are refused by key.

mod common;

use common::memory;
use eftb_api::toy::MemoryWorld;
use eftb_api::Env;
use eftb_baselines::mappo::{Mappo, MappoConfig};
use eftb_baselines::rnn::AgentKind;
use eftb_baselines::{Characters, Learner, Policy, TrainContext};

const CUES: usize = 4;
const DELAY: usize = 3;

fn config(agent: AgentKind) -> MappoConfig {
    MappoConfig {
        agent,
        data_chunk_length: DELAY + 1,
        hidden: vec![32, 32],
        n_envs: 16,
        epochs: 4,
        actor_lr: 3e-3,
        critic_lr: 3e-3,
        ..MappoConfig::default()
    }
}

fn ctx(seed: u64) -> TrainContext {
    TrainContext {
        seed,
        max_steps: DELAY + 1,
        characters: Characters::Default,
    }
}

fn trained(centralised: bool, agent: AgentKind, seed: u64, iterations: usize) -> f32 {
    let mut env = MemoryWorld::new(2, CUES, DELAY);
    let spec = env.spec().clone();
    let mut learner =
        Mappo::build(&spec, Characters::Default, config(agent), centralised, seed).unwrap();
    for _ in 0..iterations {
        learner.train_iteration(&mut env, &ctx(seed)).unwrap();
    }
    assert_eq!(learner.policy.is_recurrent(), agent == AgentKind::Rnn);
    memory::recall(&learner.policy, &mut env, DELAY + 1)
}

#[test]
fn the_rnn_actor_remembers_the_cue_where_the_mlp_actor_cannot() {
    let ceiling = 1.0 / CUES as f32;
    std::thread::scope(|s| {
        let runs: Vec<_> = [true, false]
            .into_iter()
            .flat_map(|c| (0..3).map(move |seed| (c, seed)))
            .map(|(c, seed)| {
                s.spawn(move || {
                    let rnn = trained(c, AgentKind::Rnn, seed, ITERATIONS);
                    let mlp = trained(c, AgentKind::Mlp, seed, ITERATIONS);
                    (c, seed, rnn, mlp)
                })
            })
            .collect();
        let results: Vec<_> = runs.into_iter().map(|h| h.join().unwrap()).collect();
        for &(c, seed, rnn, mlp) in &results {
            let algo = if c { "mappo" } else { "ippo" };
            eprintln!("{algo} seed {seed}: rnn {rnn:.3}, mlp {mlp:.3}");
        }
        for (c, seed, rnn, mlp) in results {
            let algo = if c { "mappo" } else { "ippo" };
            // The MLP cannot beat the ceiling beyond sampling noise of 200 x 2 answers.
            assert!(mlp < ceiling + 0.08, "{algo} seed {seed}: mlp {mlp}");
            assert!(rnn >= 0.7, "{algo} seed {seed}: rnn {rnn} (mlp {mlp})");
        }
    });
}

/// 300 iterations of 16 episodes (4,800 episodes). Some seeds settle with one agent naming
/// three of the four cues (recall 0.76): still three times the memoryless ceiling.
const ITERATIONS: usize = 300;

#[test]
fn a_loaded_recurrent_ppo_policy_acts_like_the_trained_one_and_bad_settings_are_refused() {
    let mut env = MemoryWorld::new(2, CUES, DELAY);
    let spec = env.spec().clone();
    for (algo, centralised) in [("mappo", true), ("ippo", false)] {
        let mut learner = Mappo::build(
            &spec,
            Characters::Default,
            config(AgentKind::Rnn),
            centralised,
            3,
        )
        .unwrap();
        for _ in 0..5 {
            learner.train_iteration(&mut env, &ctx(3)).unwrap();
        }
        let entry = eftb_baselines::registry::find(algo).unwrap();
        assert!(entry.has_recurrent_variant(), "{algo}");
        let loaded = (entry.load_policy)(&learner.policy.to_json()).unwrap();
        assert!(loaded.is_recurrent());
        assert_eq!(loaded.hidden_dim(1), 32);
        memory::acts_alike(&learner.policy, loaded.as_ref(), &mut env, DELAY + 1);
        // The MLP actor's JSON has no `rnn` part and no hidden state.
        let mlp = Mappo::build(
            &spec,
            Characters::Default,
            config(AgentKind::Mlp),
            centralised,
            3,
        )
        .unwrap();
        assert!(!mlp.policy.is_recurrent());
        assert!(!mlp.policy.to_json().to_string().contains("\"rnn\""));
        // A chunk longer than every trajectory is refused at the first update, by key.
        let long = MappoConfig {
            data_chunk_length: DELAY + 2,
            ..config(AgentKind::Rnn)
        };
        let mut l = Mappo::build(&spec, Characters::Default, long, centralised, 3).unwrap();
        let e = l
            .train_iteration(&mut env, &ctx(3))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("data_chunk_length") && e.contains(&format!("1..={}", DELAY + 1)),
            "{e}"
        );
        // Bad values by key, through the registry's check.
        let e = memory::refused(
            algo,
            serde_json::json!({"agent": "rnn", "data_chunk_length": 0}),
        );
        assert!(e.contains("data_chunk_length") && e.contains(">= 1"), "{e}");
        let e = memory::refused(algo, serde_json::json!({"agent": "lstm"}));
        assert!(e.contains("agent"), "{e}");
    }
}
