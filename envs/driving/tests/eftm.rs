//! `driving/ring-eftm`, the authors' code as a scenario (issue 23, item 1): its spec, its
//! character space, and each reward component against a hand computation.

mod common;
use common::{act, params, place};

use eftb_api::{Env, Params};
use eftb_driving::{build, builtin};

#[test]
fn the_scenario_is_the_authors_setting() {
    let mut env = build("ring-eftm", &Params::new()).unwrap();
    env.reset(0).unwrap();
    let spec = env.spec().clone();
    assert_eq!(spec.id, "driving/ring-eftm");
    assert_eq!(spec.n_agents(), 1, "one learning vehicle");
    assert_eq!(
        env.vehicles().len(),
        21,
        "1 agent + 10 IDM + 10 lane-changing humans"
    );
    assert_eq!(spec.reward_components, ["R1@3.5", "R1@4.0", "R2", "R3"]);
    assert_eq!(spec.fixed_reward.as_deref(), Some("r_fail"));
    let a = &spec.agents[0];
    assert_eq!(a.observation.dim(), 14);
    assert_eq!(a.default_character, vec![0.0, 1.8, 0.3, 0.3]);
    let cont = a.action.continuous.as_ref().unwrap();
    assert_eq!(
        (cont.low[0], cont.high[0]),
        (-1.0, 1.0),
        "accel bounded at +-1"
    );
    assert_eq!(spec.max_steps, 3000);
    // One box per v*: c1 on the chosen v*'s component, 0 on the other.
    let space = env.character_space().unwrap();
    assert_eq!(space["kind"], "union");
    let boxes = space["boxes"].as_array().unwrap();
    assert_eq!(boxes.len(), 2);
    assert_eq!(boxes[0]["low"], serde_json::json!([1.5, 0.0, 0.1, 0.1]));
    assert_eq!(boxes[0]["high"], serde_json::json!([2.1, 0.0, 0.5, 0.5]));
    assert_eq!(boxes[1]["low"], serde_json::json!([0.0, 1.5, 0.1, 0.1]));
    assert_eq!(boxes[1]["high"], serde_json::json!([0.0, 2.1, 0.5, 0.5]));
    // The paper's scenario declares no space of its own and keeps its three components.
    let ring = build("ring", &Params::new()).unwrap();
    assert!(ring.character_space().is_none());
    assert_eq!(ring.spec().reward_components, ["R1", "R2", "R3"]);
    // The humans' desired speeds come from the authors' lists.
    let cfg = builtin("ring-eftm").unwrap();
    assert_eq!(cfg.idm.v0_values, vec![3.0, 3.2, 3.4, 3.6, 3.8]);
    assert_eq!(cfg.idm.lc_v0_values, vec![3.5, 3.7, 3.9]);
}

#[test]
fn r1_per_target_speed_and_r2_match_hand_computation() {
    // One lane, 300 m: ego (agent 0) at 100 m, 3 m/s; follower (agent 1) at 90 m, 4 m/s.
    let p = params(&[
        ("lanes", "1"),
        ("agents", "2"),
        ("idm_humans", "0"),
        ("lc_humans", "0"),
        ("placement", "uniform"),
    ]);
    let mut env = build("ring-eftm", &p).unwrap();
    place(&mut env, &[(0, 100.0, 3.0), (0, 90.0, 4.0)]);
    env.step(&[act(0.0, 0), act(0.0, 0)]).unwrap();
    let r = env.reward_components(0).to_vec();
    let r1_35 = 1.0 - (3.0f64 - 3.5).abs() / 3.5;
    let r1_40 = 1.0 - (3.0f64 - 4.0).abs() / 4.0;
    // After the step: gap 100.3 - 90.4 - 5 = 4.9 m; s* = 2 + 4 (1 + 1/2) = 8.
    let r2 = 1.0 - (8.0f64 / 4.9).powi(2);
    assert!(
        (r[0] as f64 - r1_35).abs() < 1e-6,
        "R1@3.5 {} vs {r1_35}",
        r[0]
    );
    assert!(
        (r[1] as f64 - r1_40).abs() < 1e-6,
        "R1@4.0 {} vs {r1_40}",
        r[1]
    );
    assert!((r[2] as f64 - r2).abs() < 1e-5, "R2 {} vs {r2}", r[2]);
    assert_eq!(r[3], 0.0, "no lane change, no R3");
    // The character picks v*: c = [0, c1, c2, c3] scores R1 at 4.0 only, exactly c . R.
    let c = [0.0f32, 1.8, 0.3, 0.3];
    let want = 1.8 * r1_40 + 0.3 * r2;
    assert!((env.reward_with(0, &c) as f64 - want).abs() < 1e-5);
    let c = [1.8f32, 0.0, 0.3, 0.3];
    let want = 1.8 * r1_35 + 0.3 * r2;
    assert!((env.reward_with(0, &c) as f64 - want).abs() < 1e-5);

    // At standstill the authors skip R1 (0, not 1 - v*/v* = 0 by accident of the formula).
    place(&mut env, &[(0, 100.0, 0.0), (0, 50.0, 0.0)]);
    env.step(&[act(-1.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(&env.reward_components(0)[..2], &[0.0, 0.0]);
}

#[test]
fn r3_is_130_times_the_headway_loss_and_r_fail_covers_every_unexecuted_command() {
    let p = params(&[
        ("lanes", "2"),
        ("agents", "3"),
        ("idm_humans", "0"),
        ("lc_humans", "0"),
        ("placement", "uniform"),
    ]);
    let mut env = build("ring-eftm", &p).unwrap();
    // Ego in lane 0 at 100 m behind a leader 25 m ahead moves into lane 1 behind a leader 10 m
    // ahead; everyone at 2 m/s, so the headways after the step are 25/300 and 10/300.
    place(
        &mut env,
        &[(0, 100.0, 2.0), (0, 125.0, 2.0), (1, 110.0, 2.0)],
    );
    env.step(&[act(0.0, 1), act(0.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(env.vehicles()[0].lane, 1, "the change happened");
    let (h_prev, h_cur) = (25.0f64 / 300.0, 10.0 / 300.0);
    let want = -130.0 * h_prev * (h_prev - h_cur);
    let r3 = env.reward_components(0)[3] as f64;
    assert!((r3 - want).abs() < 1e-5, "R3 {r3} vs {want}");
    assert_eq!(env.fixed_reward(0), 0.0);
    // Into more room: no R3.
    place(
        &mut env,
        &[(0, 100.0, 2.0), (0, 110.0, 2.0), (1, 140.0, 2.0)],
    );
    env.step(&[act(0.0, 1), act(0.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(env.vehicles()[0].lane, 1);
    assert_eq!(env.reward_components(0)[3], 0.0);
    // A command off the road is not executed: -0.3, as the authors' penalty has it.
    place(
        &mut env,
        &[(0, 100.0, 2.0), (0, 110.0, 2.0), (1, 140.0, 2.0)],
    );
    env.step(&[act(0.0, -1), act(0.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(env.vehicles()[0].lane, 0);
    assert!((env.fixed_reward(0) - -0.3).abs() < 1e-7);
    assert_eq!(env.fixed_reward(1), 0.0, "no command, no penalty");
}

#[test]
fn bad_target_speeds_and_characters_are_refused_naming_the_field() {
    for (v, what) in [
        ("0", "(0, 5] m/s"),
        ("3.5,6", "(0, 5] m/s"),
        ("3.5,3.5", "distinct"),
        ("-1", "(0, 5] m/s"),
    ] {
        let e = build("ring-eftm", &params(&[("v_star_values", v)]))
            .err()
            .unwrap_or_else(|| panic!("v_star_values={v} accepted"))
            .to_string();
        assert!(e.contains("v_star_values") && e.contains(what), "{v}: {e}");
    }
    let e = build("ring", &params(&[("v_star_values", "3.5")]))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("v_star_values") && e.contains("eftm"), "{e}");
    let e = build(
        "ring-eftm",
        &params(&[("default_character", "1.8,0.3,0.3")]),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("default_character") && e.contains('4'), "{e}");
    // Three target speeds: five components, one box each, the default on the last.
    let env = build("ring-eftm", &params(&[("v_star_values", "3.6,3.7,3.8")])).unwrap();
    assert_eq!(
        env.spec().reward_components,
        ["R1@3.6", "R1@3.7", "R1@3.8", "R2", "R3"]
    );
    assert_eq!(
        env.spec().agents[0].default_character,
        vec![0.0, 0.0, 1.8, 0.3, 0.3]
    );
    assert_eq!(
        env.character_space().unwrap()["boxes"]
            .as_array()
            .unwrap()
            .len(),
        3
    );
}
