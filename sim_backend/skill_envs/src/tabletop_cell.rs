//! The kinematic execution mode's physics: the scene's floor, tables and objects as rapier
//! bodies, with the effector as one kinematic body.
//!
//! Bodies are built exactly as `orl_sim_world::SimWorld` builds them (fixed boxes for the
//! floor and tables, dynamic bodies with the scene's mass and friction, cylinders along z,
//! the same gravity, step and solver iterations), so the objects behave alike in both
//! modes. `SimWorld` has no kinematic body other than the arm's links yet, hence this cell
//! (see the crate docs for the change asked of `sim_backend`).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use orl_scenario::{SceneInstance, Shape};
use orl_sim_world::depth_camera::{Primitive, RenderShape};
use rapier3d::dynamics::{RigidBodyBuilder, RigidBodyHandle, RigidBodyType};
use rapier3d::geometry::ColliderBuilder;
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::pipeline::PhysicsWorld;

/// Half extents of the closed fingers of the Franka Hand as one box (the two pads of
/// `sim_backend`'s gripper, 0.02 x 0.01 x 0.05 m each, side by side): the pusher of
/// EdgePush.
pub const PUSHER_HALF_EXTENTS: [f64; 3] = [0.01, 0.01, 0.025];

/// Where the pusher waits between pushes, out of everyone's way.
const PUSHER_PARKING: [f64; 3] = [0.0, 0.0, 5.0];

const FLOOR_HALF: [f64; 3] = [3.0, 3.0, 0.05];

pub(crate) fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

pub(crate) fn from_pose(p: &Pose) -> Isometry3<f64> {
    let (t, q) = (p.translation, p.rotation);
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::new_normalize(Quaternion::new(
            q.w as f64, q.x as f64, q.y as f64, q.z as f64,
        )),
    )
}

/// What a body of the cell is, for rendering labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CellBodyKind {
    Floor,
    Table,
    Object,
    Pusher,
}

struct CellBody {
    name: String,
    kind: CellBodyKind,
    handle: RigidBodyHandle,
    primitive: Primitive,
    /// Primitive in the body frame.
    local: Isometry3<f64>,
}

/// Floor, tables, objects and the pusher in one rapier world.
pub(crate) struct TabletopCell {
    physics: PhysicsWorld,
    bodies: Vec<CellBody>,
    pusher: usize,
    dt: f64,
    steps: u64,
}

fn collider_of(shape: &Shape) -> ColliderBuilder {
    match *shape {
        Shape::Cuboid { half_extents: h } => {
            ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32)
        }
        // Parry's cylinders stand along y; ours along z.
        Shape::Cylinder {
            radius,
            half_height,
        } => ColliderBuilder::cylinder(half_height as f32, radius as f32).position(to_pose(
            &Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2),
        )),
    }
}

impl TabletopCell {
    /// The cell of `scene`, stepped every `dt` seconds with `solver_iterations` iterations.
    pub fn new(scene: &SceneInstance, dt: f64, solver_iterations: usize) -> Self {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        physics.integration_parameters.dt = dt as f32;
        physics.integration_parameters.num_solver_iterations = solver_iterations.max(1);
        // Contacts recomputed every step, as in orl-sim's world (rapier reuses a touching
        // pair's contacts until the pair has drifted 5 cm, so a bar turning against a cup
        // pushed it from where it had been).
        physics.integration_parameters.contact_recycling = false;
        let mut cell = Self {
            physics,
            bodies: Vec::new(),
            pusher: 0,
            dt,
            steps: 0,
        };
        let floor = Vector3::from(FLOOR_HALF);
        cell.insert(
            orl_sim_world::FLOOR.to_string(),
            CellBodyKind::Floor,
            RigidBodyBuilder::fixed().pose(to_pose(
                &(scene.robot.base * Isometry3::translation(0.0, 0.0, -floor.z)),
            )),
            ColliderBuilder::cuboid(floor.x as f32, floor.y as f32, floor.z as f32).friction(0.5),
            Primitive::Cuboid {
                half_extents: floor,
            },
            Isometry3::identity(),
        );
        for t in &scene.tables {
            let h = t.half_extents;
            cell.insert(
                t.name.clone(),
                CellBodyKind::Table,
                RigidBodyBuilder::fixed().pose(to_pose(&t.pose)),
                ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32)
                    .friction(t.friction as f32),
                Primitive::Cuboid { half_extents: h },
                Isometry3::identity(),
            );
        }
        for o in &scene.objects {
            cell.insert(
                o.name.clone(),
                CellBodyKind::Object,
                // Rapier does not wake a sleeping body that a kinematic body moves into:
                // the pusher would pass through a plate that fell asleep while it came.
                RigidBodyBuilder::dynamic()
                    .pose(to_pose(&o.pose))
                    .can_sleep(false),
                collider_of(&o.shape)
                    .mass(o.mass as f32)
                    .friction(o.friction as f32),
                Primitive::from(&o.shape),
                Isometry3::identity(),
            );
        }
        let p = Vector3::from(PUSHER_HALF_EXTENTS);
        cell.pusher = cell.insert(
            "pusher".to_string(),
            CellBodyKind::Pusher,
            RigidBodyBuilder::kinematic_position_based().pose(to_pose(&Isometry3::translation(
                PUSHER_PARKING[0],
                PUSHER_PARKING[1],
                PUSHER_PARKING[2],
            ))),
            // The fingers' friction in sim_backend.
            ColliderBuilder::cuboid(p.x as f32, p.y as f32, p.z as f32).friction(1.0),
            Primitive::Cuboid { half_extents: p },
            Isometry3::identity(),
        );
        cell
    }

    fn insert(
        &mut self,
        name: String,
        kind: CellBodyKind,
        body: RigidBodyBuilder,
        collider: ColliderBuilder,
        primitive: Primitive,
        local: Isometry3<f64>,
    ) -> usize {
        let physics = &mut self.physics;
        let handle = physics.bodies.insert(body.build());
        physics
            .colliders
            .insert_with_parent(collider.build(), handle, &mut physics.bodies);
        self.bodies.push(CellBody {
            name,
            kind,
            handle,
            primitive,
            local,
        });
        self.bodies.len() - 1
    }

    fn index(&self, name: &str) -> Option<usize> {
        self.bodies.iter().position(|b| b.name == name)
    }

    /// World pose of a body by name.
    pub fn body_pose(&self, name: &str) -> Option<Isometry3<f64>> {
        let b = &self.bodies[self.index(name)?];
        Some(from_pose(self.physics.bodies[b.handle].position()))
    }

    /// Largest linear (m/s) and angular (rad/s) speed of the dynamic bodies.
    pub fn max_speeds(&self) -> (f64, f64) {
        let mut out = (0.0f64, 0.0f64);
        for b in self
            .bodies
            .iter()
            .filter(|b| b.kind == CellBodyKind::Object)
        {
            let rb = &self.physics.bodies[b.handle];
            if rb.body_type() == RigidBodyType::Dynamic {
                out.0 = out.0.max(rb.linvel().length() as f64);
                out.1 = out.1.max(rb.angvel().length() as f64);
            }
        }
        out
    }

    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    pub fn step(&mut self) {
        self.physics.step();
        self.steps += 1;
    }

    /// Makes body `name` kinematic (held) or dynamic again (released, at rest).
    pub fn set_held(&mut self, name: &str, held: bool) -> Option<()> {
        let b = &self.bodies[self.index(name)?];
        let rb = &mut self.physics.bodies[b.handle];
        if held {
            rb.set_body_type(RigidBodyType::KinematicPositionBased, true);
        } else {
            rb.set_body_type(RigidBodyType::Dynamic, true);
            rb.set_linvel(Vector::ZERO, true);
            rb.set_angvel(Vector::ZERO, true);
        }
        Some(())
    }

    /// The pose a kinematic body reaches at the end of the next step.
    pub fn set_kinematic_target(&mut self, name: &str, pose: &Isometry3<f64>) -> Option<()> {
        let b = &self.bodies[self.index(name)?];
        self.physics.bodies[b.handle].set_next_kinematic_position(to_pose(pose));
        Some(())
    }

    /// Puts the pusher at `pose` at rest (it is the effector, placed as the arm would
    /// bring it there), or back in its parking place for `None`.
    pub fn place_pusher(&mut self, pose: Option<&Isometry3<f64>>) {
        let park = Isometry3::translation(PUSHER_PARKING[0], PUSHER_PARKING[1], PUSHER_PARKING[2]);
        let pose = to_pose(pose.unwrap_or(&park));
        let rb = &mut self.physics.bodies[self.bodies[self.pusher].handle];
        rb.set_position(pose, true);
        rb.set_next_kinematic_position(pose);
    }

    /// The pusher's name, for [`Self::set_kinematic_target`].
    pub fn pusher_name(&self) -> &str {
        &self.bodies[self.pusher].name
    }

    /// Every body but the pusher as render primitives, labelled by body index + 1.
    pub fn render_shapes(&self) -> Vec<RenderShape> {
        self.bodies
            .iter()
            .enumerate()
            .filter(|(_, b)| b.kind != CellBodyKind::Pusher)
            .map(|(i, b)| RenderShape {
                pose: from_pose(self.physics.bodies[b.handle].position()) * b.local,
                primitive: b.primitive,
                label: (i + 1) as u16,
            })
            .collect()
    }

    /// Name of the body a render label stands for.
    pub fn label_name(&self, label: u16) -> Option<&str> {
        (label as usize)
            .checked_sub(1)
            .and_then(|i| self.bodies.get(i))
            .map(|b| b.name.as_str())
    }
}
