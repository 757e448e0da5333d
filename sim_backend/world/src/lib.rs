//! The simulation backend: a rapier3d world of the Panda cell built from a scenario, and a
//! simulated in-hand Intel RealSense D435.
//!
//! Tables are fixed boxes, objects and the bar are dynamic bodies with their mass and
//! friction, and the Panda's links are kinematic bodies that follow 1 kHz joint commands
//! (checked against the limits as the Franka's reflexes do) and push objects through contact.
//! Calibration targets (a sphere) are fixed bodies; the camera may be mounted off the
//! scenario's nominal mount ([`MountOffset`]), which only the renderer knows.
//! Closing the fingers on a body holds it by a fixed joint; opening releases it. For fault
//! injection an object not in the hand can be displaced, as by a person's nudge. Given the
//! same scene, seed and command stream, every run is the same to the bit.
//! This crate stands in for the arm, hand and camera behind the driver traits; it must never
//! depend on the planner, the executive or IPC.

mod arm;
mod camera_mount;
mod convert;
mod error;
mod gripper;
mod ground_truth;
mod joint_motion;
mod world;

pub use arm::{ArmCommand, ArmState};
pub use camera_mount::MountOffset;
pub use error::{ArmFault, LimitKind, SimError};
pub use gripper::{GraspOutcome, GripperCommand, STABLE_CONTACT_CYCLES};
pub use ground_truth::{BodyTruth, ContactTruth, GroundTruth, RobotTruth};
pub use joint_motion::MinimumJerkMotion;
/// The simulated D435 (its own crate, which the planner and the training cells share).
pub use orl_depth_camera as depth_camera;
pub use world::{
    BodyKind, CONTROL_PERIOD, DISPLACE_MAX_LIFT, Displaced, FLOOR, SimConfig, SimWorld,
};
