//! Straight-line TCP motions (approach, retreat, lift): the TCP moves along a line with its
//! orientation fixed, tracked by IK seeded with the previous configuration.
//!
//! The analytic IK tries the seed's q7 first and returns the branch nearest to the seed, so
//! consecutive waypoints stay on one branch; a jump larger than the continuity limit (a
//! branch switch, or a pass near a singularity) ends the motion with an error rather than
//! letting the arm swing between two close TCP poses.

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, Vector3, Vector6};
use orl_robot_model::{IkError, IkOptions, JointVector};
use serde::{Deserialize, Serialize};

use crate::collision_world::{CollisionWorld, Contact, list_contacts};
use crate::joint_path::{JointPath, max_joint_difference, segment_samples};

/// The frame a Cartesian displacement is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LineFrame {
    /// The world frame of the scene.
    World,
    /// The TCP frame at the start (its z axis is the approach axis).
    Tcp,
}

/// Largest turn of the TCP between a [`pose_line`]'s waypoints, rad: 0.05 rad moves a point
/// 0.15 m from the TCP by 7.5 mm, about the line's own step.
pub const TURN_STEP: f64 = 0.05;

/// Options of [`cartesian_line`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CartesianOptions {
    /// TCP distance between IK waypoints, m.
    pub step: f64,
    /// Largest single-joint change allowed between consecutive waypoints, rad.
    pub max_joint_jump: f64,
    /// Largest single-joint step between collision-checked samples, rad.
    pub edge_resolution: f64,
    /// Check collisions (off: kinematics only).
    pub check_collisions: bool,
    /// Largest TCP position error of each IK waypoint, m.
    pub position_tolerance: f64,
    /// Largest TCP orientation error of each IK waypoint, rad.
    pub orientation_tolerance: f64,
}

impl Default for CartesianOptions {
    fn default() -> Self {
        Self {
            step: 0.005,
            max_joint_jump: 0.1,
            edge_resolution: 0.02,
            check_collisions: true,
            position_tolerance: 1e-5,
            orientation_tolerance: 1e-4,
        }
    }
}

/// Why a straight TCP motion failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CartesianError {
    /// An option or argument is out of its domain.
    #[error("invalid Cartesian option `{field}` = {value}: {reason}")]
    InvalidOption {
        /// Name of the option or argument.
        field: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// The start configuration breaks the joint limits.
    #[error("start configuration outside the joint limits (joint {joint} = {value} rad)")]
    StartOutOfLimits {
        /// Joint number, 1..7.
        joint: usize,
        /// Its value.
        value: f64,
    },
    /// The start configuration collides.
    #[error("start configuration in collision: {}", list_contacts(.contacts))]
    StartInCollision {
        /// The bodies in contact.
        contacts: Vec<Contact>,
    },
    /// IK found no configuration for a waypoint.
    #[error("waypoint {waypoint} of {waypoints} (TCP at {position:?}) unreachable: {source}")]
    Unreachable {
        /// Index of the waypoint, 1-based.
        waypoint: usize,
        /// Number of waypoints after the start.
        waypoints: usize,
        /// Target TCP position, world frame.
        position: Point3<f64>,
        /// What IK said.
        source: IkError,
    },
    /// Consecutive waypoints are too far apart in joint space.
    #[error("waypoint {waypoint}: joint {joint} jumps {jump:.3} rad (limit {limit} rad)")]
    Discontinuity {
        /// Index of the waypoint, 1-based.
        waypoint: usize,
        /// Joint number, 1..7.
        joint: usize,
        /// Its change, rad.
        jump: f64,
        /// The limit, rad.
        limit: f64,
    },
    /// A configuration along the line collides.
    #[error("collision before waypoint {waypoint}: {}", list_contacts(.contacts))]
    Collision {
        /// Index of the waypoint, 1-based, whose segment collides.
        waypoint: usize,
        /// The bodies in contact.
        contacts: Vec<Contact>,
    },
}

fn positive(field: &'static str, value: f64) -> Result<(), CartesianError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(CartesianError::InvalidOption {
            field,
            value: value.to_string(),
            reason: "must be finite and > 0",
        })
    }
}

/// Joint path that moves the TCP from its pose at `start` by `displacement` (in `frame`) in
/// a straight line with fixed orientation. Waypoints are at most `opts.step` apart on the
/// line; every waypoint but the start is an IK solution, and the path ends on the line's
/// end.
pub fn cartesian_line(
    world: &CollisionWorld,
    start: &JointVector,
    displacement: &Vector3<f64>,
    frame: LineFrame,
    opts: &CartesianOptions,
) -> Result<JointPath, CartesianError> {
    if !displacement.iter().all(|x| x.is_finite()) {
        return Err(CartesianError::InvalidOption {
            field: "displacement",
            value: format!("{displacement:?}"),
            reason: "must be finite",
        });
    }
    let base = *world.base();
    let tcp_start = world.panda().tcp_pose(start);
    let shift = match frame {
        LineFrame::World => base.inverse_transform_vector(displacement),
        LineFrame::Tcp => tcp_start.rotation * displacement,
    };
    let target = Isometry3::from_parts(
        Translation3::from(tcp_start.translation.vector + shift),
        tcp_start.rotation,
    );
    pose_line(world, start, &(base * target), opts)
}

/// Joint path that moves the TCP from its pose at `start` to `target` (world frame): the
/// position along the straight line, the orientation turned uniformly (slerp) on the way,
/// as a tool held in the hand is turned about the TCP. Waypoints are at most `opts.step`
/// apart on the line and [`TURN_STEP`] in the turn; every waypoint but the start is an IK
/// solution, and the path ends at `target`.
pub fn pose_line(
    world: &CollisionWorld,
    start: &JointVector,
    target: &Isometry3<f64>,
    opts: &CartesianOptions,
) -> Result<JointPath, CartesianError> {
    positive("step", opts.step)?;
    positive("max_joint_jump", opts.max_joint_jump)?;
    positive("edge_resolution", opts.edge_resolution)?;
    positive("position_tolerance", opts.position_tolerance)?;
    positive("orientation_tolerance", opts.orientation_tolerance)?;
    let finite = target.translation.vector.iter().all(|x| x.is_finite())
        && target.rotation.coords.iter().all(|x| x.is_finite());
    if !finite {
        return Err(CartesianError::InvalidOption {
            field: "target",
            value: format!("{target:?}"),
            reason: "must be finite",
        });
    }
    let limits = &world.panda().limits().joints;
    if let Some((joint, value)) = limits.first_violation(start) {
        return Err(CartesianError::StartOutOfLimits {
            joint: joint + 1,
            value,
        });
    }
    if opts.check_collisions && !world.is_free(start) {
        return Err(CartesianError::StartInCollision {
            contacts: world.contacts(start),
        });
    }
    // The line is written in the base frame, where IK works.
    let base = *world.base();
    let tcp_start = world.panda().tcp_pose(start);
    let tcp_end = base.inverse() * target;
    let shift = tcp_end.translation.vector - tcp_start.translation.vector;
    let turn = tcp_start.rotation.angle_to(&tcp_end.rotation);
    let waypoints = ((shift.norm() / opts.step).max(turn / TURN_STEP).ceil() as usize).max(1);
    let mut path = vec![*start];
    let mut previous = *start;
    for k in 1..=waypoints {
        let t = k as f64 / waypoints as f64;
        let target = Isometry3::from_parts(
            Translation3::from(tcp_start.translation.vector + shift * t),
            tcp_start.rotation.slerp(&tcp_end.rotation, t),
        );
        let unreachable = |source| CartesianError::Unreachable {
            waypoint: k,
            waypoints,
            position: base * Point3::from(target.translation.vector),
            source,
        };
        // A line that turns the hand is tracked from the previous configuration (damped
        // least squares): the analytic IK keeps the seed's q7, which a turn about the TCP
        // must change, and would jump between branches. A line that does not turn takes the
        // analytic IK seeded at the previous configuration, as before.
        let q = if turn > 1e-6 {
            track(world, &previous, &target, opts).map_err(unreachable)?
        } else {
            let ik = IkOptions {
                seed: Some(previous),
                max_solutions: 1,
                position_tolerance: opts.position_tolerance,
                orientation_tolerance: opts.orientation_tolerance,
                // A seeded DLS attempt rescues waypoints the analytic sweep misses; random
                // restarts would only find far branches that fail the continuity test anyway.
                max_restarts: 1,
                ..IkOptions::default()
            };
            world
                .panda()
                .inverse_kinematics(&target, &ik)
                .map_err(unreachable)?[0]
        };
        let jump = max_joint_difference(&q, &previous);
        if jump > opts.max_joint_jump {
            let joint = (0..q.len())
                .max_by(|&a, &b| {
                    (q[a] - previous[a])
                        .abs()
                        .total_cmp(&(q[b] - previous[b]).abs())
                })
                .unwrap_or(0);
            return Err(CartesianError::Discontinuity {
                waypoint: k,
                joint: joint + 1,
                jump,
                limit: opts.max_joint_jump,
            });
        }
        if opts.check_collisions
            && let Some(blocked) =
                segment_samples(&previous, &q, opts.edge_resolution).find(|s| !world.is_free(s))
        {
            return Err(CartesianError::Collision {
                waypoint: k,
                contacts: world.contacts(&blocked),
            });
        }
        path.push(q);
        previous = q;
    }
    Ok(JointPath::new(path))
}

/// Iterations of [`track`] for one waypoint.
const TRACK_ITERATIONS: usize = 50;

/// The configuration nearest `from` whose TCP is at `target` (base frame): damped least
/// squares from `from`, within the joint limits.
fn track(
    world: &CollisionWorld,
    from: &JointVector,
    target: &Isometry3<f64>,
    opts: &CartesianOptions,
) -> Result<JointVector, IkError> {
    let panda = world.panda();
    let limits = &panda.limits().joints;
    let mut q = *from;
    let (mut ep, mut eo) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..TRACK_ITERATIONS {
        let now = panda.tcp_pose(&q);
        let dp = target.translation.vector - now.translation.vector;
        let dr = (target.rotation * now.rotation.inverse()).scaled_axis();
        (ep, eo) = (dp.norm(), dr.norm());
        if ep <= opts.position_tolerance && eo <= opts.orientation_tolerance {
            return match limits.first_violation(&q) {
                None => Ok(q),
                Some(_) => Err(IkError::Unreachable {
                    position_error: ep,
                    orientation_error: eo,
                }),
            };
        }
        let err = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        let j = panda.jacobian(&q);
        let Some(inv) = (j * j.transpose() + Matrix6::identity() * 1e-6).try_inverse() else {
            break;
        };
        let dq = j.transpose() * inv * err;
        for (qi, d) in q.iter_mut().zip(dq.iter()) {
            *qi += d;
        }
    }
    Err(IkError::Unreachable {
        position_error: ep,
        orientation_error: eo,
    })
}

/// Joint path that ends at `goal` after the TCP has moved in a straight line by
/// `displacement` (in `frame`, the TCP frame meaning the goal's): the reverse of retreating
/// from `goal` by `-displacement`. For an approach of 0.1 m along the approach axis, pass
/// `(0, 0, 0.1)` in [`LineFrame::Tcp`].
pub fn approach_line(
    world: &CollisionWorld,
    goal: &JointVector,
    displacement: &Vector3<f64>,
    frame: LineFrame,
    opts: &CartesianOptions,
) -> Result<JointPath, CartesianError> {
    cartesian_line(world, goal, &-displacement, frame, opts).map(|p| p.reversed())
}
