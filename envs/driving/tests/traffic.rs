//! The driving world checked against known traffic results and the contract (issue 3, (a)-(e)).

mod common;
use common::{act, params, place};

use eftb_api::conformance::{check_all, random_actions, CheckRng};
use eftb_api::Env;
use eftb_driving::models::Idm;
use eftb_driving::observation::{find_neighbours, SAME};
use eftb_driving::physics::boxes_intersect;
use eftb_driving::world::signed_wrap;
use eftb_driving::{build, builtin, ScenarioConfig, World};

fn speeds(w: &World) -> Vec<f64> {
    w.vehicles().iter().map(|v| v.speed).collect()
}

fn std_dev(x: &[f64]) -> f64 {
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64).sqrt()
}

/// 22 IDM humans on the single-lane ring, evenly spaced at speed `v`.
fn single_lane(noise: f64, initial_speed: f64) -> ScenarioConfig {
    let mut cfg = builtin("ring-single").unwrap();
    cfg.agents = 0;
    cfg.idm_humans = 22;
    cfg.idm.noise = noise;
    cfg.initial_speed = initial_speed;
    cfg
}

/// (a) Evenly spaced IDM vehicles started at the analytical uniform-flow equilibrium speed stay
/// there, without noise, for 3000 steps.
#[test]
fn idm_uniform_flow_equilibrium_holds() {
    let base = single_lane(0.0, 0.0);
    let idm = Idm::new(base.idm.v0_min, &base.idm);
    let gap = base.length / 22.0 - base.vehicle_length;
    let v_eq = idm.equilibrium_speed(gap);
    // The equilibrium solves 1 - (v/v0)^4 = ((s0 + v T) / gap)^2.
    let lhs = 1.0 - (v_eq / 30.0).powi(4);
    let rhs = ((2.0 + v_eq) / gap).powi(2);
    assert!(
        (lhs - rhs).abs() < 1e-9 && v_eq > 3.0 && v_eq < 3.6,
        "v_eq = {v_eq}"
    );

    let mut w = World::new(single_lane(0.0, v_eq), 5);
    for _ in 0..3000 {
        w.step(None);
        for s in speeds(&w) {
            assert!(
                (s - v_eq).abs() < 1e-6,
                "speed {s} left the equilibrium {v_eq}"
            );
        }
    }
    // Still evenly spaced, and the safety layer never had to act.
    let mut pos: Vec<f64> = w.vehicles().iter().map(|v| v.position).collect();
    pos.sort_by(f64::total_cmp);
    for k in 0..pos.len() {
        let d = (pos[(k + 1) % pos.len()] - pos[k]).rem_euclid(base.length);
        assert!((d - base.length / 22.0).abs() < 1e-6, "spacing {d}");
    }
    assert!(w.vehicles().iter().all(|v| v.interventions == 0));
}

/// (b) Sugiyama et al. (2008): 22 IDM vehicles on a 230 m single lane, with noise, develop
/// stop-and-go waves: the spread of speeds grows far above its start and near-stops appear.
#[test]
fn sugiyama_ring_develops_stop_and_go_waves() {
    let base = single_lane(0.0, 0.0);
    let v_eq = Idm::new(30.0, &base.idm).equilibrium_speed(230.0 / 22.0 - 5.0);
    let mut w = World::new(single_lane(0.2, v_eq), 11);
    let start = std_dev(&speeds(&w));
    assert!(start < 1e-9);
    let mut late_spread = 0.0f64;
    let mut late_min = f64::INFINITY;
    for t in 0..3500 {
        w.step(None);
        if t >= 2500 {
            let s = speeds(&w);
            late_spread = late_spread.max(std_dev(&s));
            late_min = late_min.min(s.iter().cloned().fold(f64::INFINITY, f64::min));
        }
    }
    assert!(late_spread > 1.5, "speed spread only {late_spread}");
    assert!(late_min < 0.3, "no near-stop (min speed {late_min})");
    // Waves, not a slowdown: the mean speed stays well above zero and vehicles still move.
    let mean = speeds(&w).iter().sum::<f64>() / 22.0;
    assert!(mean > 1.0, "mean speed {mean}");
    // And without noise the same start stays uniform (the waves come from the instability).
    let mut calm = World::new(single_lane(0.0, v_eq), 11);
    for _ in 0..3500 {
        calm.step(None);
    }
    assert!(std_dev(&speeds(&calm)) < 1e-6);
}

/// Brute-force overlap check of every pair of bodies, with parry2d, in the ring's chart.
fn overlapping_pairs(w: &World) -> Vec<(usize, usize)> {
    let c = w.config();
    let h = (
        (c.vehicle_length * 0.5) as f32,
        (c.vehicle_width * 0.5) as f32,
    );
    let n = w.vehicles().len();
    let mut out = Vec::new();
    for i in 0..n {
        let (xi, yi) = w.chart_pose(i);
        for j in i + 1..n {
            let (xj, yj) = w.chart_pose(j);
            let dx = signed_wrap(xj - xi, c.length);
            if boxes_intersect((0.0, yi as f32), h, (dx as f32, yj as f32), h) {
                out.push((i, j));
            }
        }
    }
    out
}

fn random_steps_without_overlap(name: &str, extra: &[(&str, &str)], steps: usize, seed: u64) {
    let mut p = vec![("horizon", "3000")];
    p.extend_from_slice(extra);
    let mut env = build(name, &params(&p)).unwrap();
    let mut rng = CheckRng::new(seed);
    env.reset(seed).unwrap();
    let (mut lane_changes, mut refusals) = (0usize, 0usize);
    for t in 0..steps {
        if env.is_finished() {
            env.reset(seed + t as u64).unwrap();
        }
        let a = random_actions(&env, &mut rng);
        env.step(&a).unwrap();
        if t % 10 == 0 {
            // Rapier's own broad + narrow phase agrees (no contact).
            let c = env.rapier_contacts();
            assert!(
                c.is_empty(),
                "{name}: step {t}: rapier reports contact {c:?}"
            );
        }
        let w = env.world().unwrap();
        let bad = overlapping_pairs(w);
        assert!(bad.is_empty(), "{name}: step {t}: bodies overlap: {bad:?}");
        assert!(
            w.touching().is_empty(),
            "{name}: step {t}: contact reported"
        );
        for (i, v) in w.vehicles().iter().enumerate() {
            lane_changes += (v.lane_change != 0) as usize;
            refusals += v.lane_change_failed as usize;
            if i < env.n_agents() {
                assert!(!env.status(i).terminated);
            }
        }
    }
    let interventions = (0..env.n_agents())
        .map(|i| env.interventions(i))
        .sum::<u64>();
    // The random policy really exercised lane changes, refusals and the safety layer.
    assert!(
        lane_changes > steps / 50,
        "{name}: only {lane_changes} lane changes"
    );
    assert!(
        refusals > steps * env.n_agents() / 50,
        "{name}: only {refusals} refusals"
    );
    assert!(interventions > 0, "{name}: the safety layer never acted");
}

/// (c) 100,000 steps of random actions with the safety layer on: no two bodies ever overlap.
#[test]
fn random_actions_never_overlap_with_the_safety_layer() {
    random_steps_without_overlap("ring", &[], 100_000, 3);
}

/// (c') The same with humans in the mix (IDM and MOBIL), and a tight ring.
#[test]
fn random_actions_with_humans_never_overlap() {
    random_steps_without_overlap("ring-humans", &[("warmup_steps", "100")], 20_000, 4);
    random_steps_without_overlap(
        "ring",
        &[
            ("length", "150"),
            ("lanes", "3"),
            ("agents", "21"),
            ("lane_change_time", "0"),
        ],
        20_000,
        5,
    );
}

/// Without the safety layer random driving crashes, and the crash ends the episode.
#[test]
fn without_the_safety_layer_random_driving_crashes() {
    let mut env = build("ring", &params(&[("safety", "false")])).unwrap();
    env.reset(1).unwrap();
    let mut rng = CheckRng::new(1);
    let mut steps = 0;
    while !env.is_finished() {
        let a = random_actions(&env, &mut rng);
        env.step(&a).unwrap();
        steps += 1;
        // The step's contact test, the brute-force parry check and rapier's pipeline agree.
        let own = env.world().unwrap().touching().to_vec();
        assert_eq!(own, overlapping_pairs(env.world().unwrap()), "step {steps}");
        assert_eq!(own, env.rapier_contacts(), "step {steps}");
    }
    assert!(env.status(0).terminated, "no crash in {steps} steps");
    assert!(env.vehicles().iter().any(|v| v.collided));
    assert!(!overlapping_pairs(env.world().unwrap()).is_empty());
}

/// (d) A lane change into an occupied gap is refused and costs r_fail; so is one off the road;
/// a free gap is accepted at no cost.
#[test]
fn lane_change_into_an_occupied_gap_is_refused_with_r_fail() {
    let p = params(&[("lanes", "2"), ("agents", "3"), ("placement", "uniform")]);
    let mut env = build("ring", &p).unwrap();
    // Agent 0 in lane 0 at 100 m; agent 1 alongside in lane 1 (2 m ahead); agent 2 far away.
    place(
        &mut env,
        &[(0, 100.0, 2.0), (1, 102.0, 2.0), (1, 200.0, 2.0)],
    );
    env.step(&[act(0.0, 1), act(0.0, 0), act(0.0, 1)]).unwrap();
    assert_eq!(
        env.vehicles()[0].lane,
        0,
        "the change into the occupied gap happened"
    );
    assert!((env.fixed_reward(0) - -0.3).abs() < 1e-7);
    // Agent 2 asked for lane 2, which does not exist: refused too.
    assert_eq!(env.vehicles()[2].lane, 1);
    assert!((env.fixed_reward(2) - -0.3).abs() < 1e-7);
    assert_eq!(env.fixed_reward(1), 0.0);

    // A gap that is free geometrically but too short for the follower's speed is refused too:
    // agent 1 behind in lane 1 at 5 m/s, 6.5 m behind (gap 1.5 m < the room it needs).
    place(
        &mut env,
        &[(0, 100.0, 0.0), (1, 93.5, 5.0), (1, 200.0, 2.0)],
    );
    env.step(&[act(0.0, 1), act(0.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(env.vehicles()[0].lane, 0);
    assert!((env.fixed_reward(0) - -0.3).abs() < 1e-7);

    // A free gap: accepted, no r_fail, and the vehicle moves sideways over lane_change_time.
    place(
        &mut env,
        &[(0, 100.0, 2.0), (1, 140.0, 2.0), (1, 200.0, 2.0)],
    );
    env.step(&[act(0.0, 1), act(0.0, 0), act(0.0, 0)]).unwrap();
    let v = &env.vehicles()[0];
    assert_eq!((v.lane, v.lane_change), (1, 1));
    assert_eq!(env.fixed_reward(0), 0.0);
    assert!(v.lateral > 0.0 && v.lateral < 1.0, "lateral {}", v.lateral);
    // A command during the manoeuvre is ignored, not refused.
    env.step(&[act(0.0, -1), act(0.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(env.vehicles()[0].lane, 1);
    assert_eq!(env.fixed_reward(0), 0.0);
    for _ in 0..20 {
        env.step(&[act(0.0, 0), act(0.0, 0), act(0.0, 0)]).unwrap();
    }
    assert_eq!(env.vehicles()[0].lateral, 1.0);
}

/// (e) Each reward component equals a hand-computed value on constructed situations.
#[test]
fn reward_components_match_hand_computation() {
    // One lane, 300 m: ego (agent 0) at 100 m, 3 m/s; follower (agent 1) at 90 m, 4 m/s.
    let p = params(&[("lanes", "1"), ("agents", "2"), ("placement", "uniform")]);
    let mut env = build("ring", &p).unwrap();
    place(&mut env, &[(0, 100.0, 3.0), (0, 90.0, 4.0)]);
    env.step(&[act(0.0, 0), act(0.0, 0)]).unwrap();
    // After the step: ego 3 m/s at 100.3, follower 4 m/s at 90.4: gap 100.3 - 90.4 - 5 = 4.9 m.
    let r = env.reward_components(0);
    let r1 = 1.0 - (3.0f64 - 3.5).abs() / 3.5;
    // s* = s0 + v_f (t* + (v_f - v) / (2 sqrt(a b))) = 2 + 4 (1 + 1/2) = 8.
    let r2 = 1.0 - (8.0f64 / 4.9).powi(2);
    assert!((r[0] as f64 - r1).abs() < 1e-6, "R1 {} vs {r1}", r[0]);
    assert!((r[1] as f64 - r2).abs() < 1e-5, "R2 {} vs {r2}", r[1]);
    assert_eq!(r[2], 0.0, "no lane change, no R3");
    assert_eq!(env.fixed_reward(0), 0.0);
    assert_eq!(env.interventions(0) + env.interventions(1), 0);
    // Combined with a character: c . R + r_fail.
    let c = [1.75f32, 0.3, 0.3];
    let want = 1.75 * r1 + 0.3 * r2;
    assert!((env.reward_with(0, &c) as f64 - want).abs() < 1e-5);

    // R2 is floored at -5: a follower at 5 m/s only 1 m behind.
    place(&mut env, &[(0, 100.0, 0.0), (0, 94.0, 0.0)]);
    env.step(&[act(0.0, 0), act(3.0, 0)]).unwrap();
    // Follower 0.3 m/s, gap 0.97 m: s* = 2 + 0.3 (1 + 0.3/2) = 2.345; 1 - (2.345/0.97)^2 < -4.
    let gap: f64 = 100.0 - (94.0 + 0.03) - 5.0;
    let s_star: f64 = 2.0 + 0.3 * (1.0 + 0.3 / 2.0);
    let want = (1.0 - (s_star / gap).powi(2)).max(-5.0);
    assert!((env.reward_components(0)[1] as f64 - want).abs() < 1e-4);
    place(&mut env, &[(0, 100.0, 0.0), (0, 94.0, 5.0)]);
    env.step(&[act(0.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(env.reward_components(0)[1], -5.0, "R2 not floored");
    let p = params(&[("lanes", "2"), ("agents", "3"), ("placement", "uniform")]);
    let mut env = build("ring", &p).unwrap();

    // R3: ego (agent 0) in lane 0 at 100 m behind a leader 25 m ahead (gap 25 - 5 = 20 m)
    // changes into lane 1 behind a leader 10 m ahead (gap 5 m): less room, so R3 < 0.
    place(
        &mut env,
        &[(0, 100.0, 2.0), (0, 125.0, 2.0), (1, 110.0, 2.0)],
    );
    env.step(&[act(0.0, 1), act(0.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(env.vehicles()[0].lane_change, 1);
    let before = 20.0 / 300.0;
    let after = 5.0 / 300.0;
    let r3 = before * (after - before);
    let r = env.reward_components(0);
    assert!((r[2] as f64 - r3).abs() < 1e-6, "R3 {} vs {r3}", r[2]);
    assert!((r[0] as f64 - (1.0 - 1.5 / 3.5)).abs() < 1e-6);
    // The only follower in the new lane is agent 2 going around the ring, 285 m back: R2 = 0.
    assert_eq!(r[1], 0.0);
    // A change into more room costs nothing.
    place(
        &mut env,
        &[(0, 100.0, 2.0), (0, 110.0, 2.0), (1, 140.0, 2.0)],
    );
    env.step(&[act(0.0, 1), act(0.0, 0), act(0.0, 0)]).unwrap();
    assert_eq!(env.vehicles()[0].lane_change, 1);
    assert_eq!(env.reward_components(0)[2], 0.0);
}

/// The observation: 14 values in [-1, 1], the documented normalisation and missing-neighbour
/// convention, and the same code path as the public `observation_from_neighbours`.
#[test]
fn observation_layout_and_missing_neighbours() {
    let p = params(&[("lanes", "3"), ("agents", "3"), ("placement", "uniform")]);
    let mut env = build("ring", &p).unwrap();
    // Ego in lane 0 (no right lane); leader in lane 1 20 m ahead; follower in lane 0 10 m behind.
    place(
        &mut env,
        &[(0, 100.0, 2.0), (1, 120.0, 3.0), (0, 90.0, 4.0)],
    );
    let mut o = vec![0.0f32; 14];
    env.observe(0, &mut o);
    let l = 300.0f32;
    assert!((o[0] - 0.4).abs() < 1e-6); // 2 / 5
    assert!((o[1] - 0.2).abs() < 1e-6); // left leader dv (3 - 2) / 5
    assert!((o[7] - 15.0 / l).abs() < 1e-6); // left leader gap 20 - 5
                                             // Left follower: the same vehicle going around the ring: 280 m behind.
    assert!((o[10] - 275.0 / l).abs() < 1e-5);
    // Same lane: follower 10 m behind (gap 5) at 4 m/s, and it is also the leader around.
    assert!((o[5] - 0.4).abs() < 1e-6);
    assert!((o[11] - 5.0 / l).abs() < 1e-6);
    assert!((o[8] - 285.0 / l).abs() < 1e-5);
    // Right lane does not exist: dv = 0, dp = 0.
    assert_eq!((o[3], o[9], o[6], o[12]), (0.0, 0.0, 0.0, 0.0));
    assert_eq!(o[13], 0.0);
    // Agent 1 in lane 1: its right lane (0) exists, its left lane (2) is empty: dv 0, dp 1.
    env.observe(1, &mut o);
    assert_eq!((o[1], o[7], o[4], o[10]), (0.0, 1.0, 0.0, 1.0));
    assert!((o[13] - 0.5).abs() < 1e-6);
    for i in 0..3 {
        env.observe(i, &mut o);
        assert!(o.iter().all(|v| (-1.0..=1.0).contains(v)));
    }
    // One code path: the public function over the other vehicles' states gives the same values.
    let states = env.vehicle_states();
    let others: Vec<_> = states[1..].to_vec();
    let mut o2 = vec![0.0f32; 14];
    eftb_driving::observation_from_neighbours(&env.road(), &states[0], &others, &mut o2);
    env.observe(0, &mut o);
    assert_eq!(o, o2);
    // The authors' one-step D: move the others kinematically, rebuild the ego's observation.
    let road = env.road();
    let moved: Vec<_> = others
        .iter()
        .map(|s| road.advance(s, 1.0, 0, 0.1))
        .collect();
    eftb_driving::observation_from_neighbours(&road, &states[0], &moved, &mut o2);
    let nb = find_neighbours(&road, &states[0], moved.iter().copied().enumerate());
    assert!((nb.follower[SAME].unwrap().gap - (5.0 - 0.1 * 4.1)).abs() < 1e-9);
    // The imagined observation: my speed and lane as now; the follower 0.41 m closer (it sped
    // up to 4.1 m/s), the left leader 0.31 m farther (3.1 m/s); nothing else moved.
    assert_eq!((o2[0], o2[13]), (o[0], o[13]));
    assert!(
        (o2[11] - ((5.0 - 0.41) / 300.0) as f32).abs() < 1e-6,
        "{}",
        o2[11]
    );
    assert!(
        (o2[7] - ((15.0 + 0.31) / 300.0) as f32).abs() < 1e-6,
        "{}",
        o2[7]
    );
    assert!((o2[5] - (4.1 - 2.0) / 5.0).abs() < 1e-6);
    assert_eq!((o2[3], o2[9], o2[6], o2[12]), (0.0, 0.0, 0.0, 0.0));
    // The kinematic capability is this same computation, with both others predicted.
    let kin = env
        .kinematic()
        .expect("the driving world offers the kinematic D");
    let predicted = [(1, act(1.0, 0)), (2, act(1.0, 0))];
    let mut o3 = vec![0.0f32; 14];
    kin.imagine_kinematic(0, &predicted, &mut o3).unwrap();
    assert_eq!(o3, o2);
    // Not predicted: the others keep their speed, so only their travel moves the gaps.
    kin.imagine_kinematic(0, &[], &mut o3).unwrap();
    assert!(
        (o3[11] - ((5.0 - 0.4) / 300.0) as f32).abs() < 1e-6,
        "{}",
        o3[11]
    );
    // Visible agents: the agents among the sensed neighbours.
    let mut vis = Vec::new();
    env.visible_agents(0, &mut vis);
    assert_eq!(vis, vec![1, 2]);
}

#[test]
fn every_scenario_conforms_to_the_contract() {
    for (name, extra) in [
        ("ring", vec![("horizon", "40")]),
        (
            "ring-humans",
            vec![("horizon", "40"), ("warmup_steps", "30")],
        ),
        ("ring-single", vec![("horizon", "40")]),
        ("ring-eftm", vec![("horizon", "40"), ("warmup_steps", "30")]),
    ] {
        let mut env = build(name, &params(&extra)).unwrap();
        check_all(&mut env, 9);
        // Through the registry entry too.
        let sc = eftb_driving::scenarios()
            .into_iter()
            .find(|s| s.id == format!("driving/{name}"))
            .unwrap();
        let mut boxed = sc.build(&params(&extra)).unwrap();
        check_all(boxed.as_mut(), 10);
    }
}

#[test]
fn scenario_files_and_params() {
    let ring = builtin("ring").unwrap();
    assert_eq!((ring.lanes, ring.agents, ring.length), (5, 21, 300.0));
    let h = builtin("driving/ring-humans").unwrap();
    assert_eq!(
        (
            h.lanes,
            h.length,
            h.speed_limit,
            h.dt,
            h.horizon,
            h.warmup_steps
        ),
        (5, 300.0, 5.0, 0.1, 3000, 750)
    );
    assert_eq!((h.agents, h.idm_humans, h.lc_humans), (1, 10, 10));
    assert_eq!(builtin("ring-single").unwrap().lanes, 1);

    let env = build(
        "ring",
        &params(&[("agents", "4"), ("v_star", "3,3.5,4,4.5")]),
    )
    .unwrap();
    assert_eq!(env.n_agents(), 4);
    assert_eq!(env.target_speed(3), 4.5);
    assert_eq!(env.spec().reward_components, ["R1", "R2", "R3"]);
    assert_eq!(env.spec().fixed_reward.as_deref(), Some("r_fail"));
    let a = &env.spec().agents[0].action;
    assert_eq!(a.describe(), "box[1] in [-3,3] + discrete {-1..1}");

    // Bad input names the field and the allowed range.
    let err = build("ring", &params(&[("lanes", "0")]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("lanes") && err.contains("1..=16"), "{err}");
    // v_star: the error names the parameter the user gave and the range `eftb envs` documents
    // (issue 17: it said target_speed in [0.01, 5] while envs said v_star in (0, speed_limit]).
    let documented = eftb_driving::param_specs(&ring)
        .into_iter()
        .find(|p| p.name == "v_star")
        .unwrap()
        .allowed;
    for bad in [
        vec![("v_star", "9")],
        vec![("v_star", "0")],
        vec![("agents", "4"), ("v_star", "3,4")],
        vec![("agents", "2"), ("v_star", "3,6")],
        vec![("speed_limit", "3"), ("v_star", "3.5")],
    ] {
        let err = build("ring", &params(&bad)).unwrap_err().to_string();
        assert!(
            err.starts_with("parameter 'v_star'") && err.contains(&documented),
            "{bad:?}: {err}"
        );
        assert!(!err.contains("target_speed"), "{err}");
    }
    assert!(build("ring", &params(&[("v_star", "5")])).is_ok());
    let err = build("ring", &params(&[("lanez", "2")]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("lanez"), "{err}");
    let err = build("ring", &params(&[("agents", "90"), ("length", "100")]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("length"), "{err}");

    // A user's own scenario file.
    let dir = std::env::temp_dir().join(format!("eftb-driving-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("mine.toml");
    std::fs::write(
        &f,
        "lanes = 2\nlength = 120.0\nagents = 3\nidm_humans = 2\n",
    )
    .unwrap();
    let env = build("ring", &params(&[("file", f.to_str().unwrap())])).unwrap();
    assert_eq!((env.config().lanes, env.config().idm_humans), (2, 2));
    std::fs::write(&f, "lanes = 2\nbogus = 1\n").unwrap();
    let err = build("ring", &params(&[("file", f.to_str().unwrap())]))
        .unwrap_err()
        .to_string();
    assert!(err.contains("bogus"), "{err}");
}

/// Forks are independent copies; the world's rapier bodies follow the road state.
#[test]
fn fork_is_independent_and_bodies_follow_the_road() {
    let mut env = build("ring-humans", &params(&[("warmup_steps", "50")])).unwrap();
    env.reset(2).unwrap();
    let before = env.vehicle_states();
    let mut f = env.fork();
    let mut rng = CheckRng::new(2);
    for _ in 0..30 {
        let a = random_actions(f.as_ref(), &mut rng);
        f.step(&a).unwrap();
    }
    assert_eq!(env.vehicle_states(), before);
    let w = env.world().unwrap();
    for i in 0..w.vehicles().len() {
        let (x, y) = w.physics().body_position(i);
        let (cx, cy) = w.chart_pose(i);
        assert!((x as f64 - cx).abs() < 1e-3 && (y as f64 - cy).abs() < 1e-3);
    }
}

/// A sensing range hides far neighbours: they read as missing and are not visible.
#[test]
fn sensing_range_limits_what_an_agent_sees() {
    let p = params(&[
        ("lanes", "2"),
        ("agents", "3"),
        ("placement", "uniform"),
        ("sensing_range", "10"),
    ]);
    let mut env = build("ring", &p).unwrap();
    // Agent 1 is 8 m ahead in lane 1 (gap 3 m: seen); agent 2 is 60 m ahead in lane 0 (not).
    place(
        &mut env,
        &[(0, 100.0, 2.0), (1, 108.0, 2.0), (0, 160.0, 2.0)],
    );
    let mut vis = Vec::new();
    env.visible_agents(0, &mut vis);
    assert_eq!(vis, vec![1]);
    let mut o = vec![0.0f32; 14];
    env.observe(0, &mut o);
    assert!((o[7] - 3.0 / 300.0).abs() < 1e-6, "left leader gap");
    assert_eq!(
        (o[2], o[8]),
        (0.0, 1.0),
        "same-lane leader out of range reads as missing"
    );
}
