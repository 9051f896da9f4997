//! What SUMO is asked to build, as the dict `eftb_sumo.SumoSim` takes: the ring road (lanes,
//! length, lane width, speed limit), the step length, how many edges the route loops over, the
//! vehicle types (vType attributes) and each vehicle's kind. `sumo.py` turns it into the network
//! (netconvert) and the routes at the first reset.

use eftb_driving::{ScenarioConfig, VehicleKind};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The description of `cfg`'s simulation for `SumoSim(cfg)`: keys `lanes`, `length`,
/// `lane_width`, `speed_limit`, `dt`, `vehicle_length`, `route_edges`, `types` (see [`vtypes`]),
/// `kinds` (one of `agent`, `idm`, `lc` per vehicle: agents, then IDM, then lane-changing
/// humans), `agents` (how many) and `safety`.
pub(super) fn description<'py>(
    py: Python<'py>,
    cfg: &ScenarioConfig,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("lanes", cfg.lanes)?;
    d.set_item("length", cfg.length)?;
    d.set_item("lane_width", cfg.lane_width)?;
    d.set_item("speed_limit", cfg.speed_limit)?;
    d.set_item("dt", cfg.dt)?;
    d.set_item("vehicle_length", cfg.vehicle_length)?;
    // Enough edges for the whole episode at the speed limit, plus slack.
    let metres = (cfg.warmup_steps + cfg.horizon + 10) as f64 * cfg.dt * cfg.speed_limit;
    let edges = 4 * ((metres / cfg.length).ceil() as usize + 2);
    d.set_item("route_edges", edges)?;
    d.set_item("types", vtypes(py, cfg)?)?;
    let kinds: Vec<&str> = (0..cfg.n_vehicles()).map(|i| kind_name(cfg, i)).collect();
    d.set_item("kinds", kinds)?;
    d.set_item("agents", cfg.agents)?;
    d.set_item("safety", cfg.safety)?;
    Ok(d)
}

/// The vType attributes of the three kinds of vehicle.
fn vtypes<'py>(py: Python<'py>, cfg: &ScenarioConfig) -> PyResult<Bound<'py, PyDict>> {
    let types = PyDict::new(py);
    let common = |d: &Bound<'_, PyDict>| -> PyResult<()> {
        d.set_item("length", cfg.vehicle_length)?;
        d.set_item("width", cfg.vehicle_width)?;
        d.set_item("speedFactor", 1.0)?;
        d.set_item("speedDev", 0.0)?;
        d.set_item("emergencyDecel", -cfg.a_min)?;
        Ok(())
    };
    // Agents: Krauss with sigma 0 and reaction time dt, so that SUMO's safe-speed check caps a
    // commanded speed only where the vehicle could otherwise not stop behind its leader (the
    // driving world's safety layer); acceleration bounds [a_min, a_max].
    let agent = PyDict::new(py);
    common(&agent)?;
    agent.set_item("carFollowModel", "Krauss")?;
    agent.set_item("sigma", 0.0)?;
    agent.set_item("tau", cfg.dt)?;
    agent.set_item("accel", cfg.a_max)?;
    agent.set_item("decel", -cfg.a_min)?;
    agent.set_item("minGap", cfg.safety_gap)?;
    agent.set_item("maxSpeed", cfg.speed_limit)?;
    types.set_item("agent", agent)?;
    // Humans: SUMO's IDM with the scenario's constants (minGap is IDM's s0); the lane changers
    // add LC2013. Each human's desired speed v0 is its maxSpeed, set after insertion.
    for (name, lc) in [("idm", false), ("lc", true)] {
        let h = PyDict::new(py);
        common(&h)?;
        h.set_item("carFollowModel", "IDM")?;
        h.set_item("accel", cfg.idm.accel)?;
        h.set_item("decel", cfg.idm.decel)?;
        h.set_item("tau", cfg.idm.time_headway)?;
        h.set_item("delta", cfg.idm.delta)?;
        h.set_item("minGap", cfg.idm.s0)?;
        h.set_item("maxSpeed", cfg.speed_limit)?;
        if lc {
            h.set_item("laneChangeModel", "LC2013")?;
        }
        types.set_item(name, h)?;
    }
    Ok(types)
}

/// The `types` key of vehicle `i`'s kind in [`vtypes`].
fn kind_name(cfg: &ScenarioConfig, i: usize) -> &'static str {
    match eftb_driving::world::kind_of(cfg, i) {
        VehicleKind::Agent => "agent",
        VehicleKind::Idm => "idm",
        VehicleKind::LaneChanger => "lc",
    }
}
