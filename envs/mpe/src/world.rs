//! mpe2 1.1.1's world physics (`mpe2/_mpe_utils/core.py`), in f64 with the same operation order.
//!
//! Entities are the agents followed by the landmarks. Per step:
//! 1. each agent's force is its action `u` (already scaled by its sensitivity);
//! 2. every pair of colliding entities `(a, b)`, `a < b`, adds the soft contact force
//!    `F = contact_force * (p_a - p_b) / |p_a - p_b| * k * logaddexp(0, -(|p_a - p_b| - (s_a + s_b)) / k)`
//!    to `a` and `-F` to `b` (only movable entities receive forces), in mpe2's pair order;
//! 3. each agent integrates `p += v dt`, `v = v (1 - damping) + (F / m) dt`, and its speed is
//!    clipped to `max_speed` when it has one.

/// Simulation step (`World.dt`).
pub const DT: f64 = 0.1;
/// Velocity damping per step (`World.damping`).
pub const DAMPING: f64 = 0.25;
/// Contact stiffness (`World.contact_force`).
pub const CONTACT_FORCE: f64 = 1e2;
/// Contact softness (`World.contact_margin`).
pub const CONTACT_MARGIN: f64 = 1e-3;
/// Mass of every entity (`Entity.initial_mass`).
pub const MASS: f64 = 1.0;
/// Action sensitivity of agents without their own `accel`.
pub const DEFAULT_SENSITIVITY: f64 = 5.0;

/// Below this argument `exp` is exactly zero in f64, so the contact term vanishes.
const EXP_UNDERFLOW: f64 = -750.0;

/// Pairs farther apart than `dist_min + FAR` have `x = -(dist - dist_min) / CONTACT_MARGIN`
/// below -760, well under [`EXP_UNDERFLOW`]: they are skipped on the squared distance, before
/// the square root and the division (the margin of 10 in `x` dwarfs any rounding, so exactly
/// the pairs the full test skips, and a few more near -750 that it would also skip).
const FAR: f64 = 0.76;

/// Below this `log1p(y)` is `y` itself in f64 (`y - y^2/2` is within half an ulp of `y`, and
/// glibc's `log1p`, which NumPy calls, returns its argument there).
const LOG1P_IDENTITY: f64 = 1.0 / 18_014_398_509_481_984.0; // 2^-54

/// Fixed properties of one agent.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentProps {
    /// Radius in mpe2's world units (spread and adversary 0.15; tag 0.075 for adversaries,
    /// 0.05 for good agents); two entities touch when their distance is below the sum of radii.
    pub size: f64,
    /// Multiplies the action into a force (`accel`, or 5.0).
    pub sensitivity: f64,
    /// Speed clip after each step, in world units per unit time (tag: 1.0 for adversaries, 1.3
    /// for good agents); `None` for no clip (spread, adversary).
    pub max_speed: Option<f64>,
    /// Whether it takes part in contact forces (false for every simple_adversary agent).
    pub collide: bool,
    /// Whether it is on the adversary team (simple_adversary's `adversary_0`, simple_tag's
    /// predators); adversaries come first in the agent order.
    pub adversary: bool,
}

/// The world's fixed layout: agents, landmarks and the precomputed contact pairs.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Every agent's properties, in mpe2's agent order (entities `0..n_agents()`).
    pub agents: Vec<AgentProps>,
    /// Landmarks, the entities after the agents (spread and adversary: `N`; tag: its
    /// obstacles, possibly 0). They never move.
    pub n_landmarks: usize,
    /// Radius of every landmark in world units (spread 0.05, adversary 0.08, tag obstacles 0.2).
    pub landmark_size: f64,
    /// Whether landmarks push agents by contact (only simple_tag's obstacles do).
    pub landmark_collide: bool,
    /// Entity pairs `(a, b, s_a + s_b, (s_a + s_b + FAR)^2)` with `a < b` that exert contact
    /// forces, in mpe2's order.
    pairs: Vec<(usize, usize, f64, f64)>,
}

impl Layout {
    /// The layout with its contact pairs precomputed: every `(a, b)`, `a < b`, where both
    /// collide and `a` is an agent, in mpe2's double-loop order.
    pub fn new(
        agents: Vec<AgentProps>,
        n_landmarks: usize,
        landmark_size: f64,
        landmark_collide: bool,
    ) -> Self {
        let na = agents.len();
        let size = |e: usize| {
            if e < na {
                agents[e].size
            } else {
                landmark_size
            }
        };
        let collide = |e: usize| {
            if e < na {
                agents[e].collide
            } else {
                landmark_collide
            }
        };
        let mut pairs = Vec::new();
        for a in 0..na + n_landmarks {
            for b in a + 1..na + n_landmarks {
                // Landmarks never move, so landmark-landmark pairs change nothing.
                if collide(a) && collide(b) && a < na {
                    let dist_min = size(a) + size(b);
                    pairs.push((a, b, dist_min, (dist_min + FAR) * (dist_min + FAR)));
                }
            }
        }
        Self {
            agents,
            n_landmarks,
            landmark_size,
            landmark_collide,
            pairs,
        }
    }

    /// The number of agents (the first entities).
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }

    /// Agents plus landmarks: the length of the `pos` slice [`step`] takes.
    pub fn n_entities(&self) -> usize {
        self.agents.len() + self.n_landmarks
    }
}

/// `numpy.logaddexp(0, x)`, same branches as NumPy's `npy_logaddexp`.
#[inline]
pub fn logaddexp0(x: f64) -> f64 {
    if x == 0.0 {
        std::f64::consts::LN_2
    } else if -x > 0.0 {
        let y = x.exp();
        // Most contact terms are of far-apart pairs: skip log1p where it is the identity.
        if y < LOG1P_IDENTITY {
            y
        } else {
            y.ln_1p()
        }
    } else {
        x + (-x).exp().ln_1p()
    }
}

/// One physics step. `pos` holds every entity (agents first), `vel` and `force` the agents;
/// `force` must hold each agent's action force on entry and is consumed.
#[inline]
pub fn step(layout: &Layout, pos: &mut [[f64; 2]], vel: &mut [[f64; 2]], force: &mut [[f64; 2]]) {
    let na = layout.agents.len();
    for &(a, b, dist_min, far2) in &layout.pairs {
        let dx = pos[a][0] - pos[b][0];
        let dy = pos[a][1] - pos[b][1];
        let d2 = dx * dx + dy * dy;
        if d2 > far2 {
            continue;
        }
        let dist = d2.sqrt();
        let x = -(dist - dist_min) / CONTACT_MARGIN;
        if x < EXP_UNDERFLOW {
            continue;
        }
        let penetration = logaddexp0(x) * CONTACT_MARGIN;
        let fx = CONTACT_FORCE * dx / dist * penetration;
        let fy = CONTACT_FORCE * dy / dist * penetration;
        force[a][0] += fx;
        force[a][1] += fy;
        if b < na {
            force[b][0] += -fx;
            force[b][1] += -fy;
        }
    }
    for (i, props) in layout.agents.iter().enumerate() {
        let p = &mut pos[i];
        let v = &mut vel[i];
        p[0] += v[0] * DT;
        p[1] += v[1] * DT;
        v[0] *= 1.0 - DAMPING;
        v[1] *= 1.0 - DAMPING;
        v[0] += force[i][0] / MASS * DT;
        v[1] += force[i][1] / MASS * DT;
        if let Some(max) = props.max_speed {
            let speed = (v[0] * v[0] + v[1] * v[1]).sqrt();
            if speed > max {
                v[0] = v[0] / speed * max;
                v[1] = v[1] / speed * max;
            }
        }
    }
}

/// Euclidean distance between two points, as mpe2 computes it.
#[inline]
pub fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    dist2(a, b).sqrt()
}

/// `dist(a, b) < limit` for a `limit > 0`, the same answer for every input, with the square
/// root taken only when the squared distance is within a relative 1e-14 of `limit^2`. Why it
/// is exact: `l2 = limit * limit` is within a relative 2^-53 of `limit^2`, and the scaled bounds
/// within another 2^-53; a squared distance below the lower bound has its true root more than
/// 4e-15 (over ten ulps) below `limit`, so its correctly rounded square root is below `limit`
/// too, and symmetrically above the upper bound. NaN compares false either way.
#[inline]
pub fn closer_than(a: [f64; 2], b: [f64; 2], limit: f64) -> bool {
    let d2 = dist2(a, b);
    let l2 = limit * limit;
    if d2 < l2 * (1.0 - 1e-14) {
        return true;
    }
    if d2 > l2 * (1.0 + 1e-14) {
        return false;
    }
    d2.sqrt() < limit
}

/// The squared distance `dx * dx + dy * dy` (the radicand of [`dist`]).
#[inline]
pub fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    dx * dx + dy * dy
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logaddexp_matches_definition() {
        for &x in &[-800.0f64, -30.0, -1.0, -1e-9, 0.0, 1e-9, 1.0, 30.0, 800.0] {
            let direct = (1.0f64 + x.exp()).ln();
            let got = logaddexp0(x);
            if x.abs() < 700.0 {
                assert!((got - direct).abs() <= 1e-12 * direct.abs().max(1.0), "{x}");
            }
            assert!(got.is_finite());
        }
        assert_eq!(logaddexp0(-800.0), 0.0);
        assert_eq!(logaddexp0(800.0), 800.0);
    }

    #[test]
    fn closer_than_is_the_square_root_comparison() {
        // Points on and within a few ulps of the circle, and far from it.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut unit = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut near = 0;
        for _ in 0..200_000 {
            let limit = 0.05 + unit();
            let angle = std::f64::consts::TAU * unit();
            let r = limit * (1.0 + (unit() - 0.5) * if unit() < 0.5 { 1e-13 } else { 0.5 });
            let a = [unit() - 0.5, unit() - 0.5];
            let b = [a[0] + r * angle.cos(), a[1] + r * angle.sin()];
            let want = dist(a, b) < limit;
            assert_eq!(closer_than(a, b, limit), want, "{a:?} {b:?} {limit}");
            near += usize::from((dist(a, b) - limit).abs() < 1e-12 * limit);
        }
        assert!(near > 1000, "the boundary was exercised: {near}");
        assert!(!closer_than([f64::NAN, 0.0], [0.0, 0.0], 1.0));
        assert!(!closer_than([f64::INFINITY, 0.0], [0.0, 0.0], 1.0));
        // Exactly on the circle: not closer.
        assert!(!closer_than([0.0, 0.0], [0.3, 0.0], 0.3));
    }

    #[test]
    fn free_agent_integrates_like_mpe2() {
        // One agent, no contacts: p += v dt; v = 0.75 v + F dt.
        let layout = Layout::new(
            vec![AgentProps {
                size: 0.15,
                sensitivity: 5.0,
                max_speed: None,
                collide: true,
                adversary: false,
            }],
            0,
            0.05,
            false,
        );
        let mut pos = [[0.0, 0.0]];
        let mut vel = [[1.0, -2.0]];
        let mut force = [[5.0, 0.0]];
        step(&layout, &mut pos, &mut vel, &mut force);
        assert_eq!(pos[0], [0.1, -0.2]);
        assert_eq!(vel[0], [0.75 + 0.5, -1.5]);
    }

    #[test]
    fn contact_pushes_apart_equal_and_opposite() {
        let props = AgentProps {
            size: 0.1,
            sensitivity: 3.0,
            max_speed: None,
            collide: true,
            adversary: false,
        };
        let layout = Layout::new(vec![props.clone(), props], 0, 0.05, false);
        let mut pos = [[0.0, 0.0], [0.1, 0.0]];
        let mut vel = [[0.0, 0.0], [0.0, 0.0]];
        let mut force = [[0.0, 0.0], [0.0, 0.0]];
        step(&layout, &mut pos, &mut vel, &mut force);
        // Overlap 0.1: penetration ~ 0.1, force ~ 10 along x: |v| about 1 after one step.
        assert!(vel[0][0] < 0.0 && vel[1][0] > 0.0);
        assert!((vel[0][0] + vel[1][0]).abs() < 1e-12, "equal and opposite");
        assert!((vel[1][0] - 1.0).abs() < 0.01, "{}", vel[1][0]);
        assert_eq!((vel[0][1], vel[1][1]), (0.0, 0.0));
    }

    #[test]
    fn speed_above_the_cap_is_scaled_to_it_keeping_the_direction() {
        let props = |max_speed| AgentProps {
            size: 0.05,
            sensitivity: 3.0,
            max_speed,
            collide: false,
            adversary: false,
        };
        let layout = Layout::new(vec![props(Some(1.0)), props(None)], 0, 0.05, false);
        // Far apart, moving at |v| = 2 sqrt(2) along the diagonal: after damping
        // |v| = 1.5 sqrt(2) ~ 2.12, well above agent 0's cap of 1.
        let mut pos = [[-0.5, -0.5], [0.5, 0.5]];
        let mut vel = [[2.0, 2.0], [2.0, 2.0]];
        let mut force = [[0.0, 0.0], [0.0, 0.0]];
        step(&layout, &mut pos, &mut vel, &mut force);
        let speed0 = (vel[0][0] * vel[0][0] + vel[0][1] * vel[0][1]).sqrt();
        assert!((speed0 - 1.0).abs() < 1e-12, "capped to 1: {speed0}");
        assert_eq!(vel[0][0], vel[0][1], "direction kept");
        // The uncapped agent keeps the damped speed.
        assert_eq!(vel[1], [1.5, 1.5]);
    }
}
