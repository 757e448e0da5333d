//! The robot's sphere model against the obstacles of a scene, with an optional held object.
//!
//! Everything is stored in the robot base frame, where forward kinematics places the
//! spheres; poses cross the API in the world frame of the scene. A check culls with one
//! bounding sphere per body against each obstacle's axis-aligned bounds, then tests the
//! body's spheres analytically, so a free configuration costs one forward kinematics and a
//! few dozen point-box distances.

use std::fmt;

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use orl_robot_model::{JointVector, LinkId, Panda};
use orl_scenario::SceneInstance;

use crate::geometry::{Aabb, CollisionShape, GeometryError};
use crate::robot_spheres::{PlacedRobot, RobotSpheres};

/// Name of the floor obstacle, whose top is at `CollisionOptions::floor_z`.
pub const FLOOR: &str = "floor";

/// Half size of the floor slab in x and y, m: far beyond the arm's reach.
const FLOOR_HALF_SIZE: f64 = 5.0;
const FLOOR_HALF_THICKNESS: f64 = 0.05;

/// Bodies rigidly fixed to the hand, never checked against a held object (it rests in the
/// fingers, so these pairs are constant while it is held).
const HAND_BODIES: [LinkId; 4] = [
    LinkId::Link7,
    LinkId::Hand,
    LinkId::LeftFinger,
    LinkId::RightFinger,
];

/// How a world is built from a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionOptions {
    /// Clearance every robot sphere and the held object must keep from obstacles (and the
    /// held object from the arm), m. Self-collision uses the sphere model as it is.
    pub margin: f64,
    /// Each finger's distance from the hand's centre, m; `None` takes the scene's.
    pub finger: Option<f64>,
    /// World height of the floor's top, m (link 0 stands on it and is never checked
    /// against it); `None` for no floor.
    pub floor_z: Option<f64>,
    /// Scene objects or tables left out of the world, by name.
    pub excluded: Vec<String>,
}

impl Default for CollisionOptions {
    fn default() -> Self {
        Self {
            margin: 0.01,
            finger: None,
            floor_z: Some(0.0),
            excluded: Vec::new(),
        }
    }
}

/// Why a world could not be built or changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WorldError {
    /// An option or argument is out of its domain.
    #[error("invalid `{field}` = {value}: {reason}")]
    Invalid {
        /// Name of the option or argument.
        field: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// No obstacle (or scene object, for `excluded`) has this name.
    #[error("no obstacle named `{0}`")]
    UnknownObstacle(String),
    /// An obstacle with this name exists already.
    #[error("an obstacle named `{0}` exists already")]
    DuplicateObstacle(String),
    /// A shape of the scene is malformed.
    #[error("shape of `{name}`: {source}")]
    Shape {
        /// Object or table.
        name: String,
        /// What is wrong.
        source: GeometryError,
    },
}

/// One body that takes part in a contact.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Body {
    /// A body of the arm or hand.
    Robot(LinkId),
    /// The object held in the hand.
    Held(String),
    /// A scene obstacle.
    Obstacle(String),
}

impl fmt::Display for Body {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Body::Robot(link) => write!(f, "{}", link.urdf_name()),
            Body::Held(name) => write!(f, "held `{name}`"),
            Body::Obstacle(name) => write!(f, "`{name}`"),
        }
    }
}

/// Two bodies closer than the margin (self-collision: overlapping spheres).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Contact {
    /// The moving body (robot or held object).
    pub first: Body,
    /// What it touches.
    pub second: Body,
}

impl fmt::Display for Contact {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} with {}", self.first, self.second)
    }
}

/// Writes contacts as a comma-separated list.
pub(crate) fn list_contacts(contacts: &[Contact]) -> String {
    contacts
        .iter()
        .map(Contact::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

/// The closest pair between the moving bodies and the obstacles.
#[derive(Debug, Clone, PartialEq)]
pub struct Clearance {
    /// Signed gap between their surfaces, m (negative: penetration); the margin is not
    /// subtracted.
    pub distance: f64,
    /// The moving body.
    pub first: Body,
    /// The other body.
    pub second: Body,
}

/// A solid of the scene placed in the robot base frame.
#[derive(Debug, Clone)]
pub struct Obstacle {
    name: String,
    shape: CollisionShape,
    pose_in_world: Isometry3<f64>,
    pose_in_base: Isometry3<f64>,
    /// Base frame to the obstacle's frame: `p_local = to_local * (p - origin)`.
    to_local: Matrix3<f64>,
    origin: Vector3<f64>,
    aabb: Aabb,
    /// Bit `i` set: body `LinkId` index `i` is never checked against this obstacle.
    ignored_links: u16,
}

impl Obstacle {
    fn new(
        name: String,
        shape: CollisionShape,
        pose_in_world: Isometry3<f64>,
        world_to_base: &Isometry3<f64>,
    ) -> Self {
        let pose = world_to_base * pose_in_world;
        let rotation: Matrix3<f64> = *pose.rotation.to_rotation_matrix().matrix();
        Self {
            aabb: shape.aabb(&pose),
            name,
            shape,
            pose_in_world,
            pose_in_base: pose,
            to_local: rotation.transpose(),
            origin: pose.translation.vector,
            ignored_links: 0,
        }
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its shape.
    pub fn shape(&self) -> &CollisionShape {
        &self.shape
    }

    /// Its pose in the world frame.
    pub fn pose(&self) -> &Isometry3<f64> {
        &self.pose_in_world
    }

    /// Its pose in the robot base frame.
    pub fn pose_in_base(&self) -> &Isometry3<f64> {
        &self.pose_in_base
    }

    /// Its axis-aligned bounds in the robot base frame.
    pub fn aabb(&self) -> &Aabb {
        &self.aabb
    }

    /// True when the robot body `link` is never checked against it.
    pub fn ignores(&self, link: LinkId) -> bool {
        self.ignored_links & (1 << link.index()) != 0
    }

    #[inline]
    fn local(&self, p: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.to_local * (p.coords - self.origin))
    }
}

/// Where a held object may touch an obstacle: near the pose it rests at when grasped or
/// released, so a path may leave or reach that support.
#[derive(Debug, Clone, PartialEq)]
pub struct RestingContact {
    /// The obstacle it rests on.
    pub obstacle: String,
    /// Centre of the object's frame when resting, world frame.
    pub object_position: Point3<f64>,
    /// Contact with the obstacle is ignored while the object's centre is within this
    /// distance of `object_position`, m.
    pub radius: f64,
}

/// An object carried in the hand.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldObject {
    /// Its name (for contacts).
    pub name: String,
    /// Its shape in its own frame.
    pub shape: CollisionShape,
    /// The object's frame in the TCP frame.
    pub tcp_to_object: Isometry3<f64>,
    /// Supports it may touch near its resting poses.
    pub resting_contacts: Vec<RestingContact>,
}

impl HeldObject {
    /// An object at a fixed transform from the TCP.
    pub fn new(
        name: impl Into<String>,
        shape: CollisionShape,
        tcp_to_object: Isometry3<f64>,
    ) -> Self {
        Self {
            name: name.into(),
            shape,
            tcp_to_object,
            resting_contacts: Vec::new(),
        }
    }

    /// Allows contact with `obstacle` while the object is within `radius` of
    /// `object_position` (world frame).
    pub fn with_resting_contact(
        mut self,
        obstacle: impl Into<String>,
        object_position: Point3<f64>,
        radius: f64,
    ) -> Self {
        self.resting_contacts.push(RestingContact {
            obstacle: obstacle.into(),
            object_position,
            radius,
        });
        self
    }
}

/// The held object with what the checks need precomputed.
#[derive(Debug, Clone)]
struct HeldState {
    object: HeldObject,
    bounding_radius: f64,
    /// Resting contacts in the base frame, by obstacle index (refreshed on changes).
    resting: Vec<(usize, Point3<f64>, f64)>,
}

/// A pair found in contact during a scan.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum PairId {
    SelfPair(usize, usize),
    RobotObstacle(usize, usize),
    HeldObstacle(usize),
    HeldRobot(usize),
}

/// Collision world of one robot in one scene.
#[derive(Debug, Clone)]
pub struct CollisionWorld {
    panda: Panda,
    spheres: RobotSpheres,
    base: Isometry3<f64>,
    world_to_base: Isometry3<f64>,
    obstacles: Vec<Obstacle>,
    held: Option<HeldState>,
    margin: f64,
    finger: f64,
}

fn check_margin(margin: f64) -> Result<(), WorldError> {
    if margin.is_finite() && margin >= 0.0 {
        Ok(())
    } else {
        Err(WorldError::Invalid {
            field: "margin",
            value: margin.to_string(),
            reason: "must be finite and >= 0",
        })
    }
}

fn check_finger(finger: f64, panda: &Panda) -> Result<(), WorldError> {
    let gripper = &panda.limits().gripper;
    if finger.is_finite() && (gripper.finger_min..=gripper.finger_max).contains(&finger) {
        Ok(())
    } else {
        Err(WorldError::Invalid {
            field: "finger",
            value: finger.to_string(),
            reason: "must be within the gripper's finger limits",
        })
    }
}

impl CollisionWorld {
    /// A world with no obstacles but the floor of `options`, for a robot whose base sits at
    /// `base` in the world (`options.finger` of `None` means 0.04 m, fully open).
    pub fn new(
        panda: Panda,
        base: Isometry3<f64>,
        options: &CollisionOptions,
    ) -> Result<Self, WorldError> {
        check_margin(options.margin)?;
        let finger = options.finger.unwrap_or(panda.limits().gripper.finger_max);
        check_finger(finger, &panda)?;
        let spheres = RobotSpheres::new(panda.sphere_model());
        let mut world = Self {
            spheres,
            base,
            world_to_base: base.inverse(),
            obstacles: Vec::new(),
            held: None,
            margin: options.margin,
            finger,
            panda,
        };
        if let Some(z) = options.floor_z {
            if !z.is_finite() {
                return Err(WorldError::Invalid {
                    field: "floor_z",
                    value: z.to_string(),
                    reason: "must be finite",
                });
            }
            let centre = Isometry3::translation(
                base.translation.x,
                base.translation.y,
                z - FLOOR_HALF_THICKNESS,
            );
            let slab = CollisionShape::Cuboid {
                half_extents: Vector3::new(FLOOR_HALF_SIZE, FLOOR_HALF_SIZE, FLOOR_HALF_THICKNESS),
            };
            world.add_obstacle(FLOOR, slab, centre)?;
            world.ignore_link(LinkId::Link0, FLOOR)?;
        }
        Ok(world)
    }

    /// The scene's tables and objects (less `options.excluded`) as obstacles, the floor, and
    /// the robot at `scene.robot.base` with the scene's finger opening unless overridden.
    pub fn from_scene(
        scene: &SceneInstance,
        panda: &Panda,
        options: &CollisionOptions,
    ) -> Result<Self, WorldError> {
        for name in &options.excluded {
            if scene.table(name).is_none()
                && scene.object(name).is_none()
                && scene.target(name).is_none()
            {
                return Err(WorldError::UnknownObstacle(name.clone()));
            }
        }
        let options = CollisionOptions {
            finger: Some(options.finger.unwrap_or(scene.robot.finger)),
            ..options.clone()
        };
        let mut world = Self::new(panda.clone(), scene.robot.base, &options)?;
        let keep = |name: &String| !options.excluded.contains(name);
        for table in scene.tables.iter().filter(|t| keep(&t.name)) {
            let shape =
                CollisionShape::cuboid(table.half_extents).map_err(|source| WorldError::Shape {
                    name: table.name.clone(),
                    source,
                })?;
            world.add_obstacle(&table.name, shape, table.pose)?;
        }
        for object in scene.objects.iter().filter(|o| keep(&o.name)) {
            let shape =
                CollisionShape::from_scene(&object.shape).map_err(|source| WorldError::Shape {
                    name: object.name.clone(),
                    source,
                })?;
            world.add_obstacle(&object.name, shape, object.pose)?;
        }
        // A calibration sphere as the upright cylinder around it: the sphere model's checks
        // know boxes, cylinders and hulls, and a few millimetres of extra clearance cost a
        // viewpoint nothing.
        for target in scene.targets.iter().filter(|t| keep(&t.name)) {
            let r = target.shape.bounding_radius();
            let shape = CollisionShape::cylinder(r, r).map_err(|source| WorldError::Shape {
                name: target.name.clone(),
                source,
            })?;
            let pose = Isometry3::translation(target.centre.x, target.centre.y, target.centre.z);
            world.add_obstacle(&target.name, shape, pose)?;
        }
        Ok(world)
    }

    /// The robot.
    pub fn panda(&self) -> &Panda {
        &self.panda
    }

    /// The robot base in the world frame.
    pub fn base(&self) -> &Isometry3<f64> {
        &self.base
    }

    /// The safety margin, m.
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Sets the safety margin (finite, >= 0), m.
    pub fn set_margin(&mut self, margin: f64) -> Result<(), WorldError> {
        check_margin(margin)?;
        self.margin = margin;
        Ok(())
    }

    /// Each finger's distance from the hand's centre, m.
    pub fn finger(&self) -> f64 {
        self.finger
    }

    /// Sets the finger opening, m.
    pub fn set_finger(&mut self, finger: f64) -> Result<(), WorldError> {
        check_finger(finger, &self.panda)?;
        self.finger = finger;
        Ok(())
    }

    /// TCP pose in the world frame.
    pub fn tcp_pose(&self, q: &JointVector) -> Isometry3<f64> {
        self.base * self.panda.tcp_pose(q)
    }

    /// The obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// The obstacle with this name.
    pub fn obstacle(&self, name: &str) -> Option<&Obstacle> {
        self.obstacles.iter().find(|o| o.name == name)
    }

    fn obstacle_index(&self, name: &str) -> Result<usize, WorldError> {
        self.obstacles
            .iter()
            .position(|o| o.name == name)
            .ok_or_else(|| WorldError::UnknownObstacle(name.to_string()))
    }

    /// Adds an obstacle at `pose` (world frame).
    pub fn add_obstacle(
        &mut self,
        name: impl Into<String>,
        shape: CollisionShape,
        pose: Isometry3<f64>,
    ) -> Result<(), WorldError> {
        let name = name.into();
        if self.obstacle(&name).is_some() {
            return Err(WorldError::DuplicateObstacle(name));
        }
        self.obstacles
            .push(Obstacle::new(name, shape, pose, &self.world_to_base));
        self.refresh_resting();
        Ok(())
    }

    /// Removes an obstacle and returns it.
    pub fn remove_obstacle(&mut self, name: &str) -> Result<Obstacle, WorldError> {
        let index = self.obstacle_index(name)?;
        let removed = self.obstacles.remove(index);
        self.refresh_resting();
        Ok(removed)
    }

    /// Moves an obstacle to `pose` (world frame).
    pub fn set_obstacle_pose(
        &mut self,
        name: &str,
        pose: Isometry3<f64>,
    ) -> Result<(), WorldError> {
        let index = self.obstacle_index(name)?;
        let old = &self.obstacles[index];
        let mut moved = Obstacle::new(
            old.name.clone(),
            old.shape.clone(),
            pose,
            &self.world_to_base,
        );
        moved.ignored_links = old.ignored_links;
        self.obstacles[index] = moved;
        Ok(())
    }

    /// Never checks robot body `link` against obstacle `name` (for example the fingers
    /// against an object being grasped).
    pub fn ignore_link(&mut self, link: LinkId, name: &str) -> Result<(), WorldError> {
        let index = self.obstacle_index(name)?;
        self.obstacles[index].ignored_links |= 1 << link.index();
        Ok(())
    }

    /// Holds `object` in the hand (replacing any held before). An obstacle of the same name
    /// is removed from the world: the object now moves with the hand.
    pub fn attach(&mut self, object: HeldObject) -> Result<(), WorldError> {
        for contact in &object.resting_contacts {
            self.obstacle_index(&contact.obstacle)?;
            if !(contact.radius.is_finite() && contact.radius >= 0.0) {
                return Err(WorldError::Invalid {
                    field: "resting_contacts.radius",
                    value: contact.radius.to_string(),
                    reason: "must be finite and >= 0",
                });
            }
        }
        if self.obstacle(&object.name).is_some() {
            self.remove_obstacle(&object.name)?;
        }
        self.held = Some(HeldState {
            bounding_radius: object.shape.bounding_radius(),
            object,
            resting: Vec::new(),
        });
        self.refresh_resting();
        Ok(())
    }

    /// Grasps the obstacle `name` at configuration `q`: it is removed from the obstacles and
    /// held at its current transform from the TCP, allowed to touch `support` (if given)
    /// while within `resting_radius` of where it lies now. An object resting on its support
    /// is in contact with it, so the radius must exceed the margin for a lift to get clear.
    pub fn grasp(
        &mut self,
        name: &str,
        q: &JointVector,
        support: Option<&str>,
        resting_radius: f64,
    ) -> Result<(), WorldError> {
        let index = self.obstacle_index(name)?;
        let obstacle = &self.obstacles[index];
        let tcp_to_object = self.tcp_pose(q).inverse() * obstacle.pose_in_world;
        let mut held = HeldObject::new(name, obstacle.shape.clone(), tcp_to_object);
        if let Some(support) = support {
            held = held.with_resting_contact(
                support,
                Point3::from(obstacle.pose_in_world.translation.vector),
                resting_radius,
            );
        }
        self.attach(held)
    }

    /// Lets the held object touch `support` while within `radius` of where it is at `q`
    /// (for the end of a path that places it).
    pub fn allow_resting_at(
        &mut self,
        support: &str,
        q: &JointVector,
        radius: f64,
    ) -> Result<(), WorldError> {
        let Some(pose) = self.held_object_pose(q) else {
            return Err(WorldError::Invalid {
                field: "held",
                value: "none".into(),
                reason: "a resting contact needs a held object",
            });
        };
        let mut object = self.held.take().map(|h| h.object).expect("checked above");
        object =
            object.with_resting_contact(support, Point3::from(pose.translation.vector), radius);
        self.attach(object)
    }

    /// Releases the held object (it is not put back as an obstacle).
    pub fn detach(&mut self) -> Option<HeldObject> {
        self.held.take().map(|h| h.object)
    }

    /// The held object.
    pub fn held(&self) -> Option<&HeldObject> {
        self.held.as_ref().map(|h| &h.object)
    }

    /// World pose of the held object at `q`.
    pub fn held_object_pose(&self, q: &JointVector) -> Option<Isometry3<f64>> {
        self.held
            .as_ref()
            .map(|h| self.tcp_pose(q) * h.object.tcp_to_object)
    }

    fn refresh_resting(&mut self) {
        let Some(held) = self.held.as_mut() else {
            return;
        };
        held.resting = held
            .object
            .resting_contacts
            .iter()
            .filter_map(|c| {
                let index = self.obstacles.iter().position(|o| o.name == c.obstacle)?;
                Some((index, self.world_to_base * c.object_position, c.radius))
            })
            .collect();
    }

    /// True when `q` is within the joint limits.
    pub fn within_limits(&self, q: &JointVector) -> bool {
        self.panda.limits().joints.contains(q)
    }

    /// True when nothing collides at `q` (joint limits are not checked here).
    pub fn is_free(&self, q: &JointVector) -> bool {
        let placed = self.spheres.place(&self.panda, q, self.finger);
        !self.scan(&placed, &mut |_| true)
    }

    /// True when `q` is within the joint limits and collision free.
    pub fn is_valid(&self, q: &JointVector) -> bool {
        self.within_limits(q) && self.is_free(q)
    }

    /// Every pair of bodies in contact at `q`, each once.
    pub fn contacts(&self, q: &JointVector) -> Vec<Contact> {
        let placed = self.spheres.place(&self.panda, q, self.finger);
        let mut pairs = Vec::new();
        self.scan(&placed, &mut |pair| {
            if !pairs.contains(&pair) {
                pairs.push(pair);
            }
            false
        });
        let held_name = || {
            Body::Held(
                self.held
                    .as_ref()
                    .map_or(String::new(), |h| h.object.name.clone()),
            )
        };
        let link = |i| Body::Robot(LinkId::from_index(i).expect("body index"));
        let obstacle = |i: usize| Body::Obstacle(self.obstacles[i].name.clone());
        pairs
            .into_iter()
            .map(|pair| match pair {
                PairId::SelfPair(a, b) => Contact {
                    first: link(a),
                    second: link(b),
                },
                PairId::RobotObstacle(b, o) => Contact {
                    first: link(b),
                    second: obstacle(o),
                },
                PairId::HeldObstacle(o) => Contact {
                    first: held_name(),
                    second: obstacle(o),
                },
                PairId::HeldRobot(b) => Contact {
                    first: held_name(),
                    second: link(b),
                },
            })
            .collect()
    }

    /// Runs every test for placed spheres, calling `found` for each pair in contact until it
    /// returns true; returns whether any pair was found.
    fn scan(&self, placed: &PlacedRobot, found: &mut dyn FnMut(PairId) -> bool) -> bool {
        let mut any = false;
        let margin = self.margin;
        let s = &self.spheres;
        // Obstacles first: samples near the tables fail there most often.
        for (o_index, obstacle) in self.obstacles.iter().enumerate() {
            for body in 0..LinkId::COUNT {
                if obstacle.ignored_links & (1 << body) != 0 || !s.body_has_spheres(body) {
                    continue;
                }
                let reach = s.bounds[body].1 + margin;
                if obstacle.aabb.distance_squared(&placed.body_centers[body]) >= reach * reach {
                    continue;
                }
                let (start, end) = s.ranges[body];
                let hit = (start..end).any(|i| {
                    let reach = s.radii[i] + margin;
                    let c = &placed.centers[i];
                    obstacle.aabb.distance_squared(c) < reach * reach
                        && obstacle.shape.overlaps_sphere(&obstacle.local(c), reach)
                });
                if hit {
                    any = true;
                    if found(PairId::RobotObstacle(body, o_index)) {
                        return true;
                    }
                }
            }
        }
        for &(a, b) in &s.self_pairs {
            let reach = s.bounds[a].1 + s.bounds[b].1;
            if (placed.body_centers[a] - placed.body_centers[b]).norm_squared() >= reach * reach {
                continue;
            }
            let (a0, a1) = s.ranges[a];
            let (b0, b1) = s.ranges[b];
            let hit = (a0..a1).any(|i| {
                (b0..b1).any(|j| {
                    let reach = s.radii[i] + s.radii[j];
                    (placed.centers[i] - placed.centers[j]).norm_squared() < reach * reach
                })
            });
            if hit {
                any = true;
                if found(PairId::SelfPair(a, b)) {
                    return true;
                }
            }
        }
        if let Some(held) = &self.held {
            let pose = placed.tcp * held.object.tcp_to_object;
            let centre = Point3::from(pose.translation.vector);
            for (o_index, obstacle) in self.obstacles.iter().enumerate() {
                let reach = held.bounding_radius + margin;
                if obstacle.aabb.distance_squared(&centre) >= reach * reach {
                    continue;
                }
                let resting = held
                    .resting
                    .iter()
                    .any(|&(i, p, r)| i == o_index && (centre - p).norm_squared() <= r * r);
                if resting {
                    continue;
                }
                if held
                    .object
                    .shape
                    .within(&pose, &obstacle.shape, &obstacle.pose_in_base, margin)
                {
                    any = true;
                    if found(PairId::HeldObstacle(o_index)) {
                        return true;
                    }
                }
            }
            for body in 0..LinkId::COUNT {
                if HAND_BODIES.iter().any(|h| h.index() == body) || !s.body_has_spheres(body) {
                    continue;
                }
                let reach = held.bounding_radius + s.bounds[body].1 + margin;
                if (placed.body_centers[body] - centre).norm_squared() >= reach * reach {
                    continue;
                }
                let (start, end) = s.ranges[body];
                let hit = (start..end).any(|i| {
                    let local = pose.inverse_transform_point(&placed.centers[i]);
                    held.object
                        .shape
                        .overlaps_sphere(&local, s.radii[i] + margin)
                });
                if hit {
                    any = true;
                    if found(PairId::HeldRobot(body)) {
                        return true;
                    }
                }
            }
        }
        any
    }

    /// The closest pair between the robot (and held object) and the obstacles, or between
    /// the held object and the arm, at `q`; `None` when there is nothing to compare.
    pub fn clearance(&self, q: &JointVector) -> Option<Clearance> {
        let placed = self.spheres.place(&self.panda, q, self.finger);
        let s = &self.spheres;
        let mut best: Option<(f64, PairId)> = None;
        let mut offer = |d: f64, pair: PairId| {
            if best.is_none_or(|(b, _)| d < b) {
                best = Some((d, pair));
            }
        };
        for (o_index, obstacle) in self.obstacles.iter().enumerate() {
            for body in 0..LinkId::COUNT {
                if obstacle.ignored_links & (1 << body) != 0 {
                    continue;
                }
                let (start, end) = s.ranges[body];
                for i in start..end {
                    let local = obstacle.local(&placed.centers[i]);
                    offer(
                        obstacle.shape.signed_distance(&local) - s.radii[i],
                        PairId::RobotObstacle(body, o_index),
                    );
                }
            }
        }
        if let Some(held) = &self.held {
            let pose = placed.tcp * held.object.tcp_to_object;
            let centre = Point3::from(pose.translation.vector);
            for (o_index, obstacle) in self.obstacles.iter().enumerate() {
                let resting = held
                    .resting
                    .iter()
                    .any(|&(i, p, r)| i == o_index && (centre - p).norm_squared() <= r * r);
                if !resting {
                    let d = held.object.shape.distance_to(
                        &pose,
                        &obstacle.shape,
                        &obstacle.pose_in_base,
                    );
                    offer(d, PairId::HeldObstacle(o_index));
                }
            }
            for body in 0..LinkId::COUNT {
                if HAND_BODIES.iter().any(|h| h.index() == body) {
                    continue;
                }
                let (start, end) = s.ranges[body];
                for i in start..end {
                    let local = pose.inverse_transform_point(&placed.centers[i]);
                    offer(
                        held.object.shape.signed_distance(&local) - s.radii[i],
                        PairId::HeldRobot(body),
                    );
                }
            }
        }
        let (distance, pair) = best?;
        let held_name = || {
            Body::Held(
                self.held
                    .as_ref()
                    .map_or(String::new(), |h| h.object.name.clone()),
            )
        };
        let link = |i| Body::Robot(LinkId::from_index(i).expect("body index"));
        let (first, second) = match pair {
            PairId::RobotObstacle(b, o) => {
                (link(b), Body::Obstacle(self.obstacles[o].name.clone()))
            }
            PairId::HeldObstacle(o) => {
                (held_name(), Body::Obstacle(self.obstacles[o].name.clone()))
            }
            PairId::HeldRobot(b) => (held_name(), link(b)),
            PairId::SelfPair(a, b) => (link(a), link(b)),
        };
        Some(Clearance {
            distance,
            first,
            second,
        })
    }

    /// True when every configuration on the straight joint-space segment from `a` to `b`,
    /// sampled so that no joint moves more than `resolution` between samples, is free. `a`
    /// itself is not checked (it is where the motion starts from); `b` is.
    pub fn segment_free(&self, a: &JointVector, b: &JointVector, resolution: f64) -> bool {
        crate::joint_path::segment_samples(a, b, resolution).all(|q| self.is_free(&q))
    }

    /// True when every waypoint and every segment of `path` (sampled at `resolution`) is
    /// within the joint limits and free.
    pub fn path_free(&self, path: &crate::JointPath, resolution: f64) -> bool {
        let Some(first) = path.start() else {
            return true;
        };
        // Limits are convex boxes: checking the waypoints covers the segments.
        path.waypoints.iter().all(|q| self.within_limits(q))
            && self.is_free(first)
            && path
                .waypoints
                .windows(2)
                .all(|w| self.segment_free(&w[0], &w[1], resolution))
    }
}
