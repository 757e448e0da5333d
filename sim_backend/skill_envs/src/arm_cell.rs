//! The arm execution mode: the whole Panda in `orl_sim_world::SimWorld`, driven at 1 kHz.
//!
//! Straight lines are tracked every cycle by damped least squares from the current
//! configuration (three Gauss-Newton iterations on the cycle's target), timed by
//! [`LineProfile`]; transits between poses are joint-space minimum-jerk motions at half
//! the joint limits, straight where the scene (`motion_planning`) leaves that free and along
//! an RRT-Connect path around the tables and objects otherwise. Every command goes through
//! the simulator's Franka-style limit checks, so a motion that would trip the real robot's
//! reflexes fails here too.

use nalgebra::{Isometry3, Matrix6, Translation3, Vector3, Vector6};
use orl_motion::{
    CollisionOptions, CollisionWorld, HeldObject, RrtOptions, rrt_connect, segment_samples,
};
use orl_robot_model::{IkOptions, JointVector};
use orl_scenario::SceneInstance;
use orl_sim_world::{
    ArmCommand, GraspOutcome, GripperCommand, MinimumJerkMotion, SimConfig, SimWorld,
};

use crate::env::EnvError;
use crate::line_profile::LineProfile;

/// Share of the joint limits transits use.
const TRANSIT_SCALE: f64 = 0.5;
/// Finger speed, m/s of total opening (the Franka Hand's 0.2 m/s of REFERENCE.md halved).
const FINGER_SPEED: f64 = 0.1;
/// Longest wait for the fingers, s.
const FINGER_TIMEOUT: f64 = 2.0;

/// Why the arm could not carry out a motion.
pub(crate) type ExecutionFailure = String;

pub(crate) struct ArmCell {
    pub world: SimWorld,
    /// The scene for checking transits, its objects moved to where the simulator has them
    /// before each check.
    collision: CollisionWorld,
    /// The shape of the body [`Self::hold`] took out of the obstacles.
    held_shape: Option<orl_motion::CollisionShape>,
}

/// Joint step between collision-checked samples of a transit, rad.
const TRANSIT_RESOLUTION: f64 = 0.02;
/// Share of the joint velocity, acceleration and jerk limits a straight line may use; a
/// line that would use more is slowed down ([`ArmCell::line_trajectory`]).
const LINE_LIMIT_SHARE: f64 = 0.7;
/// Stretches of a line's timing tried before it is run as it is (and the reflex, if any,
/// reported).
const LINE_RETIMES: usize = 3;
/// The wrist's q7 values the IK is also seeded at, for solutions that leave a turn of the
/// hand room in the wrist's range, rad.
const SPREAD_Q7: [f64; 5] = [-2.4, -1.2, 0.0, 1.2, 2.4];
/// IK solutions a transit's goal is chosen from.
const TRANSIT_IK_SOLUTIONS: usize = 8;
/// Extension rounds of a transit's RRT-Connect search.
const TRANSIT_PLAN_ITERATIONS: usize = 5_000;

impl ArmCell {
    pub fn new(scene: &SceneInstance) -> Result<Self, EnvError> {
        let world = SimWorld::new(scene, SimConfig::default())?;
        let collision =
            CollisionWorld::from_scene(scene, world.panda(), &CollisionOptions::default())
                .map_err(|e| EnvError::Scene {
                    scenario: scene.scenario.clone(),
                    message: e.to_string(),
                })?;
        Ok(Self {
            world,
            collision,
            held_shape: None,
        })
    }

    /// The collision scene with the objects where the simulator has them now and the
    /// fingers as open as they are.
    fn sync_collision(&mut self) -> Result<(), ExecutionFailure> {
        let held = self.collision.held().map(|h| h.name.clone());
        for o in &self.world.scene().objects {
            if held.as_deref() == Some(o.name.as_str()) {
                continue;
            }
            if let Ok(pose) = self.world.body_pose(&o.name) {
                self.collision
                    .set_obstacle_pose(&o.name, pose)
                    .map_err(|e| e.to_string())?;
            }
        }
        self.collision
            .set_finger(0.5 * self.world.gripper_width())
            .map_err(|e| e.to_string())
    }

    /// The collision scene's contacts at `q`, listed for a failure's message.
    fn contacts(&self, q: &JointVector) -> String {
        self.collision
            .contacts(q)
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The transit's joint-space waypoints to `goal`: the straight segment when it is free,
    /// else a path around the tables and objects where they are now (RRT-Connect, shortcut;
    /// seeded and iteration-bounded, so the same scene gives the same path). Refused when
    /// none is found: transits are not the skill's motion, and knocking the object on the
    /// way would fake the skill's effect.
    fn transit_path(&mut self, goal: &JointVector) -> Result<Vec<JointVector>, ExecutionFailure> {
        self.sync_collision()?;
        let start = self.world.arm().q;
        if self
            .collision
            .segment_free(&start, goal, TRANSIT_RESOLUTION)
        {
            return Ok(vec![start, *goal]);
        }
        let options = RrtOptions {
            max_iterations: TRANSIT_PLAN_ITERATIONS,
            max_time: None,
            edge_resolution: TRANSIT_RESOLUTION,
            ..RrtOptions::default()
        };
        rrt_connect(&self.collision, &start, goal, &options)
            .map(|path| path.waypoints)
            .map_err(|e| {
                // Only to say why: where the straight segment first collides.
                let blocked = segment_samples(&start, goal, TRANSIT_RESOLUTION)
                    .find(|q| !self.collision.is_free(q))
                    .unwrap_or(start);
                format!(
                    "transit: the straight segment collides ({}) and no way around: {e}",
                    self.contacts(&blocked)
                )
            })
    }

    fn dt(&self) -> f64 {
        self.world.config().dt
    }

    fn step(&mut self) -> Result<(), ExecutionFailure> {
        self.world.step();
        match self.world.arm().fault {
            Some(f) => Err(format!("reflex: {f}")),
            None => Ok(()),
        }
    }

    fn command(&mut self, q: JointVector) -> Result<(), ExecutionFailure> {
        self.world
            .command_arm(ArmCommand::Position(q))
            .map_err(|e| e.to_string())?;
        self.step()
    }

    /// Joint-space transit to `goal` ([`Self::transit_path`]): a minimum-jerk motion along
    /// each segment, at rest at every waypoint.
    pub fn move_joints(&mut self, goal: JointVector) -> Result<(), ExecutionFailure> {
        let path = self.transit_path(&goal)?;
        let dt = self.dt();
        for segment in path.windows(2) {
            let motion = MinimumJerkMotion::new(
                self.world.arm().q,
                segment[1],
                self.world.arm().limits(),
                TRANSIT_SCALE,
            );
            let steps = (motion.duration / dt).ceil() as u64;
            for k in 1..=steps {
                self.command(motion.position(k as f64 * dt))?;
            }
        }
        Ok(())
    }

    /// Checks the motions that follow with `body` carried by the hand, `tcp_to_body` from
    /// the TCP (where it is now when `None`), instead of as an obstacle where it lies: a
    /// transit that carries it, or the configuration it is to be carried to before it is
    /// picked up. [`Self::unhold`] ends it.
    pub fn hold(
        &mut self,
        body: &str,
        tcp_to_body: Option<Isometry3<f64>>,
    ) -> Result<(), ExecutionFailure> {
        self.sync_collision()?;
        let obstacle = self
            .collision
            .obstacle(body)
            .ok_or_else(|| format!("no obstacle `{body}` to hold"))?;
        let tcp_to_body = match tcp_to_body {
            Some(t) => t,
            None => self.world.tcp_pose().inverse() * obstacle.pose(),
        };
        let held = HeldObject::new(body, obstacle.shape().clone(), tcp_to_body);
        self.held_shape = Some(obstacle.shape().clone());
        self.collision.attach(held).map_err(|e| e.to_string())
    }

    /// Ends [`Self::hold`]: the body is an obstacle again, where the simulator has it now.
    pub fn unhold(&mut self) -> Result<(), ExecutionFailure> {
        let (Some(held), Some(shape)) = (self.collision.detach(), self.held_shape.take()) else {
            return Ok(());
        };
        let pose = self
            .world
            .body_pose(&held.name)
            .map_err(|e| e.to_string())?;
        self.collision
            .add_obstacle(held.name, shape, pose)
            .map_err(|e| e.to_string())
    }

    /// Of the IK solutions at `tcp` (nearest the current configuration first), the first
    /// clear of the tables and objects where they are now and accepted by `accept`.
    fn clear_ik(
        &mut self,
        tcp: &Isometry3<f64>,
        accept: impl Fn(&Self, &JointVector) -> Result<(), ExecutionFailure>,
    ) -> Result<JointVector, ExecutionFailure> {
        let base = self.world.scene().robot.base;
        let q = self.world.arm().q;
        let ik = |seed: JointVector, max_solutions| {
            let opts = IkOptions {
                seed: Some(seed),
                max_solutions,
                ..IkOptions::default()
            };
            self.world
                .panda()
                .inverse_kinematics(&(base.inverse() * tcp), &opts)
        };
        let mut solutions = ik(q, TRANSIT_IK_SOLUTIONS)
            .map_err(|e| format!("TCP pose at {} unreachable: {e}", xyz(tcp)))?;
        // The solver sweeps q7 outwards from the seed's, so the nearest solutions all turn
        // the wrist alike; a line that turns the hand far needs one from elsewhere in q7's
        // range: a few from seeds across it, tried after the nearest.
        for q7 in SPREAD_Q7 {
            let mut seed = q;
            seed[6] = q7;
            solutions.extend(ik(seed, 2).unwrap_or_default());
        }
        self.sync_collision()?;
        let clear: Vec<JointVector> = solutions
            .iter()
            .filter(|q| self.collision.is_free(q))
            .copied()
            .collect();
        if clear.is_empty() {
            return Err(format!(
                "TCP pose at {}: all {} IK solutions collide ({})",
                xyz(tcp),
                solutions.len(),
                self.contacts(&solutions[0])
            ));
        }
        let mut first_refusal = None;
        for q in &clear {
            match accept(self, q) {
                Ok(()) => return Ok(*q),
                Err(e) => {
                    first_refusal.get_or_insert(e);
                }
            }
        }
        Err(format!(
            "TCP pose at {}: none of the {} IK solutions clear of the scene starts a line that \
             keeps inside the joint ranges (the nearest: {})",
            xyz(tcp),
            clear.len(),
            first_refusal.unwrap_or_default()
        ))
    }

    /// The configuration to reach `start` in, for the straight lines that follow (each to
    /// its end, timed by its profile, from where the last one ended): the first IK solution
    /// clear of the scene from which they all keep inside the joint ranges (the nearest one
    /// may sit where a line runs a joint into its limit).
    pub fn line_start(
        &mut self,
        start: &Isometry3<f64>,
        lines: &[(Isometry3<f64>, &LineProfile)],
    ) -> Result<JointVector, ExecutionFailure> {
        self.clear_ik(start, |cell, q| {
            let mut at = *q;
            for (k, (end, profile)) in lines.iter().enumerate() {
                let path = cell
                    .line_trajectory(at, end, profile)
                    .map_err(|e| format!("line {} of {}: {e}", k + 1, lines.len()))?;
                at = path.last().copied().unwrap_or(at);
            }
            Ok(())
        })
    }

    /// Back to the scene's home configuration.
    pub fn go_home(&mut self) -> Result<(), ExecutionFailure> {
        self.move_joints(self.world.scene().robot.home)
    }

    /// The joint trajectory, one configuration per cycle, that carries the TCP from its pose
    /// at `q0` along the straight line to `target` ([`Self::tracked_line`]), timed by
    /// `profile` or, where that would drive a joint past [`LINE_LIMIT_SHARE`] of its
    /// velocity, acceleration or jerk limit (near a singularity a slow TCP can need fast
    /// joints), by the same profile stretched until it does not. Refused where it would leave
    /// a joint's range.
    fn line_trajectory(
        &self,
        q0: JointVector,
        target: &Isometry3<f64>,
        profile: &LineProfile,
    ) -> Result<Vec<JointVector>, ExecutionFailure> {
        let mut profile = *profile;
        let mut path = self.tracked_line(q0, target, &profile)?;
        for _ in 0..LINE_RETIMES {
            let excess = self.limit_excess(q0, &path);
            if excess <= 1.0 {
                break;
            }
            profile = profile.stretched(excess * 1.05);
            path = self.tracked_line(q0, target, &profile)?;
        }
        Ok(path)
    }

    /// How many times over [`LINE_LIMIT_SHARE`] of the joint limits `path` (one
    /// configuration a cycle after `q0`, from rest to rest) drives its joints, as the time
    /// stretch that brings it within: velocity scales with it, acceleration with its square,
    /// jerk with its cube.
    fn limit_excess(&self, q0: JointVector, path: &[JointVector]) -> f64 {
        let limits = self.world.arm().limits();
        let dt = self.dt();
        let mut excess: f64 = 0.0;
        let (mut q1, mut v1, mut a1) = (q0, [0.0; 7], [0.0; 7]);
        // Held at the end for three cycles: the motion comes to rest there.
        let last = path.last().copied().unwrap_or(q0);
        for q in path.iter().copied().chain(std::iter::repeat_n(last, 3)) {
            let mut v = [0.0; 7];
            let mut a = [0.0; 7];
            for i in 0..7 {
                v[i] = (q[i] - q1[i]) / dt;
                a[i] = (v[i] - v1[i]) / dt;
                let j = (a[i] - a1[i]) / dt;
                let share = LINE_LIMIT_SHARE;
                excess = excess
                    .max(v[i].abs() / (share * limits.velocity[i]))
                    .max((a[i].abs() / (share * limits.acceleration[i])).sqrt())
                    .max((j.abs() / (share * limits.jerk[i])).cbrt());
            }
            (q1, v1, a1) = (q, v, a);
        }
        excess
    }

    /// The joint trajectory, one configuration per cycle, that carries the TCP from its pose
    /// at `q0` along the straight line (position lerp, orientation slerp) to `target`
    /// (world frame), timed by `profile`: damped least squares, three Gauss-Newton
    /// iterations a cycle from the last cycle's configuration. Refused where it would leave
    /// a joint's range.
    fn tracked_line(
        &self,
        q0: JointVector,
        target: &Isometry3<f64>,
        profile: &LineProfile,
    ) -> Result<Vec<JointVector>, ExecutionFailure> {
        let panda = self.world.panda();
        let base = self.world.scene().robot.base;
        let start = base * panda.tcp_pose(&q0);
        let base_inv = base.inverse();
        let dt = self.dt();
        let limits = self.world.arm().limits();
        let mut q = q0;
        let mut out = Vec::new();
        for k in 1..=profile.cycles(dt) {
            let s = profile.progress(k as f64 * dt);
            let p = start.translation.vector.lerp(&target.translation.vector, s);
            let r = start.rotation.slerp(&target.rotation, s);
            let want = base_inv * Isometry3::from_parts(Translation3::from(p), r);
            for _ in 0..3 {
                let now = panda.tcp_pose(&q);
                let dp = want.translation.vector - now.translation.vector;
                let dr = (want.rotation * now.rotation.inverse()).scaled_axis();
                let err = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
                let j = panda.jacobian(&q);
                let jjt = j * j.transpose() + Matrix6::identity() * 1e-6;
                let Some(inv) = jjt.try_inverse() else {
                    return Err("singular Jacobian on the line".into());
                };
                let dq = j.transpose() * inv * err;
                for (qi, d) in q.iter_mut().zip(dq.iter()) {
                    *qi += d;
                }
            }
            if let Some((joint, value)) = limits.first_violation(&q) {
                return Err(format!(
                    "line leaves joint {} range at {value:.3} rad (TCP target {})",
                    joint + 1,
                    xyz(target)
                ));
            }
            out.push(q);
        }
        Ok(out)
    }

    /// The TCP along the straight line from where it is to `target`, timed by `profile`
    /// ([`Self::line_trajectory`], planned whole before the arm moves).
    pub fn line(
        &mut self,
        target: &Isometry3<f64>,
        profile: &LineProfile,
    ) -> Result<(), ExecutionFailure> {
        for q in self.line_trajectory(self.world.arm().q, target, profile)? {
            self.command(q)?;
        }
        Ok(())
    }

    /// A straight TCP line by `offset` (world frame), orientation kept, in `duration` s.
    pub fn shift(&mut self, offset: Vector3<f64>, speed: f64, ramp: f64) -> Result<(), String> {
        let now = self.world.tcp_pose();
        let target = Isometry3::from_parts(
            Translation3::from(now.translation.vector + offset),
            now.rotation,
        );
        self.line(&target, &LineProfile::new(&[(offset.norm(), speed)], ramp))
    }

    /// Opens or closes the fingers to `width` without grasping, waiting until they get there.
    pub fn move_fingers(&mut self, width: f64) -> Result<(), ExecutionFailure> {
        self.world
            .command_gripper(GripperCommand::Move {
                width,
                speed: FINGER_SPEED,
            })
            .map_err(|e| e.to_string())?;
        let cycles = (FINGER_TIMEOUT / self.dt()) as u64;
        for _ in 0..cycles {
            if (self.world.gripper_width() - width).abs() < 1e-6 {
                return Ok(());
            }
            self.step()?;
        }
        Err(format!(
            "fingers stuck at {:.4} m on their way to {width} m",
            self.world.gripper_width()
        ))
    }

    /// Closes on what is between the fingers; succeeds once `body` is held.
    pub fn grasp(&mut self, body: &str) -> Result<(), ExecutionFailure> {
        self.world
            .command_gripper(GripperCommand::Grasp {
                width: 0.0,
                speed: FINGER_SPEED,
                force: 20.0,
            })
            .map_err(|e| e.to_string())?;
        let cycles = (FINGER_TIMEOUT / self.dt()) as u64;
        for _ in 0..cycles {
            self.step()?;
            match self.world.grasp_outcome() {
                Some(GraspOutcome::Holding { body: held, .. }) if held == body => return Ok(()),
                Some(GraspOutcome::Closing) | None => {}
                other => return Err(format!("grasp of `{body}` failed: {other:?}")),
            }
        }
        Err(format!(
            "grasp of `{body}` did not close in {FINGER_TIMEOUT} s"
        ))
    }
}

/// A pose's position as `[x, y, z]` in mm precision.
fn xyz(pose: &Isometry3<f64>) -> String {
    let p = pose.translation.vector;
    format!("[{:.3}, {:.3}, {:.3}]", p.x, p.y, p.z)
}
