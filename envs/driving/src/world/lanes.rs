//! Lane queries of the world: each vehicle's footprint, leaders and followers in a lane, the
//! geometric lane-change feasibility test (step 1 of [`super`]) and the lane-changing humans'
//! MOBIL decision with the IDM accelerations it compares.

use crate::models::{brake_distance, required_gap, Idm};
use crate::physics::boxes_intersect;
use crate::road::wrap;

use super::World;

impl World {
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

    pub(super) fn idm_of(&self, i: usize) -> Idm {
        Idm::new(self.vehicles[i].v0, &self.cfg.idm)
    }

    /// IDM acceleration of `i` behind its leader in `lane`, skipping `skip` too (for MOBIL's
    /// "what if this vehicle were gone").
    pub(super) fn idm_accel_in(&self, i: usize, lane: usize, skip: usize) -> f64 {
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
    pub(super) fn mobil_choice(&self, i: usize) -> Option<usize> {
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
}
