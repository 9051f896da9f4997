//! Recurrent agents (issue 26) on `toy/memory`, the task no memoryless agent can solve: each
//! agent must name at the last step a cue it saw only at the first. The `rnn` agent of QMIX,
//! VDN and IQL learns it; the MLP agent of the same learner, trained the same way, stays at the
//! memoryless ceiling `1 / cues`. Fixed seeds, three per learner.

mod common;

use common::memory;
use eftb_api::toy::MemoryWorld;
use eftb_api::Env;
use eftb_baselines::qmix::{AgentKind, MixerKind, Qmix, QmixConfig};
use eftb_baselines::{Characters, Policy};

const CUES: usize = 4;
const DELAY: usize = 3;

fn config(mixer: MixerKind, agent: AgentKind) -> QmixConfig {
    QmixConfig {
        agent,
        rnn_hidden_dim: 32,
        hidden: vec![32, 32],
        lr: 1e-3,
        epsilon_anneal_frames: 3_000,
        batch_size: 16,
        buffer_episodes: 2_000,
        target_update_interval: 50,
        ..QmixConfig::for_mixer(mixer)
    }
}

fn trained(mixer: MixerKind, agent: AgentKind, seed: u64, episodes: u64) -> f32 {
    let mut env = MemoryWorld::new(2, CUES, DELAY);
    let mut learner =
        Qmix::build(env.spec(), Characters::Default, config(mixer, agent), seed).unwrap();
    for e in 0..episodes {
        learner
            .train_episode(&mut env, eftb_api::seed::derive(seed, e), DELAY + 1)
            .unwrap();
    }
    assert_eq!(learner.policy.is_recurrent(), agent == AgentKind::Rnn);
    memory::recall(&learner.policy, &mut env, DELAY + 1)
}

#[test]
fn the_rnn_agent_remembers_the_cue_where_the_mlp_agent_cannot() {
    let ceiling = 1.0 / CUES as f32;
    std::thread::scope(|s| {
        let runs: Vec<_> = [MixerKind::Qmix, MixerKind::Vdn, MixerKind::None]
            .into_iter()
            .flat_map(|mixer| (0..3).map(move |seed| (mixer, seed)))
            .map(|(mixer, seed)| {
                s.spawn(move || {
                    let rnn = trained(mixer, AgentKind::Rnn, seed, 1_500);
                    let mlp = trained(mixer, AgentKind::Mlp, seed, 1_500);
                    (mixer, seed, rnn, mlp)
                })
            })
            .collect();
        for h in runs {
            let (mixer, seed, rnn, mlp) = h.join().unwrap();
            eprintln!("{} seed {seed}: rnn {rnn:.3}, mlp {mlp:.3}", mixer.algo());
            // The MLP cannot beat the ceiling beyond sampling noise of 200 x 2 answers.
            assert!(
                mlp < ceiling + 0.08,
                "{} seed {seed}: mlp {mlp}",
                mixer.algo()
            );
            assert!(
                rnn >= 0.8,
                "{} seed {seed}: rnn {rnn} (mlp {mlp})",
                mixer.algo()
            );
        }
    });
}

#[test]
fn a_loaded_rnn_policy_acts_like_the_trained_one_and_bad_configs_are_refused_by_key() {
    let mut env = MemoryWorld::new(2, CUES, DELAY);
    let mut learner = Qmix::build(
        env.spec(),
        Characters::Default,
        config(MixerKind::Qmix, AgentKind::Rnn),
        7,
    )
    .unwrap();
    for e in 0..60 {
        learner.train_episode(&mut env, e, DELAY + 1).unwrap();
    }
    let entry = eftb_baselines::registry::find("qmix").unwrap();
    let loaded = (entry.load_policy)(&learner.policy.to_json()).unwrap();
    assert!(loaded.is_recurrent());
    assert_eq!(loaded.hidden_dim(0), 32);
    // Same actions on every step of fresh episodes (the hidden state carried by the runner).
    memory::acts_alike(&learner.policy, loaded.as_ref(), &mut env, DELAY + 1);
    // The MLP policy has no hidden state; its JSON has no `rnn` part.
    let mlp = Qmix::build(
        env.spec(),
        Characters::Default,
        config(MixerKind::Qmix, AgentKind::Mlp),
        7,
    )
    .unwrap();
    assert!(!mlp.policy.is_recurrent());
    assert!(!mlp.policy.to_json().to_string().contains("\"rnn\""));

    let e = memory::refused(
        "qmix",
        serde_json::json!({"agent": "rnn", "batch_unit": "transitions"}),
    );
    assert!(e.contains("batch_unit") && e.contains("episodes"), "{e}");
    let e = memory::refused(
        "vdn",
        serde_json::json!({"agent": "rnn", "rnn_hidden_dim": 0}),
    );
    assert!(e.contains("rnn_hidden_dim") && e.contains(">= 1"), "{e}");
    let e = memory::refused("iql", serde_json::json!({"agent": "lstm"}));
    assert!(e.contains("agent"), "{e}");
    // A learner without a recurrent variant has no `agent` key: `--config agent=rnn` is
    // refused by name, with the keys it has.
    let td3 = eftb_baselines::registry::find("td3").unwrap();
    let e = eftb_baselines::config::apply_overrides(
        "td3",
        &(td3.default_config)(),
        &["agent=rnn".into()],
        &|_| Err("no files".into()),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("agent") && e.contains("actor_lr"), "{e}");
    for algo in ["qmix", "vdn", "iql"] {
        assert!(eftb_baselines::registry::find(algo)
            .unwrap()
            .has_recurrent_variant());
    }
    assert!(!eftb_baselines::registry::find("td3")
        .unwrap()
        .has_recurrent_variant());
}

#[test]
fn a_memoryless_policy_has_empty_states() {
    let td3 = eftb_baselines::td3::Td3::new(
        eftb_api::toy::LineWorld::new(2, 5).spec(),
        eftb_baselines::CharacterSpace::new_box(vec![0.0, 0.0], vec![1.0, 1.0]).unwrap(),
        eftb_baselines::td3::Td3Config::default(),
        0,
    )
    .unwrap();
    let p: &dyn Policy = &td3.policy;
    assert!(!p.is_recurrent());
    let m = eftb_baselines::Memory::for_policy(p);
    assert_eq!(m.n_agents(), 2);
    assert!(m.agent(0).is_empty() && m.agent(1).is_empty());
}
