//! The ring road's geometry: arc-length wrapping, the road as the observation sees it
//! ([`RoadView`]) and the part of a vehicle's state the observation and the kinematic `D` read
//! ([`VehicleState`]). The world ([`crate::world`]) and the observation ([`crate::observation`])
//! both build on it, and the arrows point one way: the world uses the observation's neighbour
//! search, the observation knows nothing of the world.

use serde::{Deserialize, Serialize};

/// What the observation and the kinematic `D` need to know about one vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VehicleState {
    /// Lane index (0 = outermost). During a lane change this is already the target lane.
    pub lane: usize,
    /// Arc length along the ring, in `[0, length)` (m).
    pub position: f64,
    /// Speed (m/s).
    pub speed: f64,
}

/// The road as the observation sees it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoadView {
    /// Number of lanes `L`; lane indices are `0..L`, 0 the outermost.
    pub lanes: usize,
    /// Ring length (m), the same for every lane; positions wrap into `[0, length)`.
    pub length: f64,
    /// Vehicle length (m): subtracted from centre-to-centre distances to give bumper gaps.
    pub vehicle_length: f64,
    /// `v_max`, the speed normaliser.
    pub speed_limit: f64,
    /// Neighbours farther than this (bumper to bumper) are not seen; `None` sees the whole ring.
    pub sensing_range: Option<f64>,
}

impl RoadView {
    /// The road of a scenario.
    pub fn of(cfg: &crate::ScenarioConfig) -> Self {
        Self {
            lanes: cfg.lanes,
            length: cfg.length,
            vehicle_length: cfg.vehicle_length,
            speed_limit: cfg.speed_limit,
            sensing_range: cfg.sensing_range,
        }
    }

    /// `x` wrapped into `[0, length)`.
    #[inline]
    pub fn wrap(&self, x: f64) -> f64 {
        wrap(x, self.length)
    }

    /// Move one vehicle one step kinematically, as the authors' `D` does:
    /// `v' = clip(v + dt a, 0, v_max)`, `x' = x + dt v'`, `lane' = clip(lane + lc)`.
    pub fn advance(&self, s: &VehicleState, accel: f64, lane_change: i32, dt: f64) -> VehicleState {
        let speed = (s.speed + dt * accel).clamp(0.0, self.speed_limit);
        let lane = (s.lane as i64 + lane_change as i64).clamp(0, self.lanes as i64 - 1) as usize;
        VehicleState {
            lane,
            position: self.wrap(s.position + dt * speed),
            speed,
        }
    }
}

/// `x` wrapped into `[0, length)`.
#[inline]
pub fn wrap(x: f64, length: f64) -> f64 {
    // Fast path: differences of two positions in [0, L) and one-step moves.
    if (0.0..length).contains(&x) {
        return x;
    }
    if x < 0.0 && x >= -length {
        let r = x + length;
        return if r >= length { 0.0 } else { r };
    }
    if x >= length && x < 2.0 * length {
        return x - length;
    }
    let r = x.rem_euclid(length);
    if r >= length {
        0.0
    } else {
        r
    }
}

/// `x` wrapped into `[-length/2, length/2)`.
#[inline]
pub fn signed_wrap(x: f64, length: f64) -> f64 {
    wrap(x + 0.5 * length, length) - 0.5 * length
}
