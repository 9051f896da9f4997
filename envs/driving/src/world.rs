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

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::config::{Placement, ScenarioConfig};
use crate::models::{brake_distance, required_gap, safe_speed, Idm};
use crate::observation::{find_neighbours, Neighbours};
use crate::physics::{boxes_intersect, Physics};
pub use crate::road::{signed_wrap, wrap};
use crate::road::{RoadView, VehicleState};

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
    pub accel: f64,
    pub lane_change: i32,
}

/// The serialisable part of the world ([`World::snapshot`]); the rest is derived from it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorldSnapshot {
    pub vehicles: Vec<Vehicle>,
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

/// Lanes a vehicle with lateral position `lat` (lane units) and half width `hw` (lane units)
/// overlaps, plus its own lane: at most two.
fn occupied_lanes(v: &Vehicle, hw: f64, lanes: usize) -> [Option<usize>; 2] {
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

impl World {
    /// A world for `cfg`, reset from `seed`.
    pub fn new(cfg: impl Into<Arc<ScenarioConfig>>, seed: u64) -> Self {
        let cfg: Arc<ScenarioConfig> = cfg.into();
        let lc_steps = (cfg.lane_change_time / cfg.dt).round().max(1.0) as u32;
        let half_body_lanes = cfg.vehicle_width / cfg.lane_width * 0.5;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let vehicles = place(&cfg, &mut rng);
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

    pub fn config(&self) -> &ScenarioConfig {
        &self.cfg
    }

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

    /// Footprint of vehicle `i` in the chart, `dx` ahead of the origin: centre and half extents.
    /// A vehicle changing lanes covers its body and its target lane.
    fn footprint(&self, i: usize, dx: f64) -> ((f32, f32), (f32, f32)) {
        let v = &self.vehicles[i];
        let w = self.cfg.lane_width;
        let hw = self.cfg.vehicle_width * 0.5;
        let y_body = (v.lateral + 0.5) * w;
        let y_lane = (v.lane as f64 + 0.5) * w;
        let (lo, hi) = (y_body.min(y_lane) - hw, y_body.max(y_lane) + hw);
        (
            (dx as f32, ((lo + hi) * 0.5) as f32),
            (
                (self.cfg.vehicle_length * 0.5) as f32,
                ((hi - lo) * 0.5) as f32,
            ),
        )
    }

    /// Whether vehicle `i` may start a lane change into `target` now (the lane must exist; see the
    /// module docs for the geometric gap test).
    pub fn lane_change_feasible(&self, i: usize, target: usize) -> bool {
        if target >= self.cfg.lanes || self.vehicles[i].lc_steps_left > 0 {
            return false;
        }
        let me = &self.vehicles[i];
        let cfg = &self.cfg;
        let b = -cfg.a_min;
        let half_len = cfg.vehicle_length * 0.5;
        let y_target = (target as f64 + 0.5) * cfg.lane_width;
        let half_lane = (cfg.lane_width * 0.5 - 1e-4) as f32;
        // The farthest any clearance box reaches, to skip far vehicles cheaply.
        let reach =
            cfg.vehicle_length + brake_distance(cfg.speed_limit, b, cfg.dt) + cfg.safety_gap + 1.0;
        for &j in &self.lane_lists[target] {
            let j = j as usize;
            if j == i {
                continue;
            }
            let other = &self.vehicles[j];
            // j as a leader (ahead by `fwd`) and as a follower (behind by `L - fwd`): on a ring
            // it is both; each side within reach gets its own clearance box.
            let fwd = wrap(other.position - me.position, cfg.length);
            let bwd = cfg.length - fwd;
            if fwd <= reach {
                // The box reaches forward by the room i needs behind j.
                let front = required_gap(me.speed, other.speed, b, cfg.dt, cfg.safety_gap);
                let (c2, h2) = self.footprint(j, fwd);
                let c1 = ((front * 0.5) as f32, y_target as f32);
                let h1 = ((half_len + front * 0.5) as f32, half_lane);
                if boxes_intersect(c1, h1, c2, h2) {
                    return false;
                }
            }
            if bwd <= reach {
                // The box reaches backward by the room j needs behind i.
                let back = required_gap(other.speed, me.speed, b, cfg.dt, cfg.safety_gap);
                let (c2, h2) = self.footprint(j, -bwd);
                let c1 = ((-back * 0.5) as f32, y_target as f32);
                let h1 = ((half_len + back * 0.5) as f32, half_lane);
                if boxes_intersect(c1, h1, c2, h2) {
                    return false;
                }
            }
        }
        true
    }

    /// Leader of a vehicle at `position` (not `exclude`) among those occupying `lane`:
    /// `(index, bumper gap, speed)`.
    pub fn leader_in_lane(
        &self,
        lane: usize,
        position: f64,
        exclude: usize,
    ) -> Option<(usize, f64, f64)> {
        self.leader_skipping(lane, position, exclude, exclude)
    }

    /// Follower of a vehicle at `position` (not `exclude`) among those occupying `lane`.
    pub fn follower_in_lane(
        &self,
        lane: usize,
        position: f64,
        exclude: usize,
    ) -> Option<(usize, f64, f64)> {
        let list = &self.lane_lists[lane];
        if list.is_empty() {
            return None;
        }
        let end = list.partition_point(|&j| self.vehicles[j as usize].position < position);
        let n = list.len();
        for k in 0..n {
            let j = list[(end + n - 1 - k) % n] as usize;
            if j != exclude {
                let d = wrap(position - self.vehicles[j].position, self.cfg.length);
                return Some((j, d - self.cfg.vehicle_length, self.vehicles[j].speed));
            }
        }
        None
    }

    fn idm_of(&self, i: usize) -> Idm {
        Idm::new(self.vehicles[i].v0, &self.cfg.idm)
    }

    /// IDM acceleration of `i` behind its leader in `lane`, skipping `skip` too (for MOBIL's
    /// "what if this vehicle were gone").
    fn idm_accel_in(&self, i: usize, lane: usize, skip: usize) -> f64 {
        let v = &self.vehicles[i];
        let leader = self.leader_skipping(lane, v.position, i, skip);
        self.idm_of(i)
            .acceleration(v.speed, leader.map(|(_, g, s)| (g, s)))
    }

    fn leader_skipping(
        &self,
        lane: usize,
        position: f64,
        a: usize,
        b: usize,
    ) -> Option<(usize, f64, f64)> {
        let list = &self.lane_lists[lane];
        if list.is_empty() {
            return None;
        }
        let start = list.partition_point(|&j| self.vehicles[j as usize].position <= position);
        for k in 0..list.len() {
            let j = list[(start + k) % list.len()] as usize;
            if j != a && j != b {
                let d = wrap(self.vehicles[j].position - position, self.cfg.length);
                return Some((j, d - self.cfg.vehicle_length, self.vehicles[j].speed));
            }
        }
        None
    }

    /// MOBIL's choice for lane-changing human `i`: the lane (left tried first) with the largest
    /// incentive above the threshold whose new follower need not brake harder than `b_safe`.
    fn mobil_choice(&self, i: usize) -> Option<usize> {
        let me = &self.vehicles[i];
        let m = &self.cfg.mobil;
        let idm = self.idm_of(i);
        let cur = me.lane;
        let a_me = self.idm_accel_in(i, cur, usize::MAX);
        // Old follower: behind me now; after I leave it follows my leader.
        let old_f = self.follower_in_lane(cur, me.position, i);
        let old_gain = match old_f {
            Some((o, _, _)) => {
                let before = self.idm_accel_in(o, cur, usize::MAX);
                let after = self.idm_accel_in(o, cur, i);
                after - before
            }
            None => 0.0,
        };
        let mut best: Option<(f64, usize)> = None;
        for d in [1i64, -1] {
            let t = cur as i64 + d;
            if t < 0 || t >= self.cfg.lanes as i64 {
                continue;
            }
            let t = t as usize;
            let lead = self.leader_in_lane(t, me.position, i);
            let a_me_new = idm.acceleration(me.speed, lead.map(|(_, g, s)| (g, s)));
            let mut new_gain = 0.0;
            if let Some((n, gap_n, _)) = self.follower_in_lane(t, me.position, i) {
                let n_idm = self.idm_of(n);
                let vn = self.vehicles[n].speed;
                let before = self.idm_accel_in(n, t, usize::MAX);
                let after = n_idm.acceleration(vn, Some((gap_n, me.speed)));
                if after < -m.b_safe {
                    continue;
                }
                new_gain = after - before;
            }
            let incentive = a_me_new - a_me + m.politeness * (new_gain + old_gain);
            let better = match best {
                None => true,
                Some((b, _)) => incentive > b,
            };
            if incentive > m.threshold && better {
                best = Some((incentive, t));
            }
        }
        best.map(|(_, t)| t)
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
            a = a.clamp(cfg.a_min, cfg.a_max);
            let v = &self.vehicles[i];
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

fn chart_pose(cfg: &ScenarioConfig, v: &Vehicle) -> (f64, f64) {
    (v.position, (v.lateral + 0.5) * cfg.lane_width)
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

/// Initial placement (see [`Placement`]).
fn place(cfg: &ScenarioConfig, rng: &mut ChaCha8Rng) -> Vec<Vehicle> {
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
