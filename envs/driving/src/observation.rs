//! The paper's observation (Appendix G) and the neighbour search behind it.
//!
//! One code path builds every observation: [`find_neighbours`] picks, among a set of vehicle
//! states, the nearest leader and follower in the ego's left, same and right lanes, and
//! [`write_observation`] turns them into the 14 values. `DrivingEnv::observe` ([`eftb_api::Env::observe`]) calls
//! [`observation_from_neighbours`] with every other vehicle; the EFT agent's kinematic `D`
//! (Algorithm 3) calls it with the one-step-moved visible vehicles.
//!
//! ## The 14 values, in order
//!
//! | index | value | normalisation |
//! |---|---|---|
//! | 0 | own speed `v` | `v / v_max`, in `[0, 1]` |
//! | 1..=3 | `dv` of the leader in the left, same, right lane | `(v_n - v) / v_max`, in `[-1, 1]` |
//! | 4..=6 | `dv` of the follower in the left, same, right lane | same |
//! | 7..=9 | `dp` of the leader in the left, same, right lane | bumper-to-bumper gap / ring length |
//! | 10..=12 | `dp` of the follower in the left, same, right lane | same |
//! | 13 | lane index `k` | `k / (L - 1)` (0 on a one-lane road), in `[0, 1]` |
//!
//! "Left" is lane `k + 1` (inwards), "right" lane `k - 1` (outwards). Gaps are measured along the
//! ring, bumper to bumper, so a gap is in `[0, 1)` in the ego's own lane and can be slightly
//! negative in a neighbouring lane (a vehicle alongside). On a ring the nearest vehicle ahead
//! and the nearest behind are found going around the whole ring, so with one other vehicle in a
//! lane it is both leader and follower (as in FLOW).
//!
//! ## Missing neighbours (documented convention)
//!
//! * A lane that exists but holds no other vehicle (or none within `sensing_range`): `dv = 0`,
//!   `dp = 1` (a free lane: the whole ring of room).
//! * A lane that does not exist (left of the innermost, right of the outermost): `dv = 0`,
//!   `dp = 0` (no room at all: moving there is refused with `r_fail`).

pub use crate::road::{RoadView, VehicleState};

/// Length of the observation vector.
pub const OBS_DIM: usize = 14;

/// One sensed neighbour: which vehicle (an index into the set searched), its bumper-to-bumper
/// gap to the ego (m) and its speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour {
    /// The id paired with its state in the search's input (a vehicle index in the world).
    pub id: usize,
    /// Bumper-to-bumper distance along the ring (m): centre-to-centre minus one vehicle
    /// length, so negative when the boxes overlap.
    pub gap: f64,
    /// Its speed (m/s).
    pub speed: f64,
}

/// Slot order of [`Neighbours`]: left, same, right lane.
pub const LEFT: usize = 0;
/// Slot of the ego's own lane (see [`LEFT`]).
pub const SAME: usize = 1;
/// Slot of the lane to the right, one lane outwards (see [`LEFT`]).
pub const RIGHT: usize = 2;

/// The nearest leader and follower in the left, same and right lanes (`None`: none there).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Neighbours {
    /// The nearest vehicle ahead per slot ([`LEFT`], [`SAME`], [`RIGHT`]); `None` when the lane
    /// is missing, empty, or its nearest is beyond the sensing range.
    pub leader: [Option<Neighbour>; 3],
    /// The nearest vehicle behind per slot; `None` as for `leader`. On a lane with one other
    /// vehicle, it is both leader and follower.
    pub follower: [Option<Neighbour>; 3],
    /// Whether the left / same / right lane exists.
    pub lane_exists: [bool; 3],
}

impl Neighbours {
    /// The distinct ids of every sensed neighbour, ascending.
    pub fn ids(&self, out: &mut Vec<usize>) {
        out.clear();
        for n in self.leader.iter().chain(&self.follower).flatten() {
            out.push(n.id);
        }
        out.sort_unstable();
        out.dedup();
    }
}

/// Search `others` (pairs of id and state; the ego must not be among them) for the ego's
/// nearest leader and follower in each of its left, same and right lanes.
pub fn find_neighbours<I>(road: &RoadView, ego: &VehicleState, others: I) -> Neighbours
where
    I: IntoIterator<Item = (usize, VehicleState)>,
{
    let k = ego.lane as i64;
    let mut nb = Neighbours {
        lane_exists: [k + 1 < road.lanes as i64, true, k >= 1 && road.lanes > 1],
        ..Default::default()
    };
    let mut best_ahead = [f64::INFINITY; 3];
    let mut best_behind = [f64::INFINITY; 3];
    let range = road.sensing_range.unwrap_or(f64::INFINITY);
    for (id, o) in others {
        let slot = match o.lane as i64 - k {
            1 => LEFT,
            0 => SAME,
            -1 => RIGHT,
            _ => continue,
        };
        // Distances going around the ring, centre to centre, in [0, L).
        let ahead = road.wrap(o.position - ego.position);
        let behind = if ahead > 0.0 {
            road.length - ahead
        } else {
            0.0
        };
        if ahead < best_ahead[slot] {
            let gap = ahead - road.vehicle_length;
            if gap <= range {
                best_ahead[slot] = ahead;
                nb.leader[slot] = Some(Neighbour {
                    id,
                    gap,
                    speed: o.speed,
                });
            }
        }
        if behind < best_behind[slot] {
            let gap = behind - road.vehicle_length;
            if gap <= range {
                best_behind[slot] = behind;
                nb.follower[slot] = Some(Neighbour {
                    id,
                    gap,
                    speed: o.speed,
                });
            }
        }
    }
    nb
}

/// `(dv, dp)` of one slot, normalised, with the missing-neighbour convention.
#[inline]
pub fn slot_values(
    road: &RoadView,
    ego_speed: f64,
    n: Option<Neighbour>,
    exists: bool,
) -> (f32, f32) {
    match (exists, n) {
        (false, _) => (0.0, 0.0),
        (true, None) => (0.0, 1.0),
        (true, Some(n)) => (
            ((n.speed - ego_speed) / road.speed_limit) as f32,
            (n.gap / road.length) as f32,
        ),
    }
}

/// Write the 14 observation values (see the module docs) for `ego` with neighbours `nb`.
pub fn write_observation(road: &RoadView, ego: &VehicleState, nb: &Neighbours, out: &mut [f32]) {
    assert_eq!(
        out.len(),
        OBS_DIM,
        "observation buffer must have {OBS_DIM} values"
    );
    out[0] = (ego.speed / road.speed_limit) as f32;
    for slot in 0..3 {
        let (dv, dp) = slot_values(road, ego.speed, nb.leader[slot], nb.lane_exists[slot]);
        out[1 + slot] = dv;
        out[7 + slot] = dp;
        let (dv, dp) = slot_values(road, ego.speed, nb.follower[slot], nb.lane_exists[slot]);
        out[4 + slot] = dv;
        out[10 + slot] = dp;
    }
    out[13] = if road.lanes > 1 {
        ego.lane as f32 / (road.lanes - 1) as f32
    } else {
        0.0
    };
}

/// The ego's observation built from a set of other vehicles' states (the ego not among them):
/// [`find_neighbours`] then [`write_observation`]. The environment's own `observe` is this
/// function applied to every other vehicle, so a caller that moves the visible vehicles one
/// step kinematically ([`RoadView::advance`]) and calls it gets the authors' one-step `D`.
pub fn observation_from_neighbours(
    road: &RoadView,
    ego: &VehicleState,
    others: &[VehicleState],
    out: &mut [f32],
) -> Neighbours {
    let nb = find_neighbours(road, ego, others.iter().copied().enumerate());
    write_observation(road, ego, &nb, out);
    nb
}
