//! The rapier2d side: every vehicle is a kinematic rigid body with a box collider in the road's
//! own chart (x = arc length along the ring, y = lateral offset from the outer edge), and
//! rapier's collision pipeline reports which bodies touch.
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
        p.detect(&mut Vec::new());
        p
    }

    /// Move every body to its new pose and run rapier's collision detection; `touching` receives
    /// each touching pair `(i, j)`, `i < j`, once, ascending.
    pub fn update(&mut self, poses: &[(f64, f64)], touching: &mut Vec<(usize, usize)>) {
        for (h, &(x, y)) in self.handles.iter().zip(poses) {
            let body = &mut self.bodies[*h];
            body.set_position(Pose::translation(x as f32, y as f32), false);
        }
        self.detect(touching);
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
