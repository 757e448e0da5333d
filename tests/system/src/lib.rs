//! Tests that join crates: plans from the planner replayed in the simulator. This crate
//! holds the replay harness; the tests themselves are in `tests/`.
//!
//! The replay follows each joint path kinematically (every segment a rest-to-rest
//! minimum-jerk motion within the Panda's limits), closes and opens the simulated hand where
//! the plan says, and records every contact between the robot and anything it should not
//! touch. It is a test harness, not the executive (which time-parameterises with ruckig).

use orl_domain::plan::{HandAction, Motion, Plan};
use orl_robot_model::JointVector;
use orl_sim_world::{ArmCommand, GraspOutcome, GripperCommand, MinimumJerkMotion, SimWorld};

/// What went wrong or was seen during a replay.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayReport {
    /// (step, robot body, other body) of every contact the plan should not make.
    pub collisions: Vec<(usize, String, String)>,
    /// Problems that stopped the replay or broke an action's promise.
    pub failures: Vec<String>,
    /// Simulated seconds.
    pub duration: f64,
}

/// A robot body this close to something it should not touch counts as a collision, m.
const TOUCH: f64 = 0.0005;

/// Share of the joint limits the replay moves at.
const SPEED: f64 = 0.5;

fn follow(
    world: &mut SimWorld,
    path: &[JointVector],
    step: usize,
    allowed: &[&str],
    report: &mut ReplayReport,
) -> bool {
    let limits = world.arm().limits().clone();
    let dt = world.config().dt;
    for pair in path.windows(2) {
        let motion = MinimumJerkMotion::new(pair[0], pair[1], &limits, SPEED);
        let n = (motion.duration / dt).ceil() as u64;
        for k in 1..=n {
            if let Err(e) = world.command_arm(ArmCommand::Position(motion.position(k as f64 * dt)))
            {
                report.failures.push(format!("step {step}: {e}"));
                return false;
            }
            world.step();
            if let Some(fault) = world.arm().fault {
                report.failures.push(format!("step {step}: reflex {fault}"));
                return false;
            }
            for (robot, other, _) in world.robot_contacts(TOUCH) {
                if !allowed.contains(&other.as_str())
                    && !report
                        .collisions
                        .iter()
                        .any(|c| c.1 == robot && c.2 == other)
                {
                    report.collisions.push((step, robot, other));
                }
            }
        }
    }
    true
}

/// Replays `plan` in `world` from its current state.
pub fn replay(plan: &Plan, world: &mut SimWorld) -> ReplayReport {
    let mut report = ReplayReport::default();
    let start = world.time();
    world
        .command_gripper(GripperCommand::Move {
            width: 0.08,
            speed: 0.2,
        })
        .expect("full opening is valid");
    world.step_n(300);
    for (i, step) in plan.steps.iter().enumerate() {
        let held = world.held_body().map(str::to_string);
        let object = step.object.clone();
        let mut allowed: Vec<&str> = Vec::new();
        if let Some(o) = held.as_deref().or(object.as_deref()) {
            allowed.push(o);
        }
        match &step.motion {
            Motion::Path { path } => {
                if !follow(world, path, i, &allowed, &mut report) {
                    break;
                }
            }
            Motion::Approach { path, hand } => {
                if !follow(world, path, i, &allowed, &mut report) {
                    break;
                }
                match *hand {
                    HandAction::Grasp { width } => {
                        let target = (width - 0.01).max(0.0);
                        world
                            .command_gripper(GripperCommand::Grasp {
                                width: target,
                                speed: 0.1,
                                force: 20.0,
                            })
                            .expect("grasp width within the hand");
                        world.step_n(800);
                        match world.grasp_outcome() {
                            Some(GraspOutcome::Holding { body, .. })
                                if Some(body) == object.as_ref() => {}
                            other => report
                                .failures
                                .push(format!("step {i}: grasp of {object:?} gave {other:?}")),
                        }
                    }
                    HandAction::Release { width } => {
                        world
                            .command_gripper(GripperCommand::Move { width, speed: 0.2 })
                            .expect("release width within the hand");
                        world.step_n(400);
                    }
                }
                let back: Vec<JointVector> = path.iter().rev().copied().collect();
                if !follow(world, &back, i, &allowed, &mut report) {
                    break;
                }
            }
            // A kinematic replay has no skill runner: the replay stops there, a failure.
            Motion::Skill(call) => {
                report.failures.push(format!(
                    "step {i}: skill {} is not replayed kinematically",
                    call.skill
                ));
                break;
            }
            Motion::Observe => {}
        }
    }
    // Let everything settle before the goal is judged.
    world.step_n(1000);
    report.duration = world.time() - start;
    report
}
