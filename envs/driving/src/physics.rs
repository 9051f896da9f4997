//! The rapier2d side: every vehicle is a kinematic rigid body with a box collider in the road's
//! own chart (x = arc length along the ring, y = lateral offset from the outer edge). Each step
//! moves the bodies; whether two vehicles touch is parry2d's exact test of their colliders at
//! their bodies' poses, for the candidate pairs the world's lane lists give
//! ([`Physics::touching_pairs`]). Rapier's own collision pipeline (BVH broad phase and narrow
//! phase) gives the same answer for all pairs at once ([`Physics::rapier_contacts`]); it costs
//! more than the whole rest of a step, so the tests use it as an independent cross-check.
//!
//! The ring is periodic in x: each body carries a second, identical collider shifted by the ring
//! length, so two vehicles on either side of the seam (`x` near `L` and near `0`) still meet in
//! the broad and narrow phases. The chart is exact for the road model: as in SUMO, every lane
//! has the ring's length, so positions and gaps are comparable across lanes; the picture of the
//! ring (see [`crate::svg`]) maps the chart onto circles.

use rapier2d::prelude::*;

/// Rapier's collision pipeline only holds scratch buffers; a clone starts with empty ones.
struct Workspace(CollisionPipeline);

impl Clone for Workspace {
    fn clone(&self) -> Self {
        Workspace(CollisionPipeline::new())
    }
}

/// The rapier world of the vehicles (derived from the road state each step).
#[derive(Clone)]
pub struct Physics {
    bodies: RigidBodySet,
    colliders: ColliderSet,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    islands: IslandManager,
    pipeline: Workspace,
    handles: Vec<RigidBodyHandle>,
    length: f32,
    half_length: f32,
    half_width: f32,
}

impl Physics {
    /// One body (and its two colliders) per vehicle, at `poses` (chart x, y).
    pub fn new(
        poses: &[(f64, f64)],
        ring_length: f64,
        vehicle_length: f64,
        vehicle_width: f64,
    ) -> Self {
        let mut p = Self {
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            islands: IslandManager::new(),
            pipeline: Workspace(CollisionPipeline::new()),
            handles: Vec::with_capacity(poses.len()),
            length: ring_length as f32,
            half_length: (vehicle_length * 0.5) as f32,
            half_width: (vehicle_width * 0.5) as f32,
        };
        for (i, &(x, y)) in poses.iter().enumerate() {
            let body = RigidBodyBuilder::kinematic_position_based()
                .translation(Vector::new(x as f32, y as f32))
                .user_data(i as u128)
                .build();
            let h = p.bodies.insert(body);
            for shift in [0.0, p.length] {
                let c = ColliderBuilder::cuboid(p.half_length, p.half_width)
                    .sensor(true)
                    .active_collision_types(ActiveCollisionTypes::KINEMATIC_KINEMATIC)
                    .translation(Vector::new(shift, 0.0))
                    .user_data(i as u128)
                    .build();
                p.colliders.insert_with_parent(c, h, &mut p.bodies);
            }
            p.handles.push(h);
        }
        p
    }

    /// Move every body to its new pose (chart x, y).
    pub fn update(&mut self, poses: &[(f64, f64)]) {
        for (h, &(x, y)) in self.handles.iter().zip(poses) {
            self.bodies[*h].set_position(Pose::translation(x as f32, y as f32), false);
        }
    }

    /// Of the `candidates` pairs, those whose colliders touch or overlap at their bodies' poses
    /// (parry2d's exact test, periodic in x), into `out` as `(i, j)` with `i < j`, ascending.
    pub fn touching_pairs<I>(&self, candidates: I, out: &mut Vec<(usize, usize)>)
    where
        I: IntoIterator<Item = (usize, usize)>,
    {
        out.clear();
        let shape = self.vehicle_shape();
        for (i, j) in candidates {
            let pi = self.bodies[self.handles[i]].position();
            let pj = self.bodies[self.handles[j]].position();
            let mut dx = pj.translation.x - pi.translation.x;
            if dx > self.length * 0.5 {
                dx -= self.length;
            } else if dx < -self.length * 0.5 {
                dx += self.length;
            }
            let a = Pose::translation(0.0, pi.translation.y);
            let b = Pose::translation(dx, pj.translation.y);
            let hit = parry2d::query::intersection_test(&a, &shape, &b, &shape)
                .map(|r| r.intersecting)
                .unwrap_or(true);
            if hit {
                out.push((i.min(j), i.max(j)));
            }
        }
        out.sort_unstable();
        out.dedup();
    }

    /// Every touching pair by rapier's collision pipeline (broad phase, narrow phase, sensor
    /// intersections; the ghost colliders close the ring), `(i, j)` with `i < j`, ascending.
    pub fn rapier_contacts(&mut self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        self.detect(&mut out);
        out
    }

    fn detect(&mut self, touching: &mut Vec<(usize, usize)>) {
        self.pipeline.0.step(
            0.0,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &(),
            &(),
        );
        touching.clear();
        for (a, b, hit) in self.narrow_phase.intersection_pairs() {
            if !hit {
                continue;
            }
            let (Some(ca), Some(cb)) = (self.colliders.get(a), self.colliders.get(b)) else {
                continue;
            };
            let (i, j) = (ca.user_data as usize, cb.user_data as usize);
            if i != j {
                touching.push((i.min(j), i.max(j)));
            }
        }
        touching.sort_unstable();
        touching.dedup();
    }

    /// The vehicle's box as parry2d sees it.
    pub fn vehicle_shape(&self) -> Cuboid {
        Cuboid::new(Vector::new(self.half_length, self.half_width))
    }

    /// Number of bodies.
    pub fn len(&self) -> usize {
        self.handles.len()
    }

    /// Whether there are no bodies (never in a valid scenario, which has at least one agent).
    pub fn is_empty(&self) -> bool {
        self.handles.is_empty()
    }

    /// Body `i`'s chart position as rapier holds it.
    pub fn body_position(&self, i: usize) -> (f32, f32) {
        let t = self.bodies[self.handles[i]].translation();
        (t.x, t.y)
    }
}

/// Whether two boxes (centre, half extents), in the chart, overlap or touch: parry2d's exact
/// cuboid test.
#[inline]
pub fn boxes_intersect(c1: (f32, f32), h1: (f32, f32), c2: (f32, f32), h2: (f32, f32)) -> bool {
    let a = Cuboid::new(Vector::new(h1.0, h1.1));
    let b = Cuboid::new(Vector::new(h2.0, h2.1));
    parry2d::query::intersection_test(
        &Pose::translation(c1.0, c1.1),
        &a,
        &Pose::translation(c2.0, c2.1),
        &b,
    )
    .map(|r| r.intersecting)
    .unwrap_or(true)
}
