//! The driving world's centralised-training views (global state, episode metrics) and its
//! capabilities (render, trace), checked against hand counts.

mod common;
use common::{act, params, place};

use eftb_api::Env;
use eftb_driving::build;

/// The centralised-training views: the compact global state (4 values per vehicle) and the
/// episode metrics, checked against hand counts.
#[test]
fn global_state_and_episode_metrics() {
    let p = params(&[("lanes", "3"), ("agents", "3"), ("placement", "uniform")]);
    let mut env = build("ring", &p).unwrap();
    assert_eq!(env.spec().state_dim(), 12);
    place(
        &mut env,
        &[(0, 100.0, 2.0), (1, 120.0, 3.0), (0, 90.0, 4.0)],
    );
    let mut s = vec![0.0f32; 12];
    env.global_state(&mut s);
    let tau = 2.0 * std::f64::consts::PI / 300.0;
    let want = |lane: f32, x: f64, v: f64| {
        [
            lane,
            (tau * x).cos() as f32,
            (tau * x).sin() as f32,
            (v / 5.0) as f32,
        ]
    };
    assert_eq!(s[0..4], want(0.0, 100.0, 2.0));
    assert_eq!(s[4..8], want(0.5, 120.0, 3.0));
    assert_eq!(s[8..12], want(0.0, 90.0, 4.0));
    let names: Vec<String> = env.episode_metrics().into_iter().map(|(n, _)| n).collect();
    assert_eq!(
        names,
        [
            "collisions",
            "safety_interventions",
            "lane_changes",
            "failed_lane_changes",
            "mean_speed"
        ]
    );
    // Step 1: agent 1 changes left into the empty lane 2; agent 2 (lane 0, 4 m/s, 10 m behind
    // agent 0) asks right, off the road (refused), and accelerates hard.
    env.step(&[act(0.0, 0), act(0.0, 1), act(3.0, -1)]).unwrap();
    let v = env.vehicles();
    let executed = v[..3].iter().filter(|v| v.lane_change != 0).count() as f64;
    let failed = v[..3].iter().filter(|v| v.lane_change_failed).count() as f64;
    let capped = v[..3].iter().filter(|v| v.intervened).count() as f64;
    let mean1 = v[..3].iter().map(|v| v.speed).sum::<f64>() / 3.0;
    let m: Vec<f64> = env.episode_metrics().into_iter().map(|(_, x)| x).collect();
    assert_eq!(m, [0.0, capped, executed, failed, mean1]);
    assert_eq!((executed, failed), (1.0, 1.0), "{m:?}");
    // Step 2: nobody asks anything; counts accumulate, the mean speed averages the two steps.
    env.step(&[act(0.0, 0), act(0.0, 0), act(0.0, 0)]).unwrap();
    let v = env.vehicles();
    let capped2 = capped + v[..3].iter().filter(|v| v.intervened).count() as f64;
    let mean2 = v[..3].iter().map(|v| v.speed).sum::<f64>() / 3.0;
    let m: Vec<f64> = env.episode_metrics().into_iter().map(|(_, x)| x).collect();
    assert_eq!(m[..4], [0.0, capped2, executed, failed]);
    assert!((m[4] - (mean1 + mean2) / 2.0).abs() < 1e-12);
    // A reset starts the counts again.
    env.reset(1).unwrap();
    let m: Vec<f64> = env.episode_metrics().into_iter().map(|(_, x)| x).collect();
    assert_eq!(m[..4], [0.0, 0.0, 0.0, 0.0]);
}

/// Without the safety layer a crash is counted as a collision.
#[test]
fn a_crash_is_counted_as_a_collision() {
    let p = params(&[("safety", "false"), ("agents", "2"), ("lanes", "1")]);
    let mut env = build("ring", &p).unwrap();
    place(&mut env, &[(0, 100.0, 5.0), (0, 106.0, 0.0)]);
    while !env.is_finished() {
        env.step(&[act(3.0, 0), act(-3.0, 0)]).unwrap();
    }
    let m = env.episode_metrics();
    assert_eq!(m[0].0, "collisions");
    assert!(m[0].1 >= 1.0, "{m:?}");
    assert_eq!(m[1].1, 0.0, "no safety layer, no interventions");
}

/// Pictures and traces are capabilities the harness reaches without naming the backend.
#[test]
fn render_and_trace_capabilities() {
    let mut env = build("ring", &params(&[("agents", "3"), ("lanes", "2")])).unwrap();
    assert!(env.render().unwrap().svg_frame(0).is_err(), "before reset");
    env.reset(2).unwrap();
    let r = env.render().unwrap();
    let frame = r.svg_frame(7).unwrap();
    assert_eq!(frame, eftb_driving::svg::frame(env.world().unwrap(), 7));
    let mut anim = eftb_api::SvgAnimation::new();
    r.svg_push(&mut anim, 0).unwrap();
    let mut old = eftb_driving::svg::Animation::new();
    old.push(env.world().unwrap(), 0);
    assert_eq!(anim.finish(0.1), old.finish(0.1));
    let t = env.trace().unwrap();
    assert_eq!(t.trace_header(), eftb_driving::TRACE_HEADER);
    let mut rows = Vec::new();
    t.write_trace(0, &mut rows).unwrap();
    let text = String::from_utf8(rows).unwrap();
    assert_eq!(text.lines().count(), 3);
    assert!(text.starts_with("0,0,agent,"), "{text}");
}
