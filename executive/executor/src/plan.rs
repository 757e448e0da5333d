//! A [`orl_messages::Plan`] checked against the limits and the measured state, and timed: every
//! refusal happens here, before the first command.

use orl_messages::{GripperAction, GripperCommand, Plan, PlanOutcome};
use orl_robot_model::limits::{DOF, GripperLimits};

use crate::trajectory::{JointTrajectory, TrajectoryConfig, TrajectoryError, parameterise};

/// What a plan must satisfy besides the trajectory limits.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanConfig {
    pub trajectory: TrajectoryConfig,
    /// Largest distance (rad, any joint) of the first waypoint of the first action from the
    /// measured position, and of each action's first waypoint from the previous action's last.
    pub start_tolerance: f64,
    /// Most waypoints in one action's path.
    pub max_waypoints: usize,
    /// Grasp tolerance on the opening, m, both ways (libfranka's epsilons).
    pub grasp_epsilon: f64,
    pub gripper: GripperLimits,
}

impl Default for PlanConfig {
    fn default() -> Self {
        Self {
            trajectory: TrajectoryConfig::default(),
            start_tolerance: 0.01,
            max_waypoints: orl_messages::plan::PLAN_MAX_WAYPOINTS,
            grasp_epsilon: 0.01,
            gripper: GripperLimits::franka_hand(),
        }
    }
}

/// Why a plan was refused. Action and waypoint indices count from 0, joints from 1.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("plan {sequence} is not solved (outcome {outcome:?})")]
    NotSolved { sequence: u64, outcome: PlanOutcome },
    #[error("plan {sequence} has no actions")]
    NoActions { sequence: u64 },
    #[error("action {action} ({name}) has an empty path")]
    EmptyPath { action: usize, name: String },
    #[error("action {action} ({name}) has {count} waypoints, more than the {max} allowed")]
    TooManyWaypoints {
        action: usize,
        name: String,
        count: usize,
        max: usize,
    },
    #[error(
        "action {action} ({name}) waypoint {waypoint} joint {} = {value:.6} is {distance:.4} rad \
         from {from} {reference:.6} (tolerance {tolerance} rad)",
        joint + 1
    )]
    FarFromStart {
        action: usize,
        name: String,
        waypoint: usize,
        joint: usize,
        value: f64,
        /// "the measured position" or "the end of the previous action".
        from: &'static str,
        reference: f64,
        distance: f64,
        tolerance: f64,
    },
    #[error("action {action} ({name}): {source}")]
    Path {
        action: usize,
        name: String,
        source: TrajectoryError,
    },
    #[error("action {action} ({name}) gripper {field} = {value} is outside [{min}, {max}]")]
    Gripper {
        action: usize,
        name: String,
        field: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("trajectory config: {0}")]
    Config(TrajectoryError),
}

/// One action ready to run.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedAction {
    pub name: String,
    pub trajectory: JointTrajectory,
    /// Issued once the path is done (`Hold` for none).
    pub gripper: GripperCommand,
    /// For an action that ends in a grasp: if the grasp holds nothing, the hand command that
    /// opens the hand again as the approach was planned (the last opening commanded before
    /// it, else the hand's full opening) and the approach reversed, back to where it began.
    /// Prepared here so that the loop allocates nothing when it backs out.
    pub back_out: Option<(GripperCommand, JointTrajectory)>,
}

/// A whole plan ready to run: every trajectory computed, every limit checked.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedPlan {
    pub sequence: u64,
    pub actions: Vec<PreparedAction>,
    pub grasp_epsilon: f64,
}

impl PreparedPlan {
    /// Where the first action starts (the measured position it was prepared from).
    pub fn start(&self) -> Option<[f64; DOF]> {
        self.actions.first().map(|a| a.trajectory.start)
    }

    /// Total motion time, s.
    pub fn duration_s(&self) -> f64 {
        self.actions.iter().map(|a| a.trajectory.duration_s()).sum()
    }
}

fn check_gripper(
    action: usize,
    name: &str,
    g: &GripperCommand,
    limits: &GripperLimits,
) -> Result<(), PlanError> {
    let bad = |field, value, min, max| PlanError::Gripper {
        action,
        name: name.to_owned(),
        field,
        value,
        min,
        max,
    };
    if g.action == GripperAction::Hold {
        return Ok(());
    }
    let (wmin, wmax) = (2.0 * limits.finger_min, 2.0 * limits.finger_max);
    if !(g.width >= wmin && g.width <= wmax) {
        return Err(bad("width", g.width, wmin, wmax));
    }
    if !(g.speed > 0.0 && g.speed <= limits.speed) {
        return Err(bad("speed", g.speed, 0.0, limits.speed));
    }
    if g.action == GripperAction::Grasp && !(g.force > 0.0 && g.force <= limits.force) {
        return Err(bad("force", g.force, 0.0, limits.force));
    }
    Ok(())
}

/// The first joint of `q` further than `tolerance` from `reference`.
fn far_joint(q: &[f64; DOF], reference: &[f64; DOF], tolerance: f64) -> Option<usize> {
    (0..DOF).find(|&j| crate::executor::beyond(q[j] - reference[j], tolerance))
}

/// Validates `plan` against the arm measured at `measured` and times every action; the
/// first action starts at `measured`, each next one where the previous ended.
pub fn prepare(
    plan: &Plan,
    measured: &[f64; DOF],
    config: &PlanConfig,
) -> Result<PreparedPlan, PlanError> {
    config.trajectory.validate().map_err(PlanError::Config)?;
    // A survey's camera motion runs as any plan's motion does.
    if !matches!(plan.outcome, PlanOutcome::Solved | PlanOutcome::Survey) {
        return Err(PlanError::NotSolved {
            sequence: plan.sequence,
            outcome: plan.outcome,
        });
    }
    if plan.actions().is_empty() {
        return Err(PlanError::NoActions {
            sequence: plan.sequence,
        });
    }
    // Cheap checks of every action first, so no trajectory is timed for a plan refused later.
    let mut previous_end = *measured;
    for (index, action) in plan.actions().iter().enumerate() {
        let name = action.name.as_str().to_owned();
        let path = plan.path(index);
        let declared = action.waypoint_range().len();
        if declared > config.max_waypoints {
            return Err(PlanError::TooManyWaypoints {
                action: index,
                name,
                count: declared,
                max: config.max_waypoints,
            });
        }
        if path.is_empty() {
            return Err(PlanError::EmptyPath {
                action: index,
                name,
            });
        }
        crate::trajectory::check_waypoints(path, &config.trajectory.limits).map_err(|source| {
            PlanError::Path {
                action: index,
                name: name.clone(),
                source,
            }
        })?;
        if let Some(joint) = far_joint(&path[0], &previous_end, config.start_tolerance) {
            let d = (0..DOF)
                .map(|j| (path[0][j] - previous_end[j]).abs())
                .fold(0.0, f64::max);
            return Err(PlanError::FarFromStart {
                action: index,
                name,
                waypoint: 0,
                joint,
                value: path[0][joint],
                from: if index == 0 {
                    "the measured position"
                } else {
                    "the end of the previous action"
                },
                reference: previous_end[joint],
                distance: d,
                tolerance: config.start_tolerance,
            });
        }
        check_gripper(index, &name, &action.gripper, &config.gripper)?;
        previous_end = path[path.len() - 1];
    }
    let mut start = *measured;
    let mut actions = Vec::with_capacity(plan.actions().len());
    // The opening the hand was last commanded to, before the action being prepared.
    let mut opening = GripperCommand {
        action: GripperAction::Move,
        width: 2.0 * config.gripper.finger_max,
        speed: config.gripper.speed,
        force: 0.0,
    };
    for (index, action) in plan.actions().iter().enumerate() {
        let name = action.name.as_str().to_owned();
        let trajectory =
            parameterise(&start, plan.path(index), &config.trajectory).map_err(|source| {
                PlanError::Path {
                    action: index,
                    name: name.clone(),
                    source,
                }
            })?;
        let trajectory = match action.min_duration_s {
            d if d.is_finite() && d > trajectory.duration_s() => {
                if d > config.trajectory.max_duration_s {
                    return Err(PlanError::Path {
                        action: index,
                        name,
                        source: TrajectoryError::TooLong {
                            duration_s: d,
                            limit_s: config.trajectory.max_duration_s,
                        },
                    });
                }
                trajectory.stretched(d)
            }
            _ => trajectory,
        };
        start = trajectory.end();
        let back_out = (action.gripper.action == GripperAction::Grasp)
            .then(|| (opening, trajectory.reversed()));
        if action.gripper.action == GripperAction::Move {
            opening = action.gripper;
        }
        actions.push(PreparedAction {
            name,
            trajectory,
            gripper: action.gripper,
            back_out,
        });
    }
    Ok(PreparedPlan {
        sequence: plan.sequence,
        actions,
        grasp_epsilon: config.grasp_epsilon,
    })
}
