//! The contract's conformance checks, parameters and spaces of each scenario in both modes.

use eftb_api::{conformance, Action, Env, EnvError, Params};
use eftb_mpe::{scenarios, Kind, MpeConfig, MpeEnv};

fn build_err(s: &eftb_api::Scenario, p: &Params) -> EnvError {
    match s.build(p) {
        Ok(_) => panic!("{}: {p:?} was accepted", s.id),
        Err(e) => e,
    }
}

fn params(pairs: &[(&str, &str)]) -> Params {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

#[test]
fn every_scenario_conforms_in_both_modes() {
    for s in scenarios() {
        for cont in ["false", "true"] {
            let mut env = s.build(&params(&[("continuous_actions", cont)])).unwrap();
            conformance::check_all(env.as_mut(), 3);
        }
    }
    // A non-default shape too.
    let s = &scenarios()[2];
    let mut env = s
        .build(&params(&[("num_good", "2"), ("num_obstacles", "0")]))
        .unwrap();
    conformance::check_all(env.as_mut(), 5);
}

#[test]
fn spaces_agents_and_characters_are_mpe2s() {
    let spread = MpeEnv::new(MpeConfig::default_for(Kind::Spread));
    let s = spread.spec();
    assert_eq!(s.id, "mpe/simple_spread");
    let names: Vec<_> = s.agents.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["agent_0", "agent_1", "agent_2"]);
    assert!(s.agents.iter().all(|a| a.observation.dim() == 18));
    assert_eq!(s.agents[0].default_character, vec![0.5, 0.5]);
    assert_eq!(s.agents[0].action.discrete.unwrap().n, 5);
    assert_eq!(s.max_steps, 25);

    let adv = MpeEnv::new(MpeConfig::default_for(Kind::Adversary).continuous(true));
    let s = adv.spec();
    let names: Vec<_> = s.agents.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["adversary_0", "agent_0", "agent_1"]);
    let dims: Vec<_> = s.agents.iter().map(|a| a.observation.dim()).collect();
    assert_eq!(dims, [8, 10, 10]);
    let b = s.agents[1].action.continuous.as_ref().unwrap();
    assert_eq!((b.dim(), b.low[0], b.high[0]), (5, 0.0, 1.0));
    assert!(s.agents[1].action.discrete.is_none());

    let tag = MpeEnv::new(MpeConfig::default_for(Kind::Tag));
    let s = tag.spec();
    let names: Vec<_> = s.agents.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(
        names,
        ["adversary_0", "adversary_1", "adversary_2", "agent_0"]
    );
    let dims: Vec<_> = s.agents.iter().map(|a| a.observation.dim()).collect();
    assert_eq!(dims, [16, 16, 16, 14]);
    assert_eq!(s.reward_components, ["tag", "boundary"]);
}

#[test]
fn parameters_are_range_checked_and_unknown_keys_refused() {
    let spread = &scenarios()[0];
    let err = build_err(spread, &params(&[("N", "0")]));
    assert!(
        matches!(err, EnvError::InvalidParameter { ref name, .. } if name == "N"),
        "{err}"
    );
    let err = build_err(spread, &params(&[("local_ratio", "1.5")]));
    assert!(err.to_string().contains("local_ratio"), "{err}");
    assert!(err.to_string().contains("[0, 1]"), "{err}");
    let err = build_err(spread, &params(&[("num_good", "2")]));
    assert!(matches!(err, EnvError::UnknownParameter { .. }), "{err}");
    let err = build_err(&scenarios()[2], &params(&[("continuous_actions", "maybe")]));
    assert!(err.to_string().contains("continuous_actions"), "{err}");

    let env = spread
        .build(&params(&[
            ("N", "4"),
            ("local_ratio", "0.25"),
            ("max_cycles", "40"),
        ]))
        .unwrap();
    assert_eq!(env.n_agents(), 4);
    assert_eq!(env.spec().agents[0].observation.dim(), 24);
    assert_eq!(env.spec().agents[0].default_character, vec![0.75, 0.25]);
    assert_eq!(env.spec().max_steps, 40);
}

#[test]
fn bad_states_are_refused_by_field() {
    let mut env = MpeEnv::new(MpeConfig::default_for(Kind::Adversary));
    env.reset(1).unwrap();
    let good = env.state();

    let mut s = good.clone();
    s["goal"] = serde_json::json!(7);
    let err = env.set_state(&s).unwrap_err();
    assert!(
        matches!(err, EnvError::InvalidState { ref field, .. } if field == "goal"),
        "{err}"
    );

    let mut s = good.clone();
    s["agents"].as_array_mut().unwrap().pop();
    let err = env.set_state(&s).unwrap_err();
    assert!(err.to_string().contains("agents"), "{err}");

    let mut s = good.clone();
    s["scenario"] = serde_json::json!("mpe/simple_tag");
    assert!(env.set_state(&s).is_err());

    let mut s = good.clone();
    s["agents"][0]["speed"] = serde_json::json!(1.0);
    let err = env.set_state(&s).unwrap_err();
    assert!(err.to_string().contains("speed"), "{err}");

    // A refused state leaves the env as it was.
    assert_eq!(env.state(), good);
}

#[test]
fn null_action_is_no_op_force_and_step_requires_reset() {
    let mut env = MpeEnv::new(MpeConfig::default_for(Kind::Spread));
    assert_eq!(
        env.step(&[
            Action::discrete(0),
            Action::discrete(0),
            Action::discrete(0)
        ]),
        Err(EnvError::NotReset)
    );
    // Agents far apart at rest: the null action leaves them exactly where they are.
    let state = serde_json::json!({
        "step": 0,
        "agents": [
            {"pos": [-0.8, 0.0], "vel": [0.0, 0.0]},
            {"pos": [0.0, 0.8], "vel": [0.0, 0.0]},
            {"pos": [0.8, 0.0], "vel": [0.0, 0.0]}
        ],
        "landmarks": [{"pos": [0.0, 0.0]}, {"pos": [0.5, 0.5]}, {"pos": [-0.5, 0.5]}]
    });
    env.set_state(&state).unwrap();
    let nulls: Vec<_> = (0..3).map(|i| env.null_action(i)).collect();
    env.step(&nulls).unwrap();
    let after = env.world_state();
    assert_eq!(after.agents[0].pos, [-0.8, 0.0]);
    assert_eq!(after.agents[2].vel, [0.0, 0.0]);
    // Action 2 (right) for agent 0 gives force +5 in x: v = 0.5 after one step.
    env.step(&[
        Action::discrete(2),
        Action::discrete(0),
        Action::discrete(0),
    ])
    .unwrap();
    assert_eq!(env.world_state().agents[0].vel, [0.5, 0.0]);
}

/// Episode metrics: simple_spread's collisions and occupied landmarks, simple_tag's tags, each
/// counted by hand on placed states; the counts survive state() / set_state().
#[test]
fn episode_metrics_count_what_the_rewards_count() {
    let mut env = MpeEnv::new(MpeConfig::default_for(Kind::Spread));
    // Agents 0 and 1 overlap (sizes 0.15 each, 0.2 apart); agent 2 sits on landmark 0.
    let state = serde_json::json!({
        "step": 0,
        "agents": [
            {"pos": [-0.5, 0.0], "vel": [0.0, 0.0]},
            {"pos": [-0.3, 0.0], "vel": [0.0, 0.0]},
            {"pos": [0.6, 0.6], "vel": [0.0, 0.0]}
        ],
        "landmarks": [{"pos": [0.6, 0.6]}, {"pos": [0.9, -0.9]}, {"pos": [-0.9, 0.9]}]
    });
    env.set_state(&state).unwrap();
    let m = env.episode_metrics();
    assert_eq!(
        m,
        [
            ("collisions".to_string(), 0.0),
            ("occupied_landmarks".to_string(), 1.0)
        ]
    );
    let nulls: Vec<_> = (0..3).map(|i| env.null_action(i)).collect();
    env.step(&nulls).unwrap();
    // One touching pair: agents 0 and 1 each got collision component -1.
    assert_eq!(env.reward_components(0)[1], -1.0);
    assert_eq!(env.reward_components(2)[1], 0.0);
    assert_eq!(env.episode_metrics()[0].1, 1.0);
    let saved = env.state();
    assert_eq!(saved["contacts"], 1);
    env.reset(0).unwrap();
    assert_eq!(env.episode_metrics()[0].1, 0.0, "reset starts the count");
    env.set_state(&saved).unwrap();
    assert_eq!(env.episode_metrics()[0].1, 1.0, "set_state restores it");

    // simple_tag: adversaries 0 and 1 touch the good agent, adversary 2 is far away.
    let mut env = MpeEnv::new(MpeConfig::default_for(Kind::Tag));
    let state = serde_json::json!({
        "step": 0,
        "agents": [
            {"pos": [0.05, 0.0], "vel": [0.0, 0.0]},
            {"pos": [-0.05, 0.0], "vel": [0.0, 0.0]},
            {"pos": [0.9, 0.9], "vel": [0.0, 0.0]},
            {"pos": [0.0, 0.0], "vel": [0.0, 0.0]}
        ],
        "landmarks": [{"pos": [-0.8, -0.8]}, {"pos": [0.8, -0.8]}]
    });
    env.set_state(&state).unwrap();
    assert_eq!(env.episode_metrics(), [("tags".to_string(), 0.0)]);
    let nulls: Vec<_> = (0..4).map(|i| env.null_action(i)).collect();
    env.step(&nulls).unwrap();
    assert_eq!(
        env.reward_components(0)[0],
        20.0,
        "adversaries: +10 per tag"
    );
    assert_eq!(env.reward_components(3)[0], -20.0);
    assert_eq!(env.episode_metrics(), [("tags".to_string(), 2.0)]);

    // simple_adversary reports none.
    let mut env = MpeEnv::new(MpeConfig::default_for(Kind::Adversary));
    env.reset(0).unwrap();
    assert!(env.episode_metrics().is_empty());
}

/// The spaces' own check of a joint action (the contract's default `check_actions`).
fn spaces_check(env: &dyn Env, actions: &[Action]) -> Result<(), EnvError> {
    let agents = &env.spec().agents;
    if actions.len() != agents.len() {
        return Err(EnvError::ActionCount {
            expected: agents.len(),
            got: actions.len(),
        });
    }
    for (i, (a, s)) in actions.iter().zip(agents).enumerate() {
        s.action.check(i, a)?;
    }
    Ok(())
}

#[test]
fn the_fast_action_check_agrees_with_the_spaces() {
    for cont in [false, true] {
        let env = MpeEnv::new(MpeConfig::default_for(Kind::Spread).continuous(cont));
        let good: Vec<Action> = (0..3)
            .map(|i| {
                if cont {
                    Action::continuous(vec![0.0, 1.0, 0.25, 0.5, 1.0])
                } else {
                    Action::discrete(i + 2)
                }
            })
            .collect();
        let mut cases = vec![good.clone(), good[..2].to_vec()];
        let mut bad_values: Vec<Action> = vec![
            Action::discrete(-1),
            Action::discrete(5),
            Action::continuous(vec![0.5; 5]),
            Action::continuous(vec![0.5; 4]),
            Action::continuous(vec![f32::NAN, 0.0, 0.0, 0.0, 0.0]),
            Action::continuous(vec![0.0, 1.5, 0.0, 0.0, 0.0]),
            Action::continuous(vec![0.0, -0.1, 0.0, 0.0, 0.0]),
            Action::new(vec![0.5; 5], Some(1)),
            Action::new(vec![], None),
        ];
        for bad in bad_values.drain(..) {
            let mut joint = good.clone();
            joint[1] = bad;
            cases.push(joint);
        }
        let mut rejected = 0;
        for joint in &cases {
            let fast = env.check_actions(joint);
            assert_eq!(
                format!("{fast:?}"),
                format!("{:?}", spaces_check(&env, joint)),
                "continuous={cont}: {joint:?}"
            );
            rejected += usize::from(fast.is_err());
        }
        assert_eq!(env.check_actions(&good), Ok(()));
        // All but the well-formed joint action (and, in continuous mode, the in-range box).
        assert_eq!(rejected, if cont { 9 } else { 10 }, "continuous={cont}");
    }
}
