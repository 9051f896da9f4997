//! The `sumo/` backends: SUMO (through TraCI) behind the contract, checked against the driving
//! world it mirrors.
#![cfg(feature = "python")]

mod common;
use common::{make_err, params};

use eftb_api::conformance::{self, CheckRng, Checks};
use eftb_api::{reward, Action, Env, EnvError, Params};
use eftb_driving::models::Idm;
use eftb_driving::observation::SAME;
use eftb_driving::{find_neighbours, write_observation, OBS_DIM};

fn sumo(id: &str, p: &[(&str, &str)]) -> eftb_python::sumo::SumoEnv {
    eftb_python::make_sumo(id, &params(p)).unwrap()
}

/// A random action: acceleration in [-3, 3), lane change in {-1, 0, 1}.
fn act(rng: &mut CheckRng) -> Action {
    let a = rng.unit() * 6.0 - 3.0;
    Action::new(vec![a], Some((rng.next_u64() % 3) as i32 - 1))
}

fn null(env: &dyn Env) -> Vec<Action> {
    (0..env.n_agents()).map(|i| env.null_action(i)).collect()
}

#[test]
fn sumo_scenarios_have_the_driving_spaces_and_conform() {
    for name in ["ring", "ring-humans", "ring-single"] {
        let driving = eftb_driving::build(name, &Params::new()).unwrap();
        let env = eftb_python::make(&format!("sumo/{name}"), &Params::new()).unwrap();
        let (a, b) = (driving.spec(), env.spec());
        assert_eq!(b.id, format!("sumo/{name}"));
        assert_eq!(a.agents, b.agents, "{name}: agents and spaces");
        assert_eq!(a.reward_components, b.reward_components);
        assert_eq!(a.fixed_reward, b.fixed_reward);
        assert_eq!(a.max_steps, b.max_steps);
        assert_eq!(a.global_state_dim, b.global_state_dim);
    }
    // The contract, with a short horizon and a short warm-up to keep CI quick. Skipped:
    // the state round trip (`set_state` is refused: SUMO keeps its state in its process).
    for (id, extra) in [("sumo/ring", "0"), ("sumo/ring-humans", "20")] {
        let mut env =
            eftb_python::make(id, &params(&[("horizon", "45"), ("warmup_steps", extra)])).unwrap();
        conformance::check_all_with(env.as_mut(), 5, Checks { restorable: false });
        let err = env.set_state(&env.state()).unwrap_err();
        assert!(err.to_string().contains("fork()"), "{err}");
    }
}

#[test]
fn the_reset_state_is_the_driving_placement_and_observation() {
    // Same seed: SUMO gets the driving world's placement, so the first observations agree.
    for (name, seed) in [("ring", 3u64), ("ring-humans", 4)] {
        let p = [("warmup_steps", "0")];
        let mut d = eftb_driving::build(name, &params(&p)).unwrap();
        let mut s = sumo(&format!("sumo/{name}"), &p);
        d.reset(seed).unwrap();
        s.reset(seed).unwrap();
        for (i, (a, b)) in d
            .vehicle_states()
            .iter()
            .zip(s.vehicle_states())
            .enumerate()
        {
            let b = b.expect("every vehicle inserted");
            assert_eq!(a.lane, b.lane, "{name} vehicle {i}");
            let dx = eftb_driving::world::signed_wrap(a.position - b.position, 300.0);
            assert!(dx.abs() < 1e-6, "{name} vehicle {i}: {a:?} vs {b:?}");
            assert!((a.speed - b.speed).abs() < 1e-9);
        }
        let (mut oa, mut ob) = (vec![0f32; OBS_DIM], vec![0f32; OBS_DIM]);
        for i in 0..d.n_agents() {
            d.observe(i, &mut oa);
            s.observe(i, &mut ob);
            for k in 0..OBS_DIM {
                assert!((oa[k] - ob[k]).abs() < 1e-5, "{name} agent {i} obs[{k}]");
            }
            let (mut va, mut vb) = (Vec::new(), Vec::new());
            d.visible_agents(i, &mut va);
            s.visible_agents(i, &mut vb);
            assert_eq!(va, vb);
        }
    }
}

#[test]
fn observation_and_rewards_follow_sumos_vehicle_states() {
    let mut env = sumo("sumo/ring", &[("horizon", "40")]);
    env.reset(8).unwrap();
    let cfg = env.config().clone();
    let road = env.road();
    let mut rng = CheckRng::new(2);
    let mut gaps: Vec<f64> = (0..env.n_agents())
        .map(|i| {
            let ego = env.vehicle_states()[i].unwrap();
            let others = env
                .vehicle_states()
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(j, s)| (j, s.unwrap()));
            let nb = find_neighbours(&road, &ego, others);
            eftb_driving::env::normalised_leader_gap(&cfg, &nb)
        })
        .collect();
    let mut obs = vec![0f32; OBS_DIM];
    let mut want = vec![0f32; OBS_DIM];
    let (mut changed, mut refused) = (0, 0);
    // Steps whose speed is the commanded one, and all agent steps.
    let (mut followed, mut agent_steps) = (0usize, 0usize);
    while !env.is_finished() {
        let before: Vec<_> = env.vehicle_states().to_vec();
        let actions: Vec<Action> = (0..env.n_agents()).map(|_| act(&mut rng)).collect();
        env.step(&actions).unwrap();
        for i in 0..env.n_agents() {
            let ego = env.vehicle_states()[i].unwrap();
            let old = before[i].unwrap();
            // Speeds follow the command, within SUMO's safe-speed cap.
            let cmd = (old.speed + 0.1 * actions[i].continuous[0] as f64).clamp(0.0, 5.0);
            assert!(
                ego.speed <= cmd + 1e-6,
                "agent {i}: {} > commanded {cmd}",
                ego.speed
            );
            // ... and the cap lowers it at most to what the vehicle can brake to in one step
            // (its emergencyDecel is -a_min), never below a stop.
            let floor = cmd.min(old.speed + cfg.a_min * cfg.dt).max(0.0);
            assert!(
                ego.speed >= floor - 1e-6,
                "agent {i}: {} from {} (commanded {cmd}, floor {floor})",
                ego.speed,
                old.speed
            );
            followed += usize::from((ego.speed - cmd).abs() < 1e-6);
            agent_steps += 1;
            let others = env
                .vehicle_states()
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(j, s)| (j, s.unwrap()));
            let nb = find_neighbours(&road, &ego, others);
            write_observation(&road, &ego, &nb, &mut want);
            env.observe(i, &mut obs);
            assert_eq!(
                obs,
                want,
                "agent {i} {:?} step {}",
                env.termination_reason(i),
                env.step_count()
            );
            let d = actions[i].discrete.unwrap();
            let lane_changed = d != 0 && ego.lane as i64 == old.lane as i64 + d as i64;
            let c = eftb_driving::env::reward_components(
                &cfg,
                cfg.target_speed,
                &ego,
                &nb,
                gaps[i],
                lane_changed,
            );
            gaps[i] = eftb_driving::env::normalised_leader_gap(&cfg, &nb);
            assert_eq!(env.reward_components(i), &c[..], "agent {i}");
            let failed = d != 0 && !lane_changed;
            assert_eq!(env.fixed_reward(i), if failed { -0.3 } else { 0.0 });
            // A lane moves only on a request, and only to the requested lane.
            assert!(
                ego.lane == old.lane || lane_changed,
                "agent {i}: lane {} -> {} on request {d}",
                old.lane,
                ego.lane
            );
            changed += usize::from(lane_changed);
            refused += usize::from(failed);
        }
    }
    // Both outcomes occur: SUMO executes some requests and refuses others (occupied lanes,
    // lanes off the road).
    assert!(
        changed > 20 && refused > 20,
        "changed {changed}, refused {refused}"
    );
    // Speeds follow the command on most steps: the cap is the exception.
    assert!(
        followed * 2 > agent_steps,
        "the commanded speed on {followed} of {agent_steps} agent steps"
    );
    let m = env.episode_metrics();
    assert_eq!(m[1], ("lane_changes".to_string(), changed as f64));
    assert_eq!(m[2], ("failed_lane_changes".to_string(), refused as f64));
}

#[test]
fn humans_are_sumo_idm_and_lc2013_drivers() {
    // ring-humans after its warm-up: IDM humans never change lanes, LC2013 ones do, and every
    // human keeps under its desired speed v0 in [3, 4].
    let mut env = sumo(
        "sumo/ring-humans",
        &[("warmup_steps", "0"), ("horizon", "400")],
    );
    env.reset(1).unwrap();
    let lanes0: Vec<usize> = env
        .vehicle_states()
        .iter()
        .map(|s| s.unwrap().lane)
        .collect();
    let mut lc_moved = false;
    let mut max_speed = 0f64;
    while !env.is_finished() {
        env.step(&null(&env)).unwrap();
        for (j, s) in env.vehicle_states().iter().enumerate().skip(1) {
            let s = s.unwrap();
            max_speed = max_speed.max(s.speed);
            if j <= 10 {
                assert_eq!(s.lane, lanes0[j], "IDM human {j} changed lanes");
            } else {
                lc_moved |= s.lane != lanes0[j];
            }
        }
    }
    assert!(lc_moved, "no LC2013 human changed lanes in 400 steps");
    assert!(
        max_speed <= 4.0 + 1e-6 && max_speed > 2.0,
        "max human speed {max_speed}"
    );
}

#[test]
fn bad_parameters_name_the_key() {
    for (k, v) in [("idm_noise", "0.2"), ("lane_change_time", "1")] {
        match make_err("sumo/ring-humans", &params(&[(k, v)])) {
            EnvError::InvalidParameter { name, allowed, .. } => {
                assert_eq!(name, k);
                assert!(allowed.starts_with('0'), "{allowed}");
            }
            e => panic!("{k}: {e}"),
        }
    }
    match make_err("sumo/ring", &params(&[("mobil_politeness", "1")])) {
        EnvError::UnknownParameter { name, allowed } => {
            assert_eq!(name, "mobil_politeness");
            assert!(allowed.contains("lanes"), "{allowed}");
        }
        e => panic!("{e}"),
    }
    assert!(matches!(
        make_err("sumo/ring", &params(&[("lanes", "0")])),
        EnvError::InvalidParameter { name, .. } if name == "lanes"
    ));
    assert!(matches!(
        make_err("sumo/nowhere", &Params::new()),
        EnvError::UnknownEnv { .. }
    ));
    // Honoured: a 3-lane 200 m ring with 4 agents.
    let mut env = sumo(
        "sumo/ring",
        &[("lanes", "3"), ("length", "200"), ("agents", "4")],
    );
    env.reset(2).unwrap();
    assert_eq!(env.n_agents(), 4);
    assert!(env.vehicle_states().iter().all(|s| s.unwrap().lane < 3));
}

#[test]
fn same_seed_same_episode_and_several_envs_in_threads() {
    let run = |seed: u64| {
        let mut env = sumo("sumo/ring", &[("horizon", "30")]);
        env.reset(seed).unwrap();
        let mut rng = CheckRng::new(seed);
        let mut out = Vec::new();
        while !env.is_finished() {
            let a: Vec<Action> = (0..env.n_agents()).map(|_| act(&mut rng)).collect();
            env.step(&a).unwrap();
            out.push(format!("{:?}", env.vehicle_states()));
        }
        out
    };
    let alone: Vec<_> = (0..3).map(run).collect();
    let threads: Vec<_> = (0..3u64)
        .map(|s| std::thread::spawn(move || run(s)))
        .collect();
    let together: Vec<_> = threads.into_iter().map(|t| t.join().unwrap()).collect();
    assert_eq!(alone, together);
    assert_ne!(alone[0], alone[1]);
}

#[test]
fn fork_is_a_second_simulation_from_saved_state() {
    let mut env = sumo(
        "sumo/ring-humans",
        &[("warmup_steps", "50"), ("horizon", "200")],
    );
    env.reset(6).unwrap();
    for _ in 0..20 {
        env.step(&null(&env)).unwrap();
    }
    let mut fork = env.fork();
    let mut rng = CheckRng::new(1);
    let script: Vec<Vec<Action>> = (0..60).map(|_| vec![act(&mut rng)]).collect();
    let mut obs = (vec![0f32; OBS_DIM], vec![0f32; OBS_DIM]);
    for a in &script {
        env.step(a).unwrap();
        fork.step(a).unwrap();
        env.observe(0, &mut obs.0);
        fork.observe(0, &mut obs.1);
        assert_eq!(obs.0, obs.1);
        assert_eq!(env.reward_components(0), fork.reward_components(0));
        let (mut g1, mut g2) = (vec![0f32; 84], vec![0f32; 84]);
        env.global_state(&mut g1);
        fork.global_state(&mut g2);
        assert_eq!(
            g1, g2,
            "humans (SUMO's IDM and LC2013) diverged in the fork"
        );
    }
    assert_eq!(env.step_count(), fork.step_count());
}

#[test]
fn a_dead_sumo_is_a_contained_backend_error() {
    let mut a = sumo("sumo/ring", &[("horizon", "20")]);
    let mut b = sumo("sumo/ring", &[("horizon", "20")]);
    a.reset(1).unwrap();
    b.reset(1).unwrap();
    a.kill_simulation().unwrap();
    let err = a.step(&null(&a)).unwrap_err();
    assert!(
        matches!(&err, EnvError::Backend(m) if m.contains("sumo/ring: step 0")),
        "{err}"
    );
    // Refuses until reset; its fork is broken too; the other env goes on.
    assert_eq!(a.step(&null(&a)).unwrap_err(), err);
    assert!(a.fork().step(&null(&a)).is_err());
    b.step(&null(&b)).unwrap();
    a.reset(1).unwrap();
    a.step(&null(&a)).unwrap();
}

#[test]
fn a_vehicle_sumo_removes_ends_that_agent_only() {
    let mut env = sumo("sumo/ring", &[("horizon", "20")]);
    env.reset(2).unwrap();
    env.step(&null(&env)).unwrap();
    env.remove_vehicle(3).unwrap();
    env.step(&null(&env)).unwrap();
    assert!(env.status(3).terminated);
    let why = env.termination_reason(3).unwrap();
    assert!(why.contains("removed from the simulation by SUMO"), "{why}");
    assert!((0..21).filter(|&i| i != 3).all(|i| !env.status(i).done()));
    assert_eq!(env.reward_components(3), &[0.0; 3]);
    while !env.is_finished() {
        env.step(&null(&env)).unwrap();
    }
    assert!(env.status(0).truncated && env.status(3).terminated);
    let lost = env.episode_metrics()[4].1;
    assert_eq!(lost, 1.0);
}

/// Steady-state statistics of a single-lane ring: (mean speed, mean over time of the standard
/// deviation of speed across vehicles) over the second half of `steps`.
fn ring_statistics(
    env: &mut dyn Env,
    states: &dyn Fn(&dyn Env) -> Vec<f64>,
    steps: usize,
) -> (f64, f64) {
    let cfg = eftb_driving::builtin("ring-single").unwrap();
    let idm = Idm::new(cfg.idm.v0_min, &cfg.idm);
    let (mut mean, mut spread, mut n) = (0.0, 0.0, 0);
    let mut obs = vec![0f32; OBS_DIM];
    for t in 0..steps {
        // The agent drives as one more IDM human, from its observation (leader gap and speed).
        env.observe(0, &mut obs);
        let v = obs[0] as f64 * cfg.speed_limit;
        let gap = obs[7 + SAME] as f64 * cfg.length;
        let vl = v + obs[1 + SAME] as f64 * cfg.speed_limit;
        let a = idm
            .acceleration(v, Some((gap, vl)))
            .clamp(cfg.a_min, cfg.a_max);
        env.step(&[Action::new(vec![a as f32], Some(0))]).unwrap();
        if t >= steps / 2 {
            let s = states(env);
            let m = s.iter().sum::<f64>() / s.len() as f64;
            let var = s.iter().map(|x| (x - m).powi(2)).sum::<f64>() / s.len() as f64;
            mean += m;
            spread += var.sqrt();
            n += 1;
        }
    }
    (mean / n as f64, spread / n as f64)
}

#[test]
fn ring_single_idm_traffic_matches_the_driving_world() {
    // 22 IDM vehicles (21 humans + the agent driving IDM) on the 230 m single-lane ring, the
    // same IDM constants, noise-free in both (SUMO's IDM has none), random initial spacing from
    // the same seed: the stop-and-go waves that form should agree in mean speed and spread.
    let p = [
        ("placement", "random"),
        ("idm_noise", "0"),
        ("horizon", "3000"),
    ];
    let mut results = Vec::new();
    for seed in [1u64, 2] {
        let mut d = eftb_driving::build("ring-single", &params(&p)).unwrap();
        d.reset(seed).unwrap();
        let ds = ring_statistics(
            &mut d,
            &|e| {
                let d = e
                    .as_any()
                    .unwrap()
                    .downcast_ref::<eftb_driving::DrivingEnv>()
                    .unwrap();
                d.vehicle_states().iter().map(|s| s.speed).collect()
            },
            3000,
        );
        let mut s = sumo("sumo/ring-single", &p);
        s.reset(seed).unwrap();
        let ss = ring_statistics(
            &mut s,
            &|e| {
                let s = e
                    .as_any()
                    .unwrap()
                    .downcast_ref::<eftb_python::sumo::SumoEnv>()
                    .unwrap();
                s.vehicle_states()
                    .iter()
                    .map(|s| s.unwrap().speed)
                    .collect()
            },
            3000,
        );
        println!(
            "ring-single seed {seed}: driving mean {:.3} m/s spread {:.3}; sumo mean {:.3} spread {:.3}",
            ds.0, ds.1, ss.0, ss.1
        );
        results.push((ds, ss));
    }
    for ((dm, dsd), (sm, ssd)) in results {
        assert!(
            (dm - sm).abs() <= 0.15 * dm.max(sm),
            "mean speed {dm} vs {sm}"
        );
        assert!(
            (dsd - ssd).abs() <= 0.15 * dsd.max(ssd),
            "speed spread {dsd} vs {ssd}"
        );
    }
}

/// A scripted driver: proportional speed control toward `v*` from the observation, and a lane
/// change request every 100 steps (left for even agents, right for odd ones).
fn scripted(env: &dyn Env, t: usize) -> Vec<Action> {
    let mut obs = vec![0f32; OBS_DIM];
    (0..env.n_agents())
        .map(|i| {
            env.observe(i, &mut obs);
            let v = obs[0] * 5.0;
            let a = (2.0 * (3.5 - v)).clamp(-3.0, 3.0);
            let lc = if t % 100 == 50 {
                if i % 2 == 0 {
                    1
                } else {
                    -1
                }
            } else {
                0
            };
            Action::new(vec![a], Some(lc))
        })
        .collect()
}

#[test]
fn a_scripted_policy_on_driving_ring_and_sumo_ring() {
    // Per-agent returns (default character) of the same scripted policy on both simulators,
    // printed side by side (`cargo test ... -- --nocapture`); they agree within 5% per agent.
    let p = [("horizon", "600"), ("lane_change_time", "0")];
    let mut d = eftb_driving::build("ring", &params(&p)).unwrap();
    let mut s = sumo("sumo/ring", &p);
    let c = d.spec().agents[0].default_character.clone();
    let mut rows = Vec::new();
    for env in [&mut d as &mut dyn Env, &mut s as &mut dyn Env] {
        env.reset(11).unwrap();
        let mut ret = vec![0f64; env.n_agents()];
        let mut r1 = 0f64;
        let mut fails = 0f64;
        let mut t = 0;
        while !env.is_finished() {
            let a = scripted(env, t);
            env.step(&a).unwrap();
            for (i, r) in ret.iter_mut().enumerate() {
                *r += reward(&c, env.reward_components(i), env.fixed_reward(i)) as f64;
                r1 += env.reward_components(i)[0] as f64;
                fails += f64::from(env.fixed_reward(i) != 0.0);
            }
            t += 1;
        }
        r1 /= (t * env.n_agents()) as f64;
        rows.push((env.spec().id.clone(), ret, r1, fails));
    }
    println!("agent | driving/ring return | sumo/ring return");
    for i in 0..21 {
        println!("{i:5} | {:19.2} | {:16.2}", rows[0].1[i], rows[1].1[i]);
    }
    for (id, ret, r1, fails) in &rows {
        let mean = ret.iter().sum::<f64>() / ret.len() as f64;
        println!(
            "{id}: mean return {mean:.2}, mean R1 per step {r1:.4}, refused lane changes {fails}"
        );
    }
    assert!(
        (rows[0].2 - rows[1].2).abs() < 0.02,
        "mean R1 {} vs {}",
        rows[0].2,
        rows[1].2
    );
    for (i, (a, b)) in rows[0].1.iter().zip(&rows[1].1).enumerate() {
        assert!(
            (a - b).abs() <= 0.05 * a.abs() + 1.0,
            "agent {i}: return {a} vs {b}"
        );
    }
}
