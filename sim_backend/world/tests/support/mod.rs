//! Scripted arm motions for the simulator tests: joint-space minimum-jerk moves and straight
//! Cartesian lines tracked by damped least squares each cycle.

#![allow(dead_code)]

use std::f64::consts::PI;
use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector6};
use orl_robot_model::{IkOptions, JointVector};
use orl_scenario::{Scenario, SceneInstance};
use orl_sim_world::{ArmCommand, GripperCommand, MinimumJerkMotion, SimConfig, SimWorld};

pub fn scene(name: &str) -> SceneInstance {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"));
    Scenario::load(path)
        .unwrap_or_else(|e| panic!("{e}"))
        .nominal()
}

pub fn world(name: &str) -> SimWorld {
    SimWorld::new(&scene(name), SimConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// A TCP pose at (x, y, z) with the hand pointing straight down.
pub fn down(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(PI, 0.0, 0.0),
    )
}

pub fn ik(world: &SimWorld, target: &Isometry3<f64>) -> JointVector {
    let opts = IkOptions {
        seed: Some(world.arm().q),
        ..IkOptions::default()
    };
    let base = world.scene().robot.base;
    world
        .panda()
        .inverse_kinematics(&(base.inverse() * target), &opts)
        .unwrap_or_else(|e| panic!("IK of {target}: {e}"))[0]
}

/// Joint-space minimum-jerk move to `goal` at half the limits, then holds still.
pub fn move_joints(world: &mut SimWorld, goal: JointVector) {
    let motion = MinimumJerkMotion::new(world.arm().q, goal, world.arm().limits(), 0.5);
    let steps = (motion.duration / world.config().dt).ceil() as u64;
    for k in 1..=steps {
        world
            .command_arm(ArmCommand::Position(
                motion.position(k as f64 * world.config().dt),
            ))
            .unwrap();
        world.step();
        assert!(world.arm().fault.is_none(), "{:?}", world.arm().fault);
    }
}

/// Moves the TCP to `target` through free space (joint-space move).
pub fn move_tcp(world: &mut SimWorld, target: &Isometry3<f64>) {
    let q = ik(world, target);
    move_joints(world, q);
}

/// Moves the TCP along a straight line to `target` in `duration` s (minimum-jerk timing),
/// tracking it each cycle by damped least squares from the current configuration.
pub fn line_tcp(world: &mut SimWorld, target: &Isometry3<f64>, duration: f64) {
    let start = world.tcp_pose();
    let base = world.scene().robot.base;
    let dt = world.config().dt;
    let steps = (duration / dt).ceil() as u64;
    for k in 1..=steps {
        let s = (k as f64 / steps as f64).clamp(0.0, 1.0);
        let blend = s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
        let p = start
            .translation
            .vector
            .lerp(&target.translation.vector, blend);
        let r = start.rotation.slerp(&target.rotation, blend);
        let want = base.inverse() * Isometry3::from_parts(Translation3::from(p), r);
        let mut q = world.arm().q;
        for _ in 0..3 {
            let now = world.panda().tcp_pose(&q);
            let dp = want.translation.vector - now.translation.vector;
            let dr = (want.rotation * now.rotation.inverse()).scaled_axis();
            let err = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
            let j = world.panda().jacobian(&q);
            let jjt = j * j.transpose() + nalgebra::Matrix6::identity() * 1e-6;
            let dq = j.transpose() * jjt.try_inverse().expect("damped") * err;
            for i in 0..7 {
                q[i] += dq[i];
            }
        }
        world.command_arm(ArmCommand::Position(q)).unwrap();
        world.step();
        assert!(world.arm().fault.is_none(), "{:?}", world.arm().fault);
    }
}

pub fn settle(world: &mut SimWorld, seconds: f64) {
    let n = (seconds / world.config().dt).round() as u64;
    world.step_n(n);
}

/// pick-place's cup (a 4 x 4 x 6 cm box at (0.55, 0.1) on the low table) grasped from above:
/// the hand opened, brought over the cup and down around it, closed, and left to settle.
pub fn grasp_cup(w: &mut SimWorld) {
    grasp_cup_from(w, 0.0);
}

/// [`grasp_cup`] with the hand `dy` (m, along +y) off the cup's centre line.
pub fn grasp_cup_from(w: &mut SimWorld, dy: f64) {
    w.command_gripper(GripperCommand::Move {
        width: 0.08,
        speed: 0.2,
    })
    .unwrap();
    move_tcp(w, &down(0.55, 0.1 + dy, 0.32));
    line_tcp(w, &down(0.55, 0.1 + dy, 0.185), 1.0);
    w.command_gripper(GripperCommand::Grasp {
        width: 0.0,
        speed: 0.1,
        force: 20.0,
    })
    .unwrap();
    settle(w, 0.6);
}
