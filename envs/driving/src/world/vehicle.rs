//! Who is on the road: each vehicle's kind and full state, and the command an agent's vehicle
//! receives for one step.

use serde::{Deserialize, Serialize};

use crate::config::ScenarioConfig;
use crate::road::VehicleState;

/// Who drives a vehicle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum VehicleKind {
    /// A policy-driven vehicle: one of the contract's agents.
    #[serde(rename = "agent")]
    Agent,
    /// A human driver that follows IDM and keeps its lane.
    #[serde(rename = "idm")]
    Idm,
    /// A human driver that follows IDM and changes lanes by MOBIL.
    #[serde(rename = "lc")]
    LaneChanger,
}

impl VehicleKind {
    /// `agent`, `idm` or `lc` (the trace's `kind` column).
    pub fn as_str(&self) -> &'static str {
        match self {
            VehicleKind::Agent => "agent",
            VehicleKind::Idm => "idm",
            VehicleKind::LaneChanger => "lc",
        }
    }
}

/// One vehicle's full state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Vehicle {
    /// Who drives it; fixed by its index ([`kind_of`]).
    pub kind: VehicleKind,
    /// Lane index; during a lane change already the target lane.
    pub lane: usize,
    /// Arc length along the ring, in `[0, length)` (m).
    pub position: f64,
    /// Speed (m/s).
    pub speed: f64,
    /// Lateral position in lane units (lane `k`'s centre is `k`).
    pub lateral: f64,
    /// Steps left of the lateral move of a lane change (0: not changing lanes).
    pub lc_steps_left: u32,
    /// Desired speed: IDM `v0` for humans, the target speed `v*` for agents.
    pub v0: f64,
    /// Steps before a lane-changing human considers MOBIL again.
    pub cooldown: u32,
    /// Acceleration actually applied on the last step (`(v' - v) / dt`).
    pub accel: f64,
    /// Lane change started on the last step: -1 (right), 0, +1 (left).
    pub lane_change: i32,
    /// Whether the agent requested a lane change on the last step that was refused.
    pub lane_change_failed: bool,
    /// Whether the safety layer capped this vehicle's speed on the last step.
    pub intervened: bool,
    /// Safety interventions since reset.
    pub interventions: u64,
    /// Whether the vehicle's body touched another on the last step.
    pub collided: bool,
}

impl Vehicle {
    /// The `(lane, position, speed)` the observation and the kinematic `D` read.
    pub fn state(&self) -> VehicleState {
        VehicleState {
            lane: self.lane,
            position: self.position,
            speed: self.speed,
        }
    }
}

/// What the policy asks of one agent's vehicle for one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Commanded acceleration (m/s^2), clipped to the agents' bounds; the safety layer may
    /// then cap the speed it leads to.
    pub accel: f64,
    /// Lane change requested: -1 (right), 0, +1 (left); ignored during a lane change, refused
    /// (with `r_fail`) when infeasible.
    pub lane_change: i32,
}

/// The kind of vehicle `i`: agents first, then IDM humans, then lane-changing humans.
pub fn kind_of(cfg: &ScenarioConfig, i: usize) -> VehicleKind {
    if i < cfg.agents {
        VehicleKind::Agent
    } else if i < cfg.agents + cfg.idm_humans {
        VehicleKind::Idm
    } else {
        VehicleKind::LaneChanger
    }
}

/// Lanes a vehicle with lateral position `lat` (lane units) and half width `hw` (lane units)
/// overlaps, plus its own lane: at most two.
pub(crate) fn occupied_lanes(v: &Vehicle, hw: f64, lanes: usize) -> [Option<usize>; 2] {
    let mut out = [Some(v.lane), None];
    if v.lc_steps_left > 0 || (v.lateral - v.lane as f64).abs() > 1e-9 {
        for k in [v.lane.wrapping_sub(1), v.lane + 1] {
            if k < lanes {
                let kf = k as f64;
                if v.lateral + hw > kf - 0.5 && v.lateral - hw < kf + 0.5 {
                    out[1] = Some(k);
                }
            }
        }
    }
    out
}
