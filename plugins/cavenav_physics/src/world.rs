//! One rapier world per environment: the cave's static colliders and the agent's body.
//!
//! # How a step goes through rapier
//!
//! The agent is a kinematic, position-based rigid body carrying a sensor ball of the preset's
//! radius (the authors' one-cell probe circle, as a full disk). Walls, the four boundary slabs
//! and the goal cell are fixed cuboids without a body (see [`crate::colliders`]). The ball only
//! senses: a kinematic body is never pushed back, and the judge ends the episode on a crash.
//!
//! One kinematic body against static geometry needs no simulation step, only a scene query, as
//! rapier's guides recommend for character controllers. [`PhysicsWorld::build`] runs one
//! pipeline step, which puts every collider's bounding box in the broad phase's tree; the
//! geometry never moves again, so the tree stays right. [`PhysicsWorld::step`] places the body
//! at the commanded pose with `RigidBody::set_position` and asks the tree for the static
//! colliders whose boxes meet the ball's at that pose; each is tested against the ball with the
//! narrow phase's own dispatcher, collider first and ball second, the order and arithmetic of the
//! narrow phase's sensor pairs. So a step reports the contacts of the pose just commanded, as the
//! authors check contact right after the action, and the same contacts that a pipeline step
//! would (a test drives 24,000 poses through both, touching walls, inside them, beside the goal,
//! on the step lattice and off it).
//!
//! # Cost
//!
//! A step is a descent of a tree of about 17 boxes and an exact test of the one or two it finds:
//! no broad-phase update, no narrow-phase graph, no islands, and no allocation. A pipeline step,
//! even of zero length (dt = 0), costs several times as much (on the development machine it
//! was a fifth of the whole tick with the expert driving). The crate's `step_timing` example
//! measures the cost.

use cavenav_core::{CaveMap, Contacts, Pose};
use rapier2d::dynamics::{RigidBodyBuilder, RigidBodyHandle};
use rapier2d::geometry::{ActiveCollisionTypes, Ball, ColliderBuilder, ColliderHandle};
use rapier2d::math::Vector;
use rapier2d::parry::shape::Shape as _;
use rapier2d::pipeline::PhysicsWorld as RapierWorld;
use rapier2d::pipeline::QueryFilter;

use crate::colliders::{insert_map_colliders, ColliderTag, MapColliders};
use crate::convert::{pose_from_rapier, pose_to_rapier};

/// Something is wrong with what a physics world was asked to do.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PhysicsError {
    /// The agent's radius is not a positive, finite number of cells.
    #[error("the agent radius {radius} is not a positive, finite number of cells")]
    BadRadius {
        /// The radius given.
        radius: f32,
    },
    /// The map has no cells.
    #[error("the map has no cells ({width} x {height})")]
    EmptyMap {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// A pose has a non-finite coordinate or heading.
    #[error("the pose ({x}, {y}) heading {heading_deg} degrees is not finite")]
    NonFinitePose {
        /// `x` in cells.
        x: f32,
        /// `y` in cells.
        y: f32,
        /// Heading in degrees.
        heading_deg: f32,
    },
}

fn check_finite(pose: &Pose) -> Result<(), PhysicsError> {
    if pose.position.is_finite() && pose.heading_deg.is_finite() {
        Ok(())
    } else {
        Err(PhysicsError::NonFinitePose { x: pose.position.x, y: pose.position.y, heading_deg: pose.heading_deg })
    }
}

/// The agent's step as the physics left it, waiting for the writeback.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct AgentStep {
    /// The agent entity that was stepped.
    pub agent: bevy_ecs::entity::Entity,
    /// The pose to step to (set by `step_physics` before stepping).
    pub target: Pose,
    /// The pose and contacts after the step; `None` until stepped, or when the step failed.
    pub result: Option<(Pose, Contacts)>,
}

/// The rapier world of one environment (a component of the environment entity): the map's
/// static colliders and the agent's kinematic body with its sensor ball.
#[derive(bevy_ecs::component::Component)]
pub struct PhysicsWorld {
    rapier: RapierWorld,
    agent_body: RigidBodyHandle,
    agent_collider: ColliderHandle,
    map_colliders: MapColliders,
    /// The heading last commanded, kept exact (rapier's rotation cannot hold degrees exactly).
    heading_deg: f32,
    /// What the last step found.
    last_contacts: Contacts,
    /// The agent collider's shape, kept so that a step does not fetch it from the set.
    ball: Ball,
    /// This tick's step of the agent, between `step_physics` and `write_back_poses`.
    pub(crate) tick: Option<AgentStep>,
}

impl PhysicsWorld {
    /// A world for `map` with the agent's body at `start`, a ball of `radius` cells.
    pub fn build(map: &CaveMap, start: &Pose, radius: f32) -> Result<Self, PhysicsError> {
        if !(radius.is_finite() && radius > 0.0) {
            return Err(PhysicsError::BadRadius { radius });
        }
        if map.width() == 0 || map.height() == 0 {
            return Err(PhysicsError::EmptyMap { width: map.width(), height: map.height() });
        }
        check_finite(start)?;

        let mut rapier = RapierWorld::new();
        rapier.gravity = Vector::ZERO;
        rapier.physics_pipeline.counters.disable();
        let params = &mut rapier.integration_parameters;
        // The one step at build time is zero-length: it only fills the broad phase.
        params.dt = 0.0;
        params.max_ccd_substeps = 0;

        let map_colliders = insert_map_colliders(map, &mut rapier.colliders);
        let body = RigidBodyBuilder::kinematic_position_based().pose(pose_to_rapier(start)).can_sleep(false).build();
        let ball = ColliderBuilder::ball(radius)
            .sensor(true)
            .active_collision_types(ActiveCollisionTypes::KINEMATIC_FIXED)
            .build();
        let (agent_body, agent_collider) = rapier.insert(body, ball);
        // One pipeline step puts every collider in the broad phase's tree, which the steps query.
        rapier.step();
        Ok(Self {
            rapier,
            agent_body,
            agent_collider,
            map_colliders,
            heading_deg: start.heading_deg,
            last_contacts: Contacts::default(),
            ball: Ball::new(radius),
            tick: None,
        })
    }

    /// Moves the agent's body to `next` and reports what the body overlaps there: `wall` for
    /// any wall rectangle or boundary slab, `goal` for the goal cell (both can be true; the judge
    /// gives the goal priority). Touching counts as overlap.
    ///
    /// A scene query, not a pipeline step (see the module doc): the static colliders whose
    /// bounding boxes in the broad phase's tree (built once, with the world) meet the ball's
    /// are tested against the ball at `next`, each collider first, as the narrow phase tests a
    /// sensor pair.
    pub fn step(&mut self, next: Pose) -> Result<Contacts, PhysicsError> {
        check_finite(&next)?;
        self.heading_deg = next.heading_deg;
        let at = pose_to_rapier(&next);
        let RapierWorld { bodies, colliders, broad_phase, narrow_phase, .. } = &mut self.rapier;
        if let Some(body) = bodies.get_mut(self.agent_body) {
            body.set_position(at, true);
        }
        let mut contacts = Contacts::default();
        let ball = &self.ball;
        let dispatcher = narrow_phase.query_dispatcher();
        let filter = QueryFilter::new().exclude_collider(self.agent_collider);
        let query = broad_phase.as_query_pipeline(dispatcher, bodies, colliders, filter);
        for (_, other) in query.intersect_aabb_conservative(ball.compute_aabb(&at)) {
            let pos12 = other.position().inv_mul(&at);
            if !dispatcher.intersection_test(&pos12, other.shape(), ball).is_ok_and(|hit| hit.intersecting) {
                continue;
            }
            match ColliderTag::from_user_data(other.user_data) {
                Some(ColliderTag::Wall) => contacts.wall = true,
                Some(ColliderTag::Goal) => contacts.goal = true,
                None => {}
            }
        }
        self.last_contacts = contacts;
        Ok(contacts)
    }

    /// The step as rapier's pipeline takes it (move the body, `PhysicsPipeline::step`, read
    /// the narrow phase's pairs): what [`PhysicsWorld::step`] must agree with.
    #[cfg(test)]
    fn step_with_pipeline(&mut self, next: Pose) -> Contacts {
        self.heading_deg = next.heading_deg;
        if let Some(body) = self.rapier.bodies.get_mut(self.agent_body) {
            body.set_position(pose_to_rapier(&next), true);
        }
        self.rapier.step();
        self.pipeline_contacts()
    }

    /// What the agent's body overlapped in the last step (nothing before the first step).
    pub fn contacts(&self) -> Contacts {
        self.last_contacts
    }

    /// The narrow phase's intersection pairs of the agent's ball, as of its last pipeline step.
    #[cfg(test)]
    fn pipeline_contacts(&self) -> Contacts {
        let mut contacts = Contacts::default();
        for (a, b, intersecting) in self.rapier.narrow_phase.intersection_pairs_with(self.agent_collider) {
            if !intersecting {
                continue;
            }
            let other = if a == self.agent_collider { b } else { a };
            let tag = self.rapier.colliders.get(other).and_then(|c| ColliderTag::from_user_data(c.user_data));
            match tag {
                Some(ColliderTag::Wall) => contacts.wall = true,
                Some(ColliderTag::Goal) => contacts.goal = true,
                None => {}
            }
        }
        contacts
    }

    /// The agent's pose as rapier holds it (the heading as last commanded when rapier agrees).
    pub fn agent_pose(&self) -> Pose {
        let body = &self.rapier.bodies[self.agent_body];
        pose_from_rapier(body.position(), self.heading_deg)
    }

    /// Number of static colliders standing for walls: merged wall rectangles and the four
    /// boundary slabs.
    pub fn wall_collider_count(&self) -> usize {
        self.map_colliders.walls.len()
    }

    /// Whether the map this world was built from has a goal collider.
    pub fn has_goal(&self) -> bool {
        self.map_colliders.goal.is_some()
    }

    /// The rapier world, for inspection (queries, debug drawing).
    pub fn rapier(&self) -> &RapierWorld {
        &self.rapier
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate;
    use cavenav_core::{Action, AgentSettings, Cell};
    use glam::{UVec2, Vec2};

    fn pose(x: f32, y: f32, heading_deg: f32) -> Pose {
        Pose { position: Vec2::new(x, y), heading_deg }
    }

    /// A free 30 x 10 map with a wall column at `x = 20`.
    fn wall_column_map() -> CaveMap {
        let mut map = CaveMap::filled(30, 10, Cell::Free);
        for y in 0..10 {
            map.set(20, y, Cell::Wall);
        }
        map
    }

    /// Drives forward from `start` until a contact fires; returns the pose and contacts then.
    fn drive_until_contact(world: &mut PhysicsWorld, start: Pose, max_steps: usize) -> Option<(Pose, Contacts)> {
        let settings = AgentSettings::default();
        let mut pose = start;
        for _ in 0..max_steps {
            pose = integrate(&pose, Action::Forward, &settings);
            let contacts = world.step(pose).expect("finite pose");
            if contacts != Contacts::default() {
                return Some((pose, contacts));
            }
        }
        None
    }

    #[test]
    fn wall_fires_when_the_disk_reaches_the_wall() {
        let map = wall_column_map();
        for radius in [1.0, 0.5] {
            let start = pose(10.5, 5.5, 0.0);
            let mut world = PhysicsWorld::build(&map, &start, radius).unwrap();
            let (hit, contacts) = drive_until_contact(&mut world, start, 200).expect("the wall is hit");
            assert_eq!(contacts, Contacts { wall: true, goal: false });
            // The disk's leading edge reaches x = 20 within one forward step.
            let edge = hit.position.x + radius;
            assert!((20.0 - 1e-4..20.0 + 0.1 + 1e-4).contains(&edge), "radius {radius}: fired with edge at {edge}");
        }
    }

    #[test]
    fn touching_counts_and_a_hair_short_does_not() {
        let map = wall_column_map();
        let mut world = PhysicsWorld::build(&map, &pose(10.5, 5.5, 0.0), 1.0).unwrap();
        assert!(!world.step(pose(18.99, 5.5, 0.0)).unwrap().wall);
        assert!(world.step(pose(19.0, 5.5, 0.0)).unwrap().wall);
        assert!(!world.step(pose(15.0, 5.5, 0.0)).unwrap().wall, "contacts clear when the body backs off");
    }

    #[test]
    fn the_body_is_a_disk_at_corners() {
        // A single wall cell at (20, 5): approached diagonally, the disk touches its corner
        // (20, 5) when the centre is within the radius of it, not when its bounding box is.
        let mut map = CaveMap::filled(30, 12, Cell::Free);
        map.set(20, 5, Cell::Wall);
        let mut world = PhysicsWorld::build(&map, &pose(10.0, 1.0, 0.0), 1.0).unwrap();
        let diagonal = Vec2::new(-1.0, -1.0).normalize();
        let box_touches = Vec2::new(19.05, 4.05);
        assert!(!world.step(pose(box_touches.x, box_touches.y, 45.0)).unwrap().wall);
        let disk_touches = Vec2::new(20.0, 5.0) + diagonal * 0.999;
        assert!(world.step(pose(disk_touches.x, disk_touches.y, 45.0)).unwrap().wall);
    }

    #[test]
    fn goal_is_told_apart_from_walls() {
        let mut map = CaveMap::filled(30, 10, Cell::Free);
        map.set_goal(UVec2::new(20, 5));
        let start = pose(10.5, 5.5, 0.0);
        let mut world = PhysicsWorld::build(&map, &start, 1.0).unwrap();
        assert!(world.has_goal());
        let (hit, contacts) = drive_until_contact(&mut world, start, 200).expect("the goal is touched");
        assert_eq!(contacts, Contacts { wall: false, goal: true });
        assert!((hit.position.x + 1.0 - 20.0).abs() <= 0.1 + 1e-4, "{hit:?}");
        // A goal cell next to a wall: both are reported, the judge picks the goal.
        map.set(21, 5, Cell::Wall);
        let mut world = PhysicsWorld::build(&map, &start, 1.0).unwrap();
        assert_eq!(world.step(pose(20.5, 5.5, 0.0)).unwrap(), Contacts { wall: true, goal: true });
    }

    #[test]
    fn map_edges_block_even_with_free_border_cells() {
        let map = CaveMap::filled(20, 10, Cell::Free);
        for (heading, edge) in [(0.0_f32, 20.0_f32), (180.0, 0.0), (90.0, 10.0), (-90.0, 0.0)] {
            let start = pose(10.0, 5.0, heading);
            let mut world = PhysicsWorld::build(&map, &start, 1.0).unwrap();
            let (hit, contacts) = drive_until_contact(&mut world, start, 200).expect("the edge blocks");
            assert!(contacts.wall && !contacts.goal, "heading {heading}");
            let reach = (hit.position + hit.forward() * 1.0).dot(hit.forward().abs());
            assert!((reach - edge).abs() <= 0.1 + 1e-4, "heading {heading}: fired at {hit:?}");
        }
    }

    #[test]
    fn the_body_ends_exactly_where_commanded() {
        let map = CaveMap::filled(20, 10, Cell::Free);
        let mut world = PhysicsWorld::build(&map, &pose(5.0, 5.0, -90.0), 1.0).unwrap();
        let settings = AgentSettings::default();
        let mut p = pose(5.0, 5.0, -90.0);
        for action in [Action::Left, Action::Forward, Action::Right, Action::Right, Action::Forward] {
            p = integrate(&p, action, &settings);
            world.step(p).unwrap();
            assert_eq!(world.agent_pose(), p);
        }
    }

    #[test]
    fn bad_input_is_named() {
        let map = CaveMap::filled(4, 4, Cell::Free);
        let start = pose(2.0, 2.0, 0.0);
        assert_eq!(PhysicsWorld::build(&map, &start, 0.0).err(), Some(PhysicsError::BadRadius { radius: 0.0 }));
        assert!(PhysicsWorld::build(&map, &start, f32::NAN).is_err());
        let empty = CaveMap::filled(0, 3, Cell::Free);
        assert_eq!(
            PhysicsWorld::build(&empty, &start, 1.0).err(),
            Some(PhysicsError::EmptyMap { width: 0, height: 3 })
        );
        let mut world = PhysicsWorld::build(&map, &start, 1.0).unwrap();
        let err = world.step(pose(f32::INFINITY, 1.0, 0.0)).unwrap_err();
        assert!(err.to_string().contains("not finite"), "{err}");
        assert_eq!(world.agent_pose(), start, "a rejected step leaves the body where it was");
    }

    #[test]
    fn few_colliders_on_a_winding_map() {
        let map = crate::test_maps::winding_like_map(7);
        let world = PhysicsWorld::build(&map, &pose(map.start.x, map.start.y, -90.0), 1.0).unwrap();
        let wall_cells = map.cells().iter().filter(|c| **c == Cell::Wall).count();
        assert!(world.wall_collider_count() * 20 < wall_cells, "{} colliders", world.wall_collider_count());
        assert_eq!(world.rapier().colliders.len(), world.wall_collider_count() + 1, "walls + the agent's ball");
    }

    /// The scene query finds what rapier's pipeline step finds, pose for pose: wherever the
    /// body goes on a winding map (touching walls, in them, beside the goal, at the edge, on the
    /// 0.1-cell and 5-degree lattice and off it), the same contacts and the same pose.
    #[test]
    fn the_query_agrees_with_the_pipeline_step() {
        use rand::{Rng, SeedableRng};
        let preset = cavenav_core::Preset::paper();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut touching, mut clear) = (0, 0);
        for seed in 0..6 {
            let mut map = cavenav_world::generate_winding(&preset, seed).unwrap().map;
            let goal = glam::UVec2::new(map.start.x as u32 + 3, map.start.y as u32);
            map.set_goal(goal);
            let start = Pose { position: map.start, heading_deg: map.start_heading_deg };
            let mut query = PhysicsWorld::build(&map, &start, 1.0).unwrap();
            let mut pipeline = PhysicsWorld::build(&map, &start, 1.0).unwrap();
            for i in 0..4000 {
                let (w, h) = (map.width() as f32, map.height() as f32);
                let mut p = Vec2::new(rng.random_range(-1.0..w + 1.0), rng.random_range(-1.0..h + 1.0));
                if i % 2 == 0 {
                    // On the lattice of a step: tenths of a cell, and exactly a radius off a cell edge.
                    p = (p * 10.0).round() / 10.0;
                }
                if i % 5 == 0 {
                    p.x = p.x.floor() + if i % 3 == 0 { 0.0 } else { 1.0 };
                }
                let heading =
                    if i % 3 == 0 { rng.random_range(-180.0..180.0) } else { 5.0 * rng.random_range(-36..36) as f32 };
                let next = Pose { position: p, heading_deg: heading };
                let want = pipeline.step_with_pipeline(next);
                let got = query.step(next).unwrap();
                assert_eq!(got, want, "map {seed}, pose {next:?}");
                assert_eq!(query.agent_pose(), pipeline.agent_pose(), "map {seed}, pose {next:?}");
                if got.wall || got.goal {
                    touching += 1
                } else {
                    clear += 1
                }
            }
        }
        assert!(touching > 2000 && clear > 2000, "{touching} touching, {clear} clear");
    }
}
