//! Driver models and the safety layer's kinematics: IDM car following, the IDM uniform-flow
//! equilibrium, and the stopping-distance rule behind the safety layer.

use crate::config::IdmConfig;

/// IDM parameters of one driver (desired speed `v0` plus the shared constants).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Idm {
    /// Desired speed (m/s): a human's draw from the scenario's range, an agent's `v*` in warm-up.
    pub v0: f64,
    /// Safe time headway `T` (s).
    pub time_headway: f64,
    /// Maximum acceleration `a` (m/s^2).
    pub accel: f64,
    /// Comfortable deceleration `b` (m/s^2, positive).
    pub decel: f64,
    /// Acceleration exponent `delta` (FLOW's default 4).
    pub delta: f64,
    /// Jam distance `s0`, the gap kept at standstill (m).
    pub s0: f64,
}

impl Idm {
    /// A driver with desired speed `v0` (m/s) and the scenario's shared IDM constants.
    pub fn new(v0: f64, c: &IdmConfig) -> Self {
        Self {
            v0,
            time_headway: c.time_headway,
            accel: c.accel,
            decel: c.decel,
            delta: c.delta,
            s0: c.s0,
        }
    }

    /// The IDM acceleration at speed `v` behind a leader `(gap, leader_speed)` (bumper to bumper),
    /// or on a free road (`None`):
    /// `a [1 - (v/v0)^delta - (s*/s)^2]`, `s* = s0 + max(0, v T + v (v - v_l) / (2 sqrt(a b)))`.
    /// A gap at or below zero gives `-inf` (the caller clips to its braking bound).
    pub fn acceleration(&self, v: f64, leader: Option<(f64, f64)>) -> f64 {
        let free = 1.0 - (v / self.v0).powf(self.delta);
        match leader {
            None => self.accel * free,
            Some((gap, vl)) => {
                if gap <= 0.0 {
                    return f64::NEG_INFINITY;
                }
                let s_star = self.s0
                    + (v * self.time_headway
                        + v * (v - vl) / (2.0 * (self.accel * self.decel).sqrt()))
                    .max(0.0);
                self.accel * (free - (s_star / gap).powi(2))
            }
        }
    }

    /// The uniform-flow equilibrium speed for a bumper-to-bumper `gap`: the `v` in `[0, v0)` at
    /// which a platoon of identical IDM drivers, equally spaced, neither accelerates nor brakes
    /// (`1 - (v/v0)^delta = ((s0 + v T) / gap)^2`), found by bisection.
    pub fn equilibrium_speed(&self, gap: f64) -> f64 {
        if gap <= self.s0 {
            return 0.0;
        }
        let f = |v: f64| self.acceleration(v, Some((gap, v)));
        let (mut lo, mut hi) = (0.0, self.v0);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if f(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    }
}

/// Distance covered by a vehicle that drives one step at speed `v` and then brakes at `b`
/// every step until it stops, with the simulator's update `x' = x + dt v'`:
/// `D(v) = dt * sum_{k >= 0} max(0, v - k b dt)`.
#[inline]
pub fn brake_distance(v: f64, b: f64, dt: f64) -> f64 {
    if v <= 0.0 {
        return 0.0;
    }
    let bdt = b * dt;
    let n = (v / bdt).floor();
    dt * ((n + 1.0) * v - bdt * n * (n + 1.0) * 0.5)
}

/// The largest speed `v` with `D(v) <= budget` ([`brake_distance`] inverted in closed form;
/// `D` is piecewise linear and increasing). A negative budget gives 0.
#[inline]
pub fn max_speed_within(budget: f64, b: f64, dt: f64) -> f64 {
    if budget <= 0.0 {
        return 0.0;
    }
    let bdt = b * dt;
    // D(n b dt) = b dt^2 n (n+1) / 2: the largest n with that <= budget.
    let n = ((-1.0 + (1.0 + 8.0 * budget / (bdt * dt)).sqrt()) * 0.5).floor();
    // Guard the floor against rounding at segment ends.
    let n = if bdt * dt * n * (n + 1.0) * 0.5 > budget {
        n - 1.0
    } else {
        n
    };
    (budget / dt + bdt * n * (n + 1.0) * 0.5) / (n + 1.0)
}

/// The safety layer's speed cap behind one leader (SUMO's default speed mode, discrete form).
///
/// Every vehicle can brake by `b` per second and every leader brakes by at most `b`, so the
/// follower must be able to stop behind the leader's worst-case stopping point, keeping
/// `safety_gap`: `D(v') <= gap - safety_gap + D(max(0, v_l - b dt))`. If that held before a
/// step it holds after it (the invariant the no-collision test checks), and braking at `b`
/// always satisfies it.
#[inline]
pub fn safe_speed(gap: f64, leader_speed: f64, b: f64, dt: f64, safety_gap: f64) -> f64 {
    let vl_min = (leader_speed - b * dt).max(0.0);
    max_speed_within(gap - safety_gap + brake_distance(vl_min, b, dt), b, dt)
}

/// The extra room (beyond `safety_gap`) a follower at `v_f` needs behind a leader at `v_l` for
/// the safety invariant to hold: `max(0, D(v_f^-) - D(v_l^-))`, where `v^- = max(0, v - b dt)`.
#[inline]
pub fn required_gap(v_follower: f64, v_leader: f64, b: f64, dt: f64, safety_gap: f64) -> f64 {
    let f = brake_distance((v_follower - b * dt).max(0.0), b, dt);
    let l = brake_distance((v_leader - b * dt).max(0.0), b, dt);
    (f - l).max(0.0) + safety_gap
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_d(v: f64, b: f64, dt: f64) -> f64 {
        let mut s = 0.0;
        let mut u = v;
        while u > 0.0 {
            s += u * dt;
            u -= b * dt;
        }
        s
    }

    #[test]
    fn brake_distance_matches_the_sum_and_inverts() {
        for &v in &[0.0, 0.05, 0.3, 0.299_999, 1.0, 2.5, 4.99, 5.0, 17.3] {
            let d = brake_distance(v, 3.0, 0.1);
            assert!((d - brute_d(v, 3.0, 0.1)).abs() < 1e-9, "v={v}");
            if v > 0.0 {
                let back = max_speed_within(d, 3.0, 0.1);
                assert!((back - v).abs() < 1e-9, "v={v} back={back}");
            }
        }
        // Increasing in the budget.
        let mut last = 0.0;
        for k in 0..500 {
            let v = max_speed_within(k as f64 * 0.05, 3.0, 0.1);
            assert!(v >= last);
            last = v;
        }
    }

    #[test]
    fn idm_equilibrium_has_zero_acceleration() {
        let idm = Idm::new(30.0, &IdmConfig::default());
        let v = idm.equilibrium_speed(230.0 / 22.0 - 5.0);
        // s* = s0 + vT = gap at equilibrium (the free term is tiny at v0 = 30).
        assert!((v - 3.4545).abs() < 0.01, "{v}");
        assert!(idm.acceleration(v, Some((230.0 / 22.0 - 5.0, v))).abs() < 1e-9);
    }
}
