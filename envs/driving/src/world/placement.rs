//! Initial placement of the vehicles (see [`crate::config::Placement`]): lanes, positions along
//! the ring with at least `vehicle_length + min_spacing` between centres, and the humans'
//! desired speeds.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::{Placement, ScenarioConfig};
use crate::road::wrap;

use super::vehicle::{kind_of, Vehicle, VehicleKind};

/// Initial placement (see [`Placement`]).
pub(super) fn place(cfg: &ScenarioConfig, rng: &mut ChaCha8Rng) -> Vec<Vehicle> {
    let n = cfg.n_vehicles();
    let mut lane_of = vec![0usize; n];
    match cfg.placement {
        Placement::Uniform => {
            for (i, l) in lane_of.iter_mut().enumerate() {
                *l = i % cfg.lanes;
            }
        }
        Placement::Random => {
            // Random lanes, within each lane's capacity.
            let cap = (cfg.length / (cfg.vehicle_length + cfg.min_spacing)).floor() as usize;
            let mut count = vec![0usize; cfg.lanes];
            for l in lane_of.iter_mut() {
                loop {
                    let k = rng.gen_range(0..cfg.lanes);
                    if count[k] < cap {
                        count[k] += 1;
                        *l = k;
                        break;
                    }
                }
            }
        }
    }
    let mut position = vec![0.0f64; n];
    for lane in 0..cfg.lanes {
        let members: Vec<usize> = (0..n).filter(|&i| lane_of[i] == lane).collect();
        let m = members.len();
        if m == 0 {
            continue;
        }
        let pitch = cfg.vehicle_length + cfg.min_spacing;
        match cfg.placement {
            Placement::Uniform => {
                for (k, &i) in members.iter().enumerate() {
                    position[i] = k as f64 * cfg.length / m as f64;
                }
            }
            Placement::Random => {
                // Uniform over configurations with at least `pitch` between centres: sorted
                // uniform points in the free length, then shifted by k pitches, then rotated.
                let free = cfg.length - m as f64 * pitch;
                let mut u: Vec<f64> = (0..m).map(|_| rng.gen::<f64>() * free).collect();
                u.sort_by(f64::total_cmp);
                let offset = rng.gen::<f64>() * cfg.length;
                // Shuffle which vehicle sits where.
                let mut who = members.clone();
                for k in (1..m).rev() {
                    let r = rng.gen_range(0..=k);
                    who.swap(k, r);
                }
                for (k, &i) in who.iter().enumerate() {
                    position[i] = wrap(u[k] + k as f64 * pitch + offset, cfg.length);
                }
            }
        }
    }
    (0..n)
        .map(|i| {
            let kind = kind_of(cfg, i);
            let v0 = match kind {
                VehicleKind::Agent => cfg.target_speed_of(i),
                VehicleKind::LaneChanger if !cfg.idm.lc_v0_values.is_empty() => {
                    let vs = &cfg.idm.lc_v0_values;
                    vs[rng.gen_range(0..vs.len())]
                }
                _ if !cfg.idm.v0_values.is_empty() => {
                    let vs = &cfg.idm.v0_values;
                    vs[rng.gen_range(0..vs.len())]
                }
                _ => {
                    if cfg.idm.v0_max > cfg.idm.v0_min {
                        rng.gen_range(cfg.idm.v0_min..=cfg.idm.v0_max)
                    } else {
                        cfg.idm.v0_min
                    }
                }
            };
            Vehicle {
                kind,
                lane: lane_of[i],
                position: position[i],
                speed: cfg.initial_speed,
                lateral: lane_of[i] as f64,
                lc_steps_left: 0,
                v0,
                cooldown: 0,
                accel: 0.0,
                lane_change: 0,
                lane_change_failed: false,
                intervened: false,
                interventions: 0,
                collided: false,
            }
        })
        .collect()
}
