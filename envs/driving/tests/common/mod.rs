//! Helpers shared by the driving crate's integration tests.
#![allow(dead_code)]

use eftb_api::{Action, Env, Params};
use eftb_driving::DrivingEnv;

/// Backend parameters from `(key, value)` pairs.
pub fn params(pairs: &[(&str, &str)]) -> Params {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// Reset, then put the vehicles where a test wants them: `(lane, position, speed)` per vehicle.
pub fn place(env: &mut DrivingEnv, at: &[(usize, f64, f64)]) {
    env.reset(0).unwrap();
    let mut s = env.state();
    let vs = s["world"]["vehicles"].as_array_mut().unwrap();
    assert_eq!(vs.len(), at.len());
    for (v, &(lane, pos, speed)) in vs.iter_mut().zip(at) {
        v["lane"] = lane.into();
        v["lateral"] = (lane as f64).into();
        v["position"] = pos.into();
        v["speed"] = speed.into();
    }
    env.set_state(&s).unwrap();
}

/// A hybrid action: acceleration `accel`, lane change `lc`.
pub fn act(accel: f32, lc: i32) -> Action {
    Action::new(vec![accel], Some(lc))
}
