//! The ring-road world: vehicles in road coordinates, the step (lane changes, car following, the
//! safety layer), humans' IDM and MOBIL, and the rapier2d bodies that mirror the vehicles.
//!
//! ## One step
//!
//! 1. **Lane changes**, vehicle by vehicle in index order. A requested change (agents: the
//!    discrete action; lane-changing humans: MOBIL) to a lane that does not exist, or whose gap
//!    is occupied, is refused (agents then get `r_fail`). The gap test is geometric: a clearance
//!    box (the vehicle's box in the target lane, the full lane wide, stretched forwards and
//!    backwards by the room the safety layer needs with each neighbour's speed) is tested with
//!    parry2d against the footprint of every vehicle occupying the target lane. An accepted change
//!    switches the vehicle's lane at once and moves it sideways over `lane_change_time`; while it
//!    moves it occupies both lanes, so vehicles in either lane treat it as a leader or follower.
//!    A command during a lane change is ignored.
//! 2. **Car following**: agents' commanded accelerations, humans' IDM accelerations (plus noise),
//!    clipped to `[a_min, a_max]`; the new speed `v + dt a` is clipped to `[0, v_max]`.
//! 3. **Safety layer** (SUMO's default speed mode): each vehicle's new speed is capped, leader by
//!    leader in every lane it occupies, so it can always stop behind them
//!    ([`crate::models::safe_speed`]); each cap that bites counts one intervention.
//! 4. **Integration**: `x' = x + dt v'` (SUMO's Euler rule), lateral moves, then the rapier bodies
//!    are moved and rapier's collision pipeline reports touching vehicles.

mod lanes;
mod placement;
mod vehicle;

use std::sync::Arc;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::config::ScenarioConfig;
use crate::models::safe_speed;
use crate::observation::{find_neighbours, Neighbours};
use crate::physics::Physics;
pub use crate::road::{signed_wrap, wrap};
use crate::road::{RoadView, VehicleState};

use vehicle::occupied_lanes;
pub use vehicle::{kind_of, Command, Vehicle, VehicleKind};

/// The serialisable part of the world ([`World::snapshot`]); the rest is derived from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldSnapshot {
    /// Every vehicle, by index (agents, then IDM humans, then lane-changing humans).
    pub vehicles: Vec<Vehicle>,
    /// The world's random stream where it stands now (the humans' IDM noise draws to come), so
    /// a restored world continues the same episode.
    pub rng: ChaCha8Rng,
}

/// The ring road with its vehicles. Cheap to clone (a fork of the world).
#[derive(Clone)]
pub struct World {
    cfg: Arc<ScenarioConfig>,
    vehicles: Vec<Vehicle>,
    rng: ChaCha8Rng,
    /// Vehicle indices by position (ties by index); maintained by insertion sort.
    order: Vec<u32>,
    /// For each lane, the vehicles occupying it, by position.
    lane_lists: Vec<Vec<u32>>,
    physics: Physics,
    touching: Vec<(usize, usize)>,
    scratch_speed: Vec<f64>,
    scratch_pose: Vec<(f64, f64)>,
    scratch_pairs: Vec<(usize, usize)>,
    lc_steps: u32,
    half_body_lanes: f64,
}

impl World {
    /// A world for `cfg`, reset from `seed`.
    pub fn new(cfg: impl Into<Arc<ScenarioConfig>>, seed: u64) -> Self {
        let cfg: Arc<ScenarioConfig> = cfg.into();
        let lc_steps = (cfg.lane_change_time / cfg.dt).round().max(1.0) as u32;
        let half_body_lanes = cfg.vehicle_width / cfg.lane_width * 0.5;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let vehicles = placement::place(&cfg, &mut rng);
        Self::from_parts(cfg, vehicles, rng, lc_steps, half_body_lanes)
    }

    fn from_parts(
        cfg: Arc<ScenarioConfig>,
        vehicles: Vec<Vehicle>,
        rng: ChaCha8Rng,
        lc_steps: u32,
        half_body_lanes: f64,
    ) -> Self {
        let poses: Vec<(f64, f64)> = vehicles.iter().map(|v| chart_pose(&cfg, v)).collect();
        let physics = Physics::new(&poses, cfg.length, cfg.vehicle_length, cfg.vehicle_width);
        let n = vehicles.len();
        let mut w = Self {
            lane_lists: vec![Vec::with_capacity(n); cfg.lanes],
            cfg,
            vehicles,
            rng,
            order: (0..n as u32).collect(),
            physics,
            touching: Vec::new(),
            scratch_speed: vec![0.0; n],
            scratch_pose: Vec::with_capacity(n),
            scratch_pairs: Vec::new(),
            lc_steps,
            half_body_lanes,
        };
        w.rebuild_lists();
        w.sync_physics();
        w
    }

    /// Restore a world from a [`World::snapshot`] of one with the same configuration.
    pub fn from_snapshot(
        cfg: impl Into<Arc<ScenarioConfig>>,
        snap: WorldSnapshot,
    ) -> Result<Self, String> {
        let cfg: Arc<ScenarioConfig> = cfg.into();
        if snap.vehicles.len() != cfg.n_vehicles() {
            return Err(format!(
                "{} vehicles, the scenario has {}",
                snap.vehicles.len(),
                cfg.n_vehicles()
            ));
        }
        for (i, v) in snap.vehicles.iter().enumerate() {
            let want = kind_of(&cfg, i);
            if v.kind != want {
                return Err(format!(
                    "vehicle {i} is {:?}, the scenario has {want:?}",
                    v.kind
                ));
            }
            let ok = v.lane < cfg.lanes
                && (0.0..cfg.length).contains(&v.position)
                && (0.0..=cfg.speed_limit).contains(&v.speed)
                && v.lateral.is_finite();
            if !ok {
                return Err(format!(
                    "vehicle {i} has a lane, position, speed or lateral out of range"
                ));
            }
        }
        let lc_steps = (cfg.lane_change_time / cfg.dt).round().max(1.0) as u32;
        let hw = cfg.vehicle_width / cfg.lane_width * 0.5;
        Ok(Self::from_parts(cfg, snap.vehicles, snap.rng, lc_steps, hw))
    }

    /// The serialisable state (vehicles and the random stream).
    pub fn snapshot(&self) -> WorldSnapshot {
        WorldSnapshot {
            vehicles: self.vehicles.clone(),
            rng: self.rng.clone(),
        }
    }

    /// The scenario this world was built from.
    pub fn config(&self) -> &ScenarioConfig {
        &self.cfg
    }

    /// Every vehicle, by index (agents first, then IDM humans, then lane-changing humans).
    pub fn vehicles(&self) -> &[Vehicle] {
        &self.vehicles
    }

    /// Every vehicle's `(lane, position, speed)`, by vehicle index (agents first).
    pub fn vehicle_states(&self) -> Vec<VehicleState> {
        self.vehicles.iter().map(Vehicle::state).collect()
    }

    /// The road as the observation sees it.
    pub fn road(&self) -> RoadView {
        RoadView::of(&self.cfg)
    }

    /// The touching pairs after the last step (parry2d's test of the rapier colliders).
    pub fn touching(&self) -> &[(usize, usize)] {
        &self.touching
    }

    /// Every touching pair by rapier's full collision pipeline (an independent cross-check of
    /// [`World::touching`]; costs more than a step).
    pub fn rapier_contacts(&mut self) -> Vec<(usize, usize)> {
        self.physics.rapier_contacts()
    }

    /// The rapier side (bodies and colliders), for inspection.
    pub fn physics(&self) -> &Physics {
        &self.physics
    }

    /// The leaders and followers vehicle `i` senses (left, same, right lane), among all others.
    pub fn neighbours(&self, i: usize) -> Neighbours {
        let ego = self.vehicles[i].state();
        find_neighbours(
            &self.road(),
            &ego,
            self.vehicles
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(j, v)| (j, v.state())),
        )
    }

    /// The chart pose `(x, y)` of vehicle `i` (x = arc length, y = lateral offset in metres).
    pub fn chart_pose(&self, i: usize) -> (f64, f64) {
        chart_pose(&self.cfg, &self.vehicles[i])
    }

    /// Advance one step. `commands[i]` drives agent `i` (vehicle `i`); `None` drives the agents
    /// by IDM toward their `v*` without lane changes (warm-up).
    pub fn step(&mut self, commands: Option<&[Command]>) {
        let n = self.vehicles.len();
        let cfg = Arc::clone(&self.cfg);
        for v in &mut self.vehicles {
            v.lane_change = 0;
            v.lane_change_failed = false;
            v.intervened = false;
            v.collided = false;
        }

        // 1. Lane changes, in index order; each accepted change is seen by the next check.
        for i in 0..n {
            let request = match self.vehicles[i].kind {
                VehicleKind::Agent => commands.map_or(0, |c| c[i].lane_change),
                VehicleKind::LaneChanger => {
                    let v = &self.vehicles[i];
                    if v.lc_steps_left == 0 && v.cooldown == 0 {
                        self.mobil_choice(i).map_or(0, |t| t as i32 - v.lane as i32)
                    } else {
                        0
                    }
                }
                VehicleKind::Idm => 0,
            };
            if self.vehicles[i].cooldown > 0 {
                self.vehicles[i].cooldown -= 1;
            }
            if request == 0 || self.vehicles[i].lc_steps_left > 0 {
                continue; // nothing asked, or busy changing lanes (ignored)
            }
            let target = self.vehicles[i].lane as i64 + request as i64;
            let ok = target >= 0
                && (target as usize) < cfg.lanes
                && self.lane_change_feasible(i, target as usize);
            if !ok {
                self.vehicles[i].lane_change_failed = self.vehicles[i].kind == VehicleKind::Agent;
                continue;
            }
            let target = target as usize;
            let v = &mut self.vehicles[i];
            v.lane = target;
            v.lc_steps_left = self.lc_steps;
            v.lane_change = request;
            if v.kind == VehicleKind::LaneChanger {
                v.cooldown = (cfg.mobil.cooldown / cfg.dt).round() as u32;
            }
            insert_sorted(&mut self.lane_lists[target], i as u32, &self.vehicles);
        }

        // 2-3. Car following and the safety layer, all from the state before the step.
        let b = -cfg.a_min;
        for i in 0..n {
            let v = &self.vehicles[i];
            let mut a = match (v.kind, commands) {
                (VehicleKind::Agent, Some(c)) => c[i].accel,
                _ => {
                    let mut a = self.idm_accel_in(i, v.lane, usize::MAX);
                    if v.kind != VehicleKind::Agent && cfg.idm.noise > 0.0 {
                        let z: f64 = StandardNormal.sample(&mut self.rng);
                        a += cfg.dt.sqrt() * cfg.idm.noise * z;
                    }
                    a
                }
            };
            let v = &self.vehicles[i];
            a = if v.kind == VehicleKind::Agent {
                let (lo, hi) = cfg.agent_accel_bounds();
                a.clamp(lo, hi)
            } else {
                a.clamp(cfg.a_min, cfg.a_max)
            };
            let mut v_new = (v.speed + cfg.dt * a).clamp(0.0, cfg.speed_limit);
            if cfg.safety {
                let floor = (v.speed - b * cfg.dt).max(0.0);
                let mut capped = false;
                for lane in occupied_lanes(v, self.half_body_lanes, cfg.lanes)
                    .into_iter()
                    .flatten()
                {
                    if let Some((_, gap, vl)) = self.leader_in_lane(lane, v.position, i) {
                        let cap = safe_speed(gap, vl, b, cfg.dt, cfg.safety_gap);
                        if v_new > cap {
                            // Never below what braking at -a_min reaches.
                            v_new = cap.max(floor);
                            capped = true;
                        }
                    }
                }
                if capped {
                    let v = &mut self.vehicles[i];
                    v.intervened = true;
                    v.interventions += 1;
                }
            }
            self.scratch_speed[i] = v_new;
        }

        // 4. Integrate.
        for (v, &v_new) in self.vehicles.iter_mut().zip(&self.scratch_speed) {
            v.accel = (v_new - v.speed) / cfg.dt;
            v.speed = v_new;
            v.position = wrap(v.position + cfg.dt * v_new, cfg.length);
            if v.lc_steps_left > 0 {
                v.lateral += (v.lane as f64 - v.lateral) / v.lc_steps_left as f64;
                v.lc_steps_left -= 1;
                if v.lc_steps_left == 0 {
                    v.lateral = v.lane as f64;
                }
            }
        }
        self.rebuild_lists();
        self.sync_physics();
    }

    fn sync_physics(&mut self) {
        let mut poses = std::mem::take(&mut self.scratch_pose);
        poses.clear();
        poses.extend(self.vehicles.iter().map(|v| chart_pose(&self.cfg, v)));
        self.physics.update(&poses);
        self.scratch_pose = poses;
        // Two bodies can only overlap if they share a lane they occupy and are less than a
        // vehicle length apart: scan each lane's list (sorted by position, cyclic) for such pairs.
        let mut cand = std::mem::take(&mut self.scratch_pairs);
        cand.clear();
        let (len, ring) = (self.cfg.vehicle_length, self.cfg.length);
        for list in &self.lane_lists {
            let n = list.len();
            for a in 0..n {
                for step in 1..n {
                    let b = (a + step) % n;
                    let (i, j) = (list[a] as usize, list[b] as usize);
                    let d = wrap(self.vehicles[j].position - self.vehicles[i].position, ring);
                    if d > len {
                        break;
                    }
                    cand.push((i, j));
                }
            }
        }
        self.physics
            .touching_pairs(cand.iter().copied(), &mut self.touching);
        self.scratch_pairs = cand;
        for &(i, j) in &self.touching {
            self.vehicles[i].collided = true;
            self.vehicles[j].collided = true;
        }
    }

    /// Re-sort by position (insertion sort: the order barely changes in a step) and refill each
    /// lane's list of occupying vehicles.
    fn rebuild_lists(&mut self) {
        let vs = &self.vehicles;
        let key = |j: u32| (vs[j as usize].position, j);
        for k in 1..self.order.len() {
            let mut m = k;
            while m > 0 && key(self.order[m - 1]) > key(self.order[m]) {
                self.order.swap(m - 1, m);
                m -= 1;
            }
        }
        for l in &mut self.lane_lists {
            l.clear();
        }
        for &j in &self.order {
            for lane in occupied_lanes(&vs[j as usize], self.half_body_lanes, self.cfg.lanes)
                .into_iter()
                .flatten()
            {
                self.lane_lists[lane].push(j);
            }
        }
    }
}

fn insert_sorted(list: &mut Vec<u32>, i: u32, vs: &[Vehicle]) {
    if list.contains(&i) {
        return;
    }
    let key = |j: u32| (vs[j as usize].position, j);
    let at = list.partition_point(|&j| key(j) < key(i));
    list.insert(at, i);
}

pub(crate) fn chart_pose(cfg: &ScenarioConfig, v: &Vehicle) -> (f64, f64) {
    (v.position, (v.lateral + 0.5) * cfg.lane_width)
}
