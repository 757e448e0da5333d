//! The simulated cell: tables, objects and the bar as rapier bodies, and the Panda's links as
//! kinematic bodies that follow the joint commands and push objects through contact.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use orl_robot_model::{JointVector, LinkId, Panda};
use orl_scenario::{ObjectRole, SceneInstance, Shape, TargetShape};
use rapier3d::dynamics::{
    FixedJointBuilder, ImpulseJointHandle, RigidBodyBuilder, RigidBodyHandle,
};
use rapier3d::geometry::{
    ActiveCollisionTypes, Collider, ColliderBuilder, ColliderHandle, Group, InteractionGroups,
    InteractionTestMode, SharedShape,
};
use rapier3d::math::Vector;
use rapier3d::pipeline::PhysicsWorld;
use serde::{Deserialize, Serialize};

use crate::arm::{ArmCommand, ArmState};
use crate::convert::{from_pose, from_vector, to_pose};
use crate::depth_camera::{DepthCamera, DepthImage, Primitive, RenderShape};
use crate::error::SimError;
use crate::gripper::{
    BLOCKED_CYCLES, FINGER_PAD_CENTER, FINGER_PAD_HALF_EXTENTS, GraspOutcome, GripperCommand,
    GripperMode, GripperState, PAD_PRESS_DEPTH, STABLE_CONTACT_CYCLES, TOUCH_DISTANCE,
};

/// Name of the floor body, under the robot base at z = 0.
pub const FLOOR: &str = "floor";
const FLOOR_HALF_SIZE: f64 = 3.0;

/// The Franka's control period.
pub const CONTROL_PERIOD: f64 = 0.001;

/// Most a displaced object is lifted to clear an overlap, m: more than a resting contact dips
/// (well under 1 mm), less than a drop that would topple or bounce it.
pub const DISPLACE_MAX_LIFT: f64 = 0.005;
/// Resolution of that lift, m.
const DISPLACE_LIFT_STEP: f64 = 0.0005;

/// What [`SimWorld::displace_object`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Displaced {
    /// The object's world pose before.
    pub from: Isometry3<f64>,
    /// Its world pose after, lift included.
    pub to: Isometry3<f64>,
    /// How far it was lifted to clear an overlap, m.
    pub lift: f64,
}

/// Physics settings. The defaults are what the tests and benchmarks use.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    /// Physics step, s: one control cycle.
    pub dt: f64,
    /// Constraint solver iterations per step.
    pub solver_iterations: usize,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt: CONTROL_PERIOD,
            solver_iterations: 4,
        }
    }
}

/// What a body is, for ground truth and rendering labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "link", rename_all = "snake_case")]
pub enum BodyKind {
    Floor,
    Table,
    Object,
    Tool,
    /// A calibration target, fixed on its table.
    Target,
    Robot(LinkId),
}

#[derive(Debug, Clone)]
pub(crate) struct Body {
    pub name: String,
    pub kind: BodyKind,
    pub handle: RigidBodyHandle,
    pub collider: ColliderHandle,
    /// Render primitives in the body frame.
    pub visuals: Vec<(Isometry3<f64>, Primitive)>,
}

/// Bodies the robot links belong to (solver group); objects held in the hand leave it.
const ROBOT_GROUP: Group = Group::GROUP_1;
const WORLD_GROUP: Group = Group::GROUP_2;

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

pub struct SimWorld {
    pub(crate) physics: PhysicsWorld,
    pub(crate) panda: Panda,
    pub(crate) scene: SceneInstance,
    pub(crate) config: SimConfig,
    pub(crate) bodies: Vec<Body>,
    /// Index into `bodies` of each robot link, in the order of `LinkId::ALL`.
    pub(crate) links: [usize; LinkId::COUNT],
    pub(crate) arm: ArmState,
    pub(crate) gripper: GripperState,
    pub(crate) pending: Option<ArmCommand>,
    /// The measured state of an arm this one follows ([`SimWorld::follow_arm`]), for the next
    /// cycle, and whether it follows one at all (a cycle without a new state then carries the
    /// last one on at its velocity, unchecked, instead of holding still).
    followed: Option<(JointVector, JointVector)>,
    following: bool,
    pub(crate) camera: DepthCamera,
    pub(crate) camera_mount: Isometry3<f64>,
    pub(crate) step: u64,
}

fn shape_collider(shape: &Shape) -> ColliderBuilder {
    match *shape {
        Shape::Cuboid { half_extents } => ColliderBuilder::cuboid(
            half_extents.x as f32,
            half_extents.y as f32,
            half_extents.z as f32,
        ),
        // Parry's cylinders stand along y; ours along z.
        Shape::Cylinder {
            radius,
            half_height,
        } => ColliderBuilder::cylinder(half_height as f32, radius as f32).position(to_pose(
            &Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2),
        )),
    }
}

/// Adds one body with its collider and render primitives; the collider's user data is the
/// body's index, which is how contacts and depth labels name it.
fn insert_body(
    physics: &mut PhysicsWorld,
    bodies: &mut Vec<Body>,
    name: String,
    kind: BodyKind,
    body: RigidBodyBuilder,
    collider: ColliderBuilder,
    visuals: Vec<(Isometry3<f64>, Primitive)>,
) -> usize {
    let index = bodies.len();
    let handle = physics.bodies.insert(body.build());
    let collider = collider.user_data(index as u128).build();
    let collider = physics
        .colliders
        .insert_with_parent(collider, handle, &mut physics.bodies);
    bodies.push(Body {
        name,
        kind,
        handle,
        collider,
        visuals,
    });
    index
}

impl SimWorld {
    /// Builds the world of one scene with the arm at its home configuration.
    pub fn new(scene: &SceneInstance, config: SimConfig) -> Result<Self, SimError> {
        let panda = match &scene.robot.urdf {
            Some(path) => Panda::from_urdf_file(path).map_err(|e| SimError::RobotModel {
                path: path.clone(),
                message: e.to_string(),
            })?,
            None => Panda::new(),
        };
        Self::with_panda(scene, panda, config)
    }

    pub fn with_panda(
        scene: &SceneInstance,
        panda: Panda,
        config: SimConfig,
    ) -> Result<Self, SimError> {
        if !(config.dt > 0.0 && config.dt.is_finite()) {
            return Err(SimError::Scene(format!(
                "time step {} s must be positive",
                config.dt
            )));
        }
        let limits = panda.limits().joints.clone();
        if let Some((j, v)) = limits.first_violation(&scene.robot.home) {
            return Err(SimError::Scene(format!(
                "home joint {} = {v} rad is outside its limits",
                j + 1
            )));
        }
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = config.dt as f32;
        physics.integration_parameters.num_solver_iterations = config.solver_iterations.max(1);
        // rapier reuses a touching pair's contacts until the pair's relative pose drifts by the
        // recycle distance, 5 cm by default: a finger closing on a cup at 0.05 mm a cycle went
        // unseen by the solver and sank 2 cm into it, the cup never pushed. Contacts are
        // recomputed every cycle instead.
        physics.integration_parameters.contact_recycling = false;

        let mut bodies = Vec::new();
        let world_groups = groups(WORLD_GROUP, Group::ALL);
        // The floor the tables stand on (their bottoms are at z = 0): what falls off a table
        // lands there, and the camera sees it beyond a table's edge.
        let floor_half = Vector3::new(FLOOR_HALF_SIZE, FLOOR_HALF_SIZE, 0.05);
        insert_body(
            &mut physics,
            &mut bodies,
            FLOOR.to_string(),
            BodyKind::Floor,
            RigidBodyBuilder::fixed().pose(to_pose(
                &(scene.robot.base * Isometry3::translation(0.0, 0.0, -floor_half.z)),
            )),
            ColliderBuilder::cuboid(
                floor_half.x as f32,
                floor_half.y as f32,
                floor_half.z as f32,
            )
            .friction(0.5)
            .solver_groups(world_groups),
            vec![(
                Isometry3::identity(),
                Primitive::Cuboid {
                    half_extents: floor_half,
                },
            )],
        );
        for t in &scene.tables {
            let h = t.half_extents;
            insert_body(
                &mut physics,
                &mut bodies,
                t.name.clone(),
                BodyKind::Table,
                RigidBodyBuilder::fixed().pose(to_pose(&t.pose)),
                ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32)
                    .friction(t.friction as f32)
                    .solver_groups(world_groups),
                vec![(Isometry3::identity(), Primitive::Cuboid { half_extents: h })],
            );
        }
        for o in &scene.objects {
            let kind = match o.role {
                ObjectRole::Object => BodyKind::Object,
                ObjectRole::Tool => BodyKind::Tool,
            };
            insert_body(
                &mut physics,
                &mut bodies,
                o.name.clone(),
                kind,
                RigidBodyBuilder::dynamic()
                    .pose(to_pose(&o.pose))
                    .can_sleep(true),
                shape_collider(&o.shape)
                    .mass(o.mass as f32)
                    .friction(o.friction as f32)
                    .solver_groups(world_groups),
                vec![(Isometry3::identity(), Primitive::from(&o.shape))],
            );
        }

        // Calibration targets are glued to their tables: a ball left free would roll away.
        for t in &scene.targets {
            let TargetShape::Sphere { radius } = t.shape;
            insert_body(
                &mut physics,
                &mut bodies,
                t.name.clone(),
                BodyKind::Target,
                RigidBodyBuilder::fixed().pose(to_pose(&Isometry3::translation(
                    t.centre.x, t.centre.y, t.centre.z,
                ))),
                ColliderBuilder::ball(radius as f32)
                    .friction(0.5)
                    .solver_groups(world_groups),
                vec![(Isometry3::identity(), Primitive::Sphere { radius })],
            );
        }

        // Robot links: kinematic bodies whose colliders are the sphere model (fingers: pads).
        // They also report contacts with fixed tables, so plans can be checked against them.
        let robot_groups = groups(ROBOT_GROUP, Group::ALL);
        let poses = panda.link_poses(&scene.robot.home);
        let base = scene.robot.base;
        let fingers = panda.finger_poses(poses.hand(), scene.robot.finger);
        let mut links = [0usize; LinkId::COUNT];
        for (k, &link) in LinkId::ALL.iter().enumerate() {
            let (pose, shapes, visuals): (Isometry3<f64>, Vec<_>, Vec<_>) = match link {
                LinkId::LeftFinger | LinkId::RightFinger => {
                    let pad = Isometry3::translation(
                        FINGER_PAD_CENTER[0],
                        FINGER_PAD_CENTER[1],
                        FINGER_PAD_CENTER[2],
                    );
                    let [hx, hy, hz] = FINGER_PAD_HALF_EXTENTS;
                    let pose = fingers[usize::from(link == LinkId::RightFinger)];
                    (
                        base * pose,
                        vec![(
                            to_pose(&pad),
                            SharedShape::cuboid(hx as f32, hy as f32, hz as f32),
                        )],
                        vec![(
                            pad,
                            Primitive::Cuboid {
                                half_extents: Vector3::new(hx, hy, hz),
                            },
                        )],
                    )
                }
                _ => {
                    let spheres: Vec<_> = panda
                        .sphere_model()
                        .spheres
                        .iter()
                        .filter(|s| s.link == link)
                        .collect();
                    (
                        base * poses.get(link).expect("arm link"),
                        spheres
                            .iter()
                            .map(|s| {
                                (
                                    to_pose(&Isometry3::translation(
                                        s.center.x, s.center.y, s.center.z,
                                    )),
                                    SharedShape::ball(s.radius as f32),
                                )
                            })
                            .collect(),
                        spheres
                            .iter()
                            .map(|s| {
                                (
                                    Isometry3::translation(s.center.x, s.center.y, s.center.z),
                                    Primitive::Sphere { radius: s.radius },
                                )
                            })
                            .collect(),
                    )
                }
            };
            if shapes.is_empty() {
                return Err(SimError::Scene(format!(
                    "robot link {link:?} has no collision spheres"
                )));
            }
            links[k] = insert_body(
                &mut physics,
                &mut bodies,
                link.urdf_name().to_string(),
                BodyKind::Robot(link),
                RigidBodyBuilder::kinematic_position_based().pose(to_pose(&pose)),
                ColliderBuilder::compound(shapes)
                    .friction(1.0)
                    .solver_groups(robot_groups)
                    .active_collision_types(
                        ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED,
                    ),
                visuals,
            );
        }

        let k = &scene.camera;
        let camera = DepthCamera::new(
            crate::depth_camera::Intrinsics {
                width: k.width,
                height: k.height,
                fx: k.fx,
                fy: k.fy,
                cx: k.cx,
                cy: k.cy,
            },
            crate::depth_camera::D435NoiseModel {
                subpixel: k.subpixel,
                baseline: k.baseline,
                min_depth: k.min_depth,
                max_depth: k.max_depth,
                dropout_probability: k.dropout,
                enabled: true,
            },
            k.depth_unit,
        )?;

        Ok(Self {
            physics,
            arm: ArmState::new(scene.robot.home, limits),
            gripper: GripperState::new(scene.robot.finger),
            camera_mount: k.mount.isometry(),
            panda,
            scene: scene.clone(),
            config,
            bodies,
            links,
            pending: None,
            followed: None,
            following: false,
            camera,
            step: 0,
        })
    }

    pub fn panda(&self) -> &Panda {
        &self.panda
    }

    pub fn scene(&self) -> &SceneInstance {
        &self.scene
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.step as f64 * self.config.dt
    }

    pub fn step_count(&self) -> u64 {
        self.step
    }

    pub fn arm(&self) -> &ArmState {
        &self.arm
    }

    /// The command for the next cycle. It is checked against the joint limits when the cycle
    /// runs; one that breaks them stops the arm, as the Franka's reflexes do.
    pub fn command_arm(&mut self, command: ArmCommand) -> Result<(), SimError> {
        if let Some(f) = self.arm.fault {
            return Err(SimError::ArmStopped(f));
        }
        ArmState::validate(&command)?;
        self.pending = Some(command);
        Ok(())
    }

    /// The next cycle puts the arm at `q` moving at `dq`, as measured on another arm this
    /// one stands in for (a Franka, with the world's objects and camera simulated here): no
    /// limit is checked, the arm followed has reflexes of its own. Takes the place of any
    /// pending command.
    pub fn follow_arm(&mut self, q: JointVector, dq: JointVector) {
        self.pending = None;
        self.followed = Some((q, dq));
        self.following = true;
    }

    /// Clears a reflex and holds the arm where it stopped.
    pub fn recover_arm(&mut self) {
        self.arm.recover();
        self.pending = None;
    }

    pub fn command_gripper(&mut self, command: GripperCommand) -> Result<(), SimError> {
        let max = 2.0 * self.panda.limits().gripper.finger_max;
        let (GripperCommand::Move { width, speed } | GripperCommand::Grasp { width, speed, .. }) =
            command;
        if !(0.0..=max).contains(&width) {
            return Err(SimError::GripperWidth { width, max });
        }
        let speed = speed.clamp(1e-4, self.panda.limits().gripper.speed);
        match command {
            GripperCommand::Move { width, .. } => {
                self.release();
                self.gripper.mode = GripperMode::Moving {
                    target: width,
                    speed,
                };
            }
            // As the Franka Hand's grasp: the fingers close until something stops them or they
            // meet; the commanded width is the object's expected width, which the caller
            // judges the outcome by (libfranka's epsilons), not where the fingers stop. Closing
            // only to that width made a grasp of an object exactly that wide a race between
            // the last closing step and the contact counting as stable ("held nothing" with an
            // opening equal to the cup's width).
            GripperCommand::Grasp { .. } => {
                self.release();
                self.gripper.touching = None;
                self.gripper.blocked = 0;
                self.gripper.outcome = Some(GraspOutcome::Closing);
                self.gripper.mode = GripperMode::Closing { target: 0.0, speed };
            }
        }
        Ok(())
    }

    /// Total opening of the hand, m.
    pub fn gripper_width(&self) -> f64 {
        self.gripper.width()
    }

    /// The last grasp's outcome, if any.
    pub fn grasp_outcome(&self) -> Option<&GraspOutcome> {
        self.gripper.outcome.as_ref()
    }

    /// Name of the body held in the hand.
    pub fn held_body(&self) -> Option<&str> {
        match self.gripper.mode {
            GripperMode::Holding { body } => Some(&self.bodies[body].name),
            _ => None,
        }
    }

    fn release(&mut self) {
        if let GripperMode::Holding { body } = self.gripper.mode {
            if let Some(joint) = self.gripper.joint.take() {
                self.physics.impulse_joints.remove(joint, true);
            }
            let collider = self.bodies[body].collider;
            if let Some(c) = self.physics.colliders.get_mut(collider) {
                c.set_solver_groups(groups(WORLD_GROUP, Group::ALL));
            }
            if let Some(b) = self.physics.bodies.get_mut(self.bodies[body].handle) {
                b.wake_up(true);
            }
            self.gripper.outcome = Some(GraspOutcome::Released {
                body: self.bodies[body].name.clone(),
            });
            self.gripper.mode = GripperMode::Idle;
        }
    }

    /// The two finger pads' colliders.
    fn finger_pads(&self) -> [&Collider; 2] {
        [LinkId::LeftFinger, LinkId::RightFinger]
            .map(|finger| &self.physics.colliders[self.bodies[self.links[finger.index()]].collider])
    }

    /// The bodies a grasp can take (objects and tools), by index, with their colliders.
    fn graspable(&self) -> impl Iterator<Item = (usize, &Collider)> {
        self.bodies
            .iter()
            .enumerate()
            .filter(|(_, b)| matches!(b.kind, BodyKind::Object | BodyKind::Tool))
            .map(|(i, b)| (i, &self.physics.colliders[b.collider]))
    }

    /// The dynamic body both finger pads touch, if the same one. Gaps are measured with
    /// parry at the current poses: rapier's cached manifolds lag behind kinematic motion.
    fn body_between_fingers(&self) -> Option<usize> {
        let pads = self.finger_pads();
        self.graspable()
            .find(|(_, c)| {
                pads.iter().all(|f| {
                    rapier3d::parry::query::distance(
                        f.position(),
                        f.shape(),
                        c.position(),
                        c.shape(),
                    )
                    .is_ok_and(|d| d.distance <= TOUCH_DISTANCE)
                })
            })
            .map(|(i, _)| i)
    }

    /// The object or tool a finger pad presses deepest into, and how deep (m), if any.
    fn deepest_pad_press(&self) -> Option<(usize, f32)> {
        let pads = self.finger_pads();
        self.graspable()
            .flat_map(|(i, c)| {
                pads.into_iter().filter_map(move |f| {
                    rapier3d::parry::query::contact(
                        f.position(),
                        f.shape(),
                        c.position(),
                        c.shape(),
                        0.0,
                    )
                    .ok()
                    .flatten()
                    .map(|contact| (i, -contact.dist))
                })
            })
            .filter(|&(_, depth)| depth > 0.0)
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    fn update_gripper(&mut self) {
        let dt = self.config.dt;
        match self.gripper.mode.clone() {
            GripperMode::Idle | GripperMode::Holding { .. } => {}
            GripperMode::Moving { target, speed } => {
                if self.gripper.approach(target, speed, dt) {
                    self.gripper.mode = GripperMode::Idle;
                }
            }
            GripperMode::Closing { target, speed } => {
                match (self.body_between_fingers(), self.gripper.touching) {
                    (Some(b), Some((prev, n))) if b == prev => {
                        self.gripper.touching = Some((b, n + 1))
                    }
                    (Some(b), _) => self.gripper.touching = Some((b, 1)),
                    (None, _) => self.gripper.touching = None,
                }
                if let Some((body, n)) = self.gripper.touching {
                    if n >= STABLE_CONTACT_CYCLES {
                        self.attach(body);
                        return;
                    }
                    // Fingers in contact stop pressing further while the contact settles.
                    return;
                }
                match self.deepest_pad_press() {
                    Some((body, depth)) if depth > PAD_PRESS_DEPTH => {
                        self.gripper.blocked += 1;
                        if self.gripper.blocked >= BLOCKED_CYCLES {
                            self.gripper.mode = GripperMode::Idle;
                            self.gripper.outcome = Some(GraspOutcome::Blocked {
                                body: self.bodies[body].name.clone(),
                                width: self.gripper.width(),
                            });
                        }
                        // The fingers wait for the body to give way rather than drive into it.
                        return;
                    }
                    _ => self.gripper.blocked = 0,
                }
                if self.gripper.approach(target, speed, dt) {
                    self.gripper.mode = GripperMode::Idle;
                    self.gripper.outcome = Some(GraspOutcome::ClosedOnNothing {
                        width: self.gripper.width(),
                    });
                }
            }
        }
    }

    fn attach(&mut self, body: usize) {
        let hand = self.bodies[self.links[LinkId::Hand.index()]].handle;
        let obj = self.bodies[body].handle;
        let (Some(h), Some(o)) = (self.physics.bodies.get(hand), self.physics.bodies.get(obj))
        else {
            return;
        };
        let hand_to_obj = from_pose(h.position()).inverse() * from_pose(o.position());
        let joint = FixedJointBuilder::new()
            .local_frame1(to_pose(&hand_to_obj))
            .local_frame2(to_pose(&Isometry3::identity()))
            .contacts_enabled(false);
        let handle: ImpulseJointHandle = self.physics.impulse_joints.insert(hand, obj, joint, true);
        if let Some(c) = self.physics.colliders.get_mut(self.bodies[body].collider) {
            // The fingers hold it through the joint, not by pressing into it.
            c.set_solver_groups(groups(WORLD_GROUP, Group::ALL ^ ROBOT_GROUP));
        }
        self.gripper.joint = Some(handle);
        self.gripper.mode = GripperMode::Holding { body };
        self.gripper.touching = None;
        self.gripper.outcome = Some(GraspOutcome::Holding {
            body: self.bodies[body].name.clone(),
            width: self.gripper.width(),
        });
    }

    /// World poses of every robot body for configuration `q` and finger opening `finger`.
    fn robot_poses(&self, q: &JointVector, finger: f64) -> [Isometry3<f64>; LinkId::COUNT] {
        let base = self.scene.robot.base;
        let poses = self.panda.link_poses(q);
        let fingers = self.panda.finger_poses(poses.hand(), finger);
        std::array::from_fn(|k| match LinkId::ALL[k] {
            LinkId::LeftFinger => base * fingers[0],
            LinkId::RightFinger => base * fingers[1],
            link => base * poses.get(link).expect("arm link"),
        })
    }

    /// Runs one control cycle: the pending arm command, the gripper, then physics.
    pub fn step(&mut self) {
        match self.followed.take() {
            Some((q, dq)) => self.arm.follow(q, dq, self.config.dt),
            // A state the followed arm's stream skipped: where it went at the speed it had
            // (a measured arm at rest jitters by hundredths of a rad/s, and holding still
            // would read as a deceleration beyond any limit).
            None if self.following => {
                let (q, dq) = (self.arm.q, self.arm.dq);
                let next = std::array::from_fn(|i| q[i] + dq[i] * self.config.dt);
                self.arm.follow(next, dq, self.config.dt);
            }
            None => {
                let command = self.pending.take();
                self.arm
                    .advance(command.as_ref(), self.config.dt, self.step);
            }
        }
        self.update_gripper();
        let poses = self.robot_poses(&self.arm.q, self.gripper.finger);
        for (k, pose) in poses.iter().enumerate() {
            if let Some(b) = self
                .physics
                .bodies
                .get_mut(self.bodies[self.links[k]].handle)
            {
                b.set_next_kinematic_position(to_pose(pose));
            }
        }
        self.physics.step();
        self.step += 1;
    }

    /// Runs `n` cycles holding the current command (or still, without one).
    pub fn step_n(&mut self, n: u64) {
        for _ in 0..n {
            let hold = self.pending;
            self.step();
            if let Some(ArmCommand::Velocity(v)) = hold {
                self.pending = Some(ArmCommand::Velocity(v));
            }
        }
    }

    pub(crate) fn body_index(&self, name: &str) -> Result<usize, SimError> {
        self.bodies
            .iter()
            .position(|b| b.name == name)
            .ok_or_else(|| SimError::UnknownBody(name.to_string()))
    }

    /// World pose of a body by name.
    pub fn body_pose(&self, name: &str) -> Result<Isometry3<f64>, SimError> {
        let b = &self.bodies[self.body_index(name)?];
        Ok(from_pose(self.physics.bodies[b.handle].position()))
    }

    /// Linear velocity of a body by name, m/s.
    pub fn body_velocity(&self, name: &str) -> Result<Vector3<f64>, SimError> {
        let b = &self.bodies[self.body_index(name)?];
        Ok(from_vector(self.physics.bodies[b.handle].linvel()))
    }

    /// Moves a dynamic body (and wakes it), as a person resetting the scene would.
    pub fn set_body_pose(&mut self, name: &str, pose: &Isometry3<f64>) -> Result<(), SimError> {
        let b = &self.bodies[self.body_index(name)?];
        if matches!(b.kind, BodyKind::Robot(_)) {
            return Err(SimError::Scene(format!(
                "`{name}` is driven by the arm; command the joints instead"
            )));
        }
        let body = &mut self.physics.bodies[b.handle];
        body.set_position(to_pose(pose), true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(Vector::ZERO, true);
        Ok(())
    }

    /// Fault injection, as a person nudging an object: moves the scenario object `name` by
    /// `offset` (world frame, m) and turns it by `yaw` (rad) about the world z axis through its
    /// centre, velocities zeroed and woken (with whatever touched it, so nothing is left
    /// resting on air). Refused for a name that is no scenario object, an object held in the
    /// hand or pinched by both finger pads (moving it would pull it through the grip), and a
    /// pose that overlaps another body, the arm included; an overlap that a lift of up to
    /// [`DISPLACE_MAX_LIFT`] clears (a resting contact, a shallow dip into the table) is
    /// cleared by the smallest such lift, and the object settles back under gravity.
    pub fn displace_object(
        &mut self,
        name: &str,
        offset: Vector3<f64>,
        yaw: f64,
    ) -> Result<Displaced, SimError> {
        let index = self
            .bodies
            .iter()
            .position(|b| b.name == name && matches!(b.kind, BodyKind::Object | BodyKind::Tool))
            .ok_or_else(|| SimError::UnknownObject {
                name: name.to_string(),
                known: self.scene.objects.iter().map(|o| o.name.clone()).collect(),
            })?;
        if !(offset.iter().all(|v| v.is_finite()) && yaw.is_finite()) {
            return Err(SimError::DisplacementNotFinite {
                object: name.to_string(),
                offset: offset.into(),
                yaw,
            });
        }
        let gripped = match self.gripper.mode {
            GripperMode::Holding { body } => body == index,
            GripperMode::Closing { .. } => self.body_between_fingers() == Some(index),
            _ => false,
        };
        if gripped {
            return Err(SimError::ObjectHeld(name.to_string()));
        }
        let (handle, collider) = (self.bodies[index].handle, self.bodies[index].collider);
        let from = from_pose(self.physics.bodies[handle].position());
        let mut to = from;
        to.translation.vector += offset;
        to.rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * from.rotation;
        let lift = self.clearing_lift(index, &to)?;
        to.translation.vector.z += lift;

        let touching: Vec<RigidBodyHandle> = self
            .physics
            .narrow_phase
            .contact_pairs_with(collider)
            .filter(|p| p.has_any_active_contact())
            .map(|p| {
                if p.collider1 == collider {
                    p.collider2
                } else {
                    p.collider1
                }
            })
            .filter_map(|c| self.physics.colliders.get(c)?.parent())
            .collect();
        for h in touching {
            if let Some(b) = self.physics.bodies.get_mut(h) {
                b.wake_up(true);
            }
        }
        let body = &mut self.physics.bodies[handle];
        body.set_position(to_pose(&to), true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(Vector::ZERO, true);
        Ok(Displaced {
            from,
            // As stored (f32), which is what the ground truth reports.
            to: from_pose(body.position()),
            lift,
        })
    }

    /// The smallest lift, in steps of [`DISPLACE_LIFT_STEP`] up to [`DISPLACE_MAX_LIFT`], at
    /// which body `index` at `pose` overlaps no other body; an error naming the body it still
    /// overlaps at the highest.
    fn clearing_lift(&self, index: usize, pose: &Isometry3<f64>) -> Result<f64, SimError> {
        let b = &self.bodies[index];
        let moved = &self.physics.colliders[b.collider];
        // The collider's pose in its body's frame (a cylinder stands turned in it).
        let local = from_pose(self.physics.bodies[b.handle].position()).inverse()
            * from_pose(moved.position());
        let overlapped = |lift: f64| {
            let at = to_pose(&(Isometry3::translation(0.0, 0.0, lift) * pose * local));
            self.bodies
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != index)
                .find(|(_, other)| {
                    let c = &self.physics.colliders[other.collider];
                    rapier3d::parry::query::intersection_test(
                        &at,
                        moved.shape(),
                        c.position(),
                        c.shape(),
                    )
                    .is_ok_and(|hit| hit.intersecting)
                })
                .map(|(_, other)| other.name.clone())
        };
        let steps = (DISPLACE_MAX_LIFT / DISPLACE_LIFT_STEP).round() as u32;
        let mut last = None;
        for k in 0..=steps {
            let lift = f64::from(k) * DISPLACE_LIFT_STEP;
            match overlapped(lift) {
                None => return Ok(lift),
                Some(other) => last = Some(other),
            }
        }
        let at = pose.translation.vector;
        Err(SimError::DisplacedIntoBody {
            object: b.name.clone(),
            at: at.into(),
            other: last.unwrap_or_default(),
            max_lift: DISPLACE_MAX_LIFT,
        })
    }

    /// World pose of the TCP.
    pub fn tcp_pose(&self) -> Isometry3<f64> {
        self.scene.robot.base * self.panda.tcp_pose(&self.arm.q)
    }

    /// Where the camera really sits on the hand (the scenario's `camera.mount` unless
    /// [`Self::set_camera_mount`] moved it).
    pub fn camera_mount(&self) -> Isometry3<f64> {
        self.camera_mount
    }

    /// Mounts the camera at `mount` in the hand frame: the simulator's truth, which the
    /// scenario (what the stack believes) need not say. Only the renderer uses it; a hand-eye
    /// calibration is what finds it.
    pub fn set_camera_mount(&mut self, mount: Isometry3<f64>) {
        self.camera_mount = mount;
    }

    /// World pose of the in-hand camera's optical frame (x right, y down, z forward).
    pub fn camera_pose(&self) -> Isometry3<f64> {
        let poses = self.panda.link_poses(&self.arm.q);
        self.scene.robot.base * poses.hand() * self.camera_mount
    }

    pub fn depth_camera(&self) -> &DepthCamera {
        &self.camera
    }

    /// Every body as render primitives at its current pose; labels are body index + 1.
    pub fn render_shapes(&self) -> Vec<RenderShape> {
        let mut out = Vec::new();
        for (i, b) in self.bodies.iter().enumerate() {
            let pose = from_pose(self.physics.bodies[b.handle].position());
            for (local, primitive) in &b.visuals {
                out.push(RenderShape {
                    pose: pose * local,
                    primitive: *primitive,
                    label: (i + 1) as u16,
                });
            }
        }
        out
    }

    /// A depth frame from the in-hand camera. `seed` fixes the sensor noise.
    pub fn render_depth(&self, seed: u64) -> DepthImage {
        self.camera
            .render(&self.render_shapes(), &self.camera_pose(), seed)
    }

    /// Name of the body a depth label stands for.
    pub fn label_name(&self, label: u16) -> Option<&str> {
        (label as usize)
            .checked_sub(1)
            .and_then(|i| self.bodies.get(i))
            .map(|b| b.name.as_str())
    }

    /// Robot bodies within `max_distance` (m) of a body that is not the robot, with the gap
    /// (negative: penetration), sorted. Gaps are measured exactly with parry for every pair
    /// the broad phase reports: rapier's manifold distances lag behind kinematic motion.
    /// The base link standing on the floor is not reported.
    pub fn robot_contacts(&self, max_distance: f64) -> Vec<(String, String, f64)> {
        let mut out = Vec::new();
        for pair in self.physics.narrow_phase.contact_pairs() {
            let (Some(c1), Some(c2)) = (
                self.physics.colliders.get(pair.collider1),
                self.physics.colliders.get(pair.collider2),
            ) else {
                continue;
            };
            let (b1, b2) = (
                &self.bodies[c1.user_data as usize],
                &self.bodies[c2.user_data as usize],
            );
            let (robot, rc, other, oc) = match (b1.kind, b2.kind) {
                (BodyKind::Robot(_), BodyKind::Robot(_)) => continue,
                (BodyKind::Robot(_), _) => (b1, c1, b2, c2),
                (_, BodyKind::Robot(_)) => (b2, c2, b1, c1),
                _ => continue,
            };
            if robot.kind == BodyKind::Robot(LinkId::Link0) && other.kind == BodyKind::Floor {
                continue;
            }
            let Ok(d) = rapier3d::parry::query::distance(
                rc.position(),
                rc.shape(),
                oc.position(),
                oc.shape(),
            ) else {
                continue;
            };
            if (d.distance as f64) <= max_distance {
                out.push((robot.name.clone(), other.name.clone(), d.distance as f64));
            }
        }
        out.sort_by(|a, b| (&a.0, &a.1).cmp(&(&b.0, &b.1)));
        out
    }

    /// Centre of a body in the world, m.
    pub fn body_position(&self, name: &str) -> Result<Point3<f64>, SimError> {
        self.body_pose(name).map(|p| p.translation.vector.into())
    }
}
